"""The ``demo`` executable (quick mode) and the in-process lockstep loop behind it."""
import csv
import math
import os

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from sma_control.core.parameters import read_controller_file
from sma_control.ident.bag_io import read_bag, typestore

from sma_control.rosutil.node_process import NodeProcess
from sma_loop.lockstep import LoopSetup, run_closed_loop
from sma_loop.demo import model_file
from sma_control.trajectories import Waveform

pytestmark = pytest.mark.ros

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def test_quick_demo_prints_the_table_and_writes_plots(tmp_path):
    out = tmp_path / 'demo'
    params = {'output_dir': str(out), 'quick': True, 'presets': ['paper_rig'],
              'trajectories': ['steps', 'sine_0.1Hz'],
              'controllers': ['linear', 'gain_scheduled']}
    with NodeProcess('demo', params=params) as demo:
        demo.proc.wait(240)
        text = demo.output()
    assert demo.proc.returncode == 0, text
    for k in range(1, 5):                       # one progress line per run
        assert f'[ {k}/4] paper_rig' in text, text
    rows = [line for line in text.splitlines() if line.startswith('| paper_rig')]
    assert len(rows) == 4, text
    assert any('steps' in r and 'linear' in r for r in rows)
    assert any('sine_0.1Hz' in r and 'gain_scheduled' in r for r in rows)
    assert 'paper_rig: linear: worst step overshoot' in text

    with open(out / 'metrics.csv') as f:
        table = list(csv.DictReader(f))
    assert [(r['trajectory'], r['controller']) for r in table] == [
        ('steps', 'linear'), ('steps', 'gain_scheduled'),
        ('sine_0.1Hz', 'linear'), ('sine_0.1Hz', 'gain_scheduled')]
    for row in table:
        assert 0.0 < float(row['RMS N']) < 5.0
        assert 0.0 < float(row['peak A']) <= 0.4
    steps = table[0]
    assert math.isfinite(float(steps['overshoot %'])) and steps['settled'] != '-'
    assert math.isnan(float(table[2]['overshoot %']))    # a sine has no steps

    for name in ('paper_rig_steps.png', 'paper_rig_sine_0.1Hz.png'):
        with open(out / name, 'rb') as f:
            assert f.read(8) == PNG_MAGIC
        assert os.path.getsize(out / name) > 10_000
    traces = np.load(out / 'traces.npz')
    assert len(traces['paper_rig/steps/linear/force']) > 400

    # the same runs in process: the same table and traces, to the last bit
    fast = tmp_path / 'inprocess'
    with NodeProcess('demo', params=dict(params, output_dir=str(fast), engine='inprocess',
                                         plots=False)) as demo:
        demo.proc.wait(60)
        assert demo.proc.returncode == 0, demo.output()
    assert (fast / 'metrics.csv').read_text() == (out / 'metrics.csv').read_text()
    again = np.load(fast / 'traces.npz')
    assert sorted(again.files) == sorted(traces.files)
    for name in traces.files:
        assert np.array_equal(again[name], traces[name]), name

    # every run is a bag, on both engines; the controller's rows are the same in both
    assert 'one bag per run in bags/' in text
    for run in ('paper_rig_steps_linear', 'paper_rig_sine_0.1Hz_gain_scheduled'):
        over_dds, in_process = _state_rows(out / 'bags' / run), _state_rows(fast / 'bags' / run)
        assert set(over_dds) == {'/force', '/reference', '/current_command', '/current',
                                 '/controller/state', '/diagnostics'}, run
        assert len(over_dds['/controller/state']) > 400
        assert np.array_equal(over_dds['/controller/state'], in_process['/controller/state'],
                              equal_nan=True), run
        assert len(read_bag(str(out / 'bags' / run)).force.value) > 400


def _state_rows(folder) -> dict:
    """Return {topic: state rows (for ~/state) or message count} of a demo bag."""
    ts = typestore()
    found = {}
    with Reader(folder) as reader:
        for conn in reader.connections:
            found[conn.topic] = conn.msgcount
        rows = [ts.deserialize_cdr(raw, 'std_msgs/msg/Float64MultiArray').data
                for _, _, raw in reader.messages(
                    connections=[c for c in reader.connections
                                 if c.topic == '/controller/state'])]
    found['/controller/state'] = np.array(rows)
    return found


def test_the_hysteresis_row_runs_each_preset_on_its_own_model(tmp_path):
    out = tmp_path / 'demo'
    params = {'output_dir': str(out), 'quick': True, 'trajectories': ['steps'],
              'controllers': ['linear', 'hysteresis'], 'engine': 'inprocess', 'plots': False}
    with NodeProcess('demo', params=params) as demo:
        demo.proc.wait(120)
        text = demo.output()
    assert demo.proc.returncode == 0, text
    with open(out / 'metrics.csv') as f:
        table = {(r['preset'], r['controller']): r for r in csv.DictReader(f)}
    assert set(table) == {(p, c) for p in ('paper_rig', 'flexinol_ht')
                          for c in ('linear', 'hysteresis')}
    for row in table.values():
        assert row['settled'] != '-' and 0.0 < float(row['peak A']) <= 0.4
    assert model_file('hysteresis', 'flexinol_ht', {}).endswith('flexinol_hysteresis.yaml')
    assert model_file('hysteresis', 'paper_rig', {}).endswith('sim_hysteresis.yaml')
    assert model_file('linear', 'flexinol_ht', {}).endswith('sim_linear.yaml')


def run_demo(params):
    with NodeProcess('demo', params=params) as demo:
        demo.proc.wait(120)
        return demo.proc.returncode, demo.output()


def test_an_earlier_result_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / 'demo'
    params = {'output_dir': str(out), 'quick': True, 'presets': ['paper_rig'],
              'trajectories': ['steps', 'sine_0.1Hz'], 'controllers': ['linear'],
              'engine': 'inprocess'}
    code, text = run_demo(params)
    assert code == 0, text
    first = _contents(out)
    assert set(first) == {'table.md', 'metrics.csv', 'traces.npz', 'paper_rig_steps.png',
                          'paper_rig_sine_0.1Hz.png', 'bags/paper_rig_steps_linear',
                          'bags/paper_rig_sine_0.1Hz_linear'}
    code, text = run_demo(dict(params, trajectories=['steps']))
    assert code == 1, text
    assert f'[demo] error: output_dir folder {out} already has' in text
    assert '(set overwrite:=true to replace them)' in text and '[ 1/1]' not in text
    assert _contents(out) == first
    code, text = run_demo(dict(params, trajectories=['steps'], overwrite=True))
    assert code == 0, text
    # the earlier run's sine plot and bag are gone: no result beside a table that lacks it
    assert sorted(_contents(out)) == [
        'bags/paper_rig_steps_linear', 'metrics.csv', 'paper_rig_steps.png', 'table.md',
        'traces.npz']
    assert len((out / 'metrics.csv').read_text().splitlines()) == 2


def _contents(out) -> dict:
    """Return {name: bytes} of a demo's files, and {bags/run: its files' bytes} of its bags."""
    found = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    for bag in (out / 'bags').iterdir() if (out / 'bags').is_dir() else ():
        found[f'bags/{bag.name}'] = {f.name: f.read_bytes() for f in bag.iterdir()}
    return found


@pytest.mark.parametrize('params,message', [
    ({'presets': ['nope']}, "unknown presets ['nope']: choose from paper_rig, flexinol_ht"),
    # rcl gives an empty list no type: refused before the demo's own check
    ({'trajectories': []}, 'an empty list (-p name:=[] or name: [] in a params file) has no '
     'type in ROS 2'),
    ({'tvp_file': '/no/such.yaml'}, "tvp_file: no such file '/no/such.yaml'"),
    ({'hysteresis_file': '/no/h.yaml'}, "hysteresis_file: no such file '/no/h.yaml'"),
    ({'poles': [0.8, 1.2]}, 'poles must each lie in (0, 1) (closed-loop pole locations in '
     "the z-plane), got [0.8, 1.2] (or [0.0]: the files' poles)"),
    ({'engine': 'ros1'}, "engine must be one of dds, inprocess, not 'ros1'"),
])
def test_bad_options_are_refused_with_the_reason(params, message, tmp_path):
    params = dict(params, output_dir=str(tmp_path))
    with NodeProcess('demo', params=params) as demo:
        demo.proc.wait(60)
        text = demo.output()
    assert demo.proc.returncode == 2, text
    assert f'[demo] error: invalid parameters: {message}' in text, text
    assert 'Traceback' not in text
    # the line as docs/errors.md gives it
    errors = open(os.path.join(os.path.dirname(__file__), '..', 'docs', 'errors.md')).read()
    assert '`[demo] error: invalid parameters: <reason>`' in errors
    assert message.split(':')[0].split(' [')[0] in errors


def test_in_process_lockstep_is_deterministic_for_a_seed():
    model = read_controller_file(model_file('tvp', 'paper_rig', {'tvp_file': ''}))
    step = Waveform('step', offset=4.0, amplitude=3.0, period=3.0)

    def run(seed):
        return run_closed_loop(LoopSetup('paper_rig', model, step, 10.0, seed=seed))

    first, again, other = run(1), run(1), run(2)
    assert len(first) >= 190                     # 10 s at 20 Hz after the first reference
    assert np.array_equal(first.time, again.time)
    assert np.array_equal(first.force, again.force)
    assert np.array_equal(first.current, again.current)
    assert not np.array_equal(first.force, other.force)   # the seed drives the noise
    assert set(np.unique(first.reference)) == {4.0, 7.0}
    assert first.force[-1] == pytest.approx(7.0, abs=0.3)
