"""Scoring, table and plot of sma_control.report on synthetic traces."""
import math

import numpy as np
import pytest

from sma_control.report import format_table, plot_runs, score, Trace, write_csv


def staircase_trace(overshoot: float = 0.0) -> Trace:
    """Return 4 N for 10 s, then 8 N: a first-order answer, optionally overshooting."""
    t = np.arange(0.0, 30.0, 0.05)
    r = np.where(t < 10.0, 4.0, 8.0)
    y = np.where(t < 10.0, 4.0, 8.0 - 4.0 * np.exp(-(t - 10.0) / 1.0))
    y[(t > 14.0) & (t < 15.0)] += overshoot
    return Trace(t, r, y, np.where(t < 10.0, 0.2, 0.35))


def test_score_of_a_step_run():
    s = score(staircase_trace(overshoot=0.4), 'paper_rig', 'steps', 'linear', warmup=5.0)
    # the highest sample is the last one of the bump, at 14.95 s
    assert s.overshoot == pytest.approx(100.0 * (0.4 - 4.0 * math.exp(-4.95)) / 4.0, abs=0.01)
    assert s.rise_time == pytest.approx(math.log(9.0), abs=0.1)
    assert s.settled == '1/1'
    assert s.peak_current == pytest.approx(0.35)
    # the warm-up is left out of the error: from 5 s the error is the step's
    assert 0.0 < s.rms_error < 4.0 and s.max_error == pytest.approx(4.0)


def test_sine_run_has_no_step_columns_and_the_table_shows_dashes(tmp_path):
    t = np.arange(0.0, 20.0, 0.05)
    r = 7.0 + 2.0 * np.sin(2 * np.pi * 0.1 * t)
    trace = Trace(t, r, r - 0.1, np.full_like(t, 0.3))
    s = score(trace, 'flexinol_ht', 'sine_0.1Hz', 'gain_scheduled', warmup=2.0)
    assert math.isnan(s.overshoot) and s.settled == '-'
    assert s.rms_error == pytest.approx(0.1) and s.iae == pytest.approx(0.1 * 17.95, rel=1e-3)
    table = format_table([s, score(staircase_trace(), 'paper_rig', 'steps', 'linear', 5.0)])
    lines = table.splitlines()
    assert len(lines) == 4 and lines[0].startswith('| preset')
    assert '| flexinol_ht | sine_0.1Hz' in lines[2] and ' - |' in lines[2]
    path = tmp_path / 'm.csv'
    write_csv([s], str(path))
    assert path.read_text().splitlines()[1].startswith('flexinol_ht,sine_0.1Hz,gain_scheduled,nan')


def test_plot_is_a_png(tmp_path):
    path = tmp_path / 'sub' / 'p.png'
    plot_runs({'linear': staircase_trace(), 'gain_scheduled': staircase_trace(0.2)},
              'steps', str(path))
    assert path.read_bytes()[:4] == b'\x89PNG'


def test_trace_columns_must_match():
    with pytest.raises(ValueError, match='equal lengths'):
        Trace([0.0, 1.0], [1.0], [1.0, 2.0], [0.0, 0.0])


def test_demo_steps_script_reports_the_current_when_the_force_arrives(tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / 'bench' / 'demo_steps.py'
    spec = importlib.util.spec_from_file_location('demo_steps', path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    run = staircase_trace(overshoot=0.4)
    traces = tmp_path / 'traces.npz'
    np.savez(traces, **{f'paper_rig/steps/linear/{c}': getattr(run, c)
                        for c in ('time', 'reference', 'force', 'current')})
    assert script.main([str(traces), '--trajectory', 'steps']) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith('|  ')]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip('|').split('|')]
    peak = float(np.max(run.force))
    assert cells[0] == '10.00' and cells[1].split() == ['4.000', '->', '8.000']
    assert float(cells[2]) == pytest.approx((peak - 8.0) / 4.0 * 100.0, abs=0.05)
    assert cells[3].endswith('0.350 A') and float(cells[4]) == pytest.approx(peak, abs=5e-4)
    assert script.main([str(traces), '--trajectory', 'sine_0.1Hz']) == 1
    assert 'no run paper_rig/sine_0.1Hz' in capsys.readouterr().err
