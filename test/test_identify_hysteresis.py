"""
``identify`` with the hysteresis model, ``auto`` and ``validation_bag``, as installed.

The bags are recordings of the simulated datasheet wire (``flexinol_ht``) in
an experiment whose levels sit where its force moves, as excite's design
records them: two of them, different seeds and sequences.  Each validation
figure that identify reports is recomputed here from the written file and
the second bag alone.
"""
import json
import math
import subprocess

import numpy as np
import pytest

from bag_factory import write_signal_bag
from sma_control.core.parameters import law_options
from sma_control.core.hysteresis import PARAMETERS, HysteresisModel
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_control.ident.align import align
from sma_control.ident.bag_io import read_bag
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.sriv import rt2
from sma_control.rosutil.node_process import executable_path
from sma_hw.plant.characterize import run_open_loop
from sma_hw.plant.presets import preset

pytestmark = pytest.mark.ros
BAND = (0.0, 0.30, 0.325, 0.35, 0.375, 0.40)
SAMPLES = 3000


def identify(*params: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    cmd = [executable_path('identify'), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _recording(path, seed: int):
    design = PrsDesign(samples=SAMPLES, levels=BAND, hold_min=5.0, hold_max=15.0, seed=seed)
    current = design.sequence()
    force = run_open_loop(preset('flexinol_ht'), current, seed=seed)
    return write_signal_bag(path, force, current)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp('hyst_bags')
    return _recording(folder / 'first', 0), _recording(folder / 'second', 7)


def _read(bag):
    b = read_bag(str(bag), 'force', ['current'])
    return align(b.force.stamp_ns, b.force.value, b.current.log_ns, b.current.value)


def test_hysteresis_file_and_its_validation_on_a_second_bag(bags, tmp_path):
    first, second = bags
    out, rep = tmp_path / 'hyst.yaml', tmp_path / 'report'
    res = identify(f'bag:={first}', 'model:=hysteresis', f'validation_bag:={second}',
                   f'output:={out}', f'report:={rep}')
    assert res.returncode == 0, res.stderr
    assert 'model: hysteresis, Preisach on' in res.stdout
    assert f'validation: {second}, {SAMPLES} samples' in res.stdout
    values = load_params_file(str(out))
    assert set(values) == set(PARAMETERS) | {'poles'} | set(law_options('hysteresis'))
    assert values['feedforward'] is True          # the hysteresis law's inverse feedforward
    model = HysteresisModel.from_parameters(values)
    assert model.validate() is None and model.sample_time == pytest.approx(0.05)
    summary = json.loads((rep / 'summary.json').read_text())
    val = summary['validation']
    assert val['bag'] == str(second) and val['samples'] == SAMPLES
    assert val['held_out'] is False and summary['written_model'] == 'hysteresis'
    # the figure reported is the written file simulated on the second bag, from rest
    data = _read(second)
    independent = rt2(data.force, model.simulate(data.current))
    assert val['rt2'] == pytest.approx(independent, abs=1e-9)
    assert val['rt2'] > 0.95
    assert summary['hysteresis']['intervals'] == model.intervals
    for name in ('data.png', 'hysteresis_fit.png', 'hysteresis_loops.png', 'validation.png'):
        assert (rep / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert not (rep / 'fit.png').exists()       # no TVP fit was asked for


def test_tvp_validation_figure_is_the_file_simulated_independently(bags, tmp_path):
    first, second = bags
    out, rep = tmp_path / 'tvp.yaml', tmp_path / 'report'
    res = identify(f'bag:={first}', f'validation_bag:={second}', f'output:={out}',
                   f'report:={rep}', 'model:=tvp')
    assert res.returncode == 0, res.stderr
    model = config_from_parameters(load_params_file(str(out))).model
    data = _read(second)
    y = model.units.force_to_y(data.force)
    u = model.units.current_to_u(data.current)
    sim = [float(y[0])]
    for k in range(len(u) - 1):             # the paper's eq. (8), from the first sample
        sim.append(-model.a1_of_y(sim[-1]) * sim[-1] + model.b1 * u[k])
    summary = json.loads((rep / 'summary.json').read_text())
    expected = rt2(data.force, model.units.y_to_force(np.array(sim)))
    reported = summary['validation']['rt2']
    if math.isfinite(expected):
        assert reported == pytest.approx(expected, abs=1e-6)
    else:
        assert reported is None
    assert summary['written_model'] == 'tvp' and summary['validation']['kind'] == 'tvp'


def test_auto_compares_the_three_kinds_on_held_out_data(bags, tmp_path):
    first, _ = bags
    out, rep = tmp_path / 'auto.yaml', tmp_path / 'report'
    res = identify(f'bag:={first}', 'model:=auto', f'output:={out}', f'report:={rep}')
    assert res.returncode == 0, res.stderr
    summary = json.loads((rep / 'summary.json').read_text())
    models = summary['models']
    assert set(models) == {'tvp', 'linear', 'hysteresis'}
    for kind in models:
        assert f'\n  {kind} ' in res.stdout
    best = max(models, key=lambda k: models[k]['rt2_validation'] or -math.inf)
    assert summary['written_model'] == best == 'hysteresis'
    assert 'writing model = hysteresis (best validation R_T^2)' in res.stdout
    val = summary['validation']
    assert val['held_out'] is True and val['bag'] is None
    assert val['samples'] == math.ceil(0.25 * SAMPLES)
    assert val['first_sample'] == SAMPLES - val['samples']
    assert load_params_file(str(out))['model.kind'] == 'hysteresis'
    assert 'model: auto, validation R_T^2 of each kind: tvp' in out.read_text()


@pytest.mark.parametrize('params, code, message', [
    (['validation_bag:=/nonexistent/bag'], 1,
     'validation_bag /nonexistent/bag: bag not found: /nonexistent/bag'),
    (['model:=preisach'], 2, "model must be one of ['tvp', 'linear', 'hysteresis', 'auto']"),
    (['model:=hysteresis', 'hysteresis_intervals:=1'], 2,
     'hysteresis intervals must be 0 (auto) or 2..100, got 1'),
])
def test_errors_exit_nonzero_with_reason_and_write_nothing(bags, tmp_path, params, code,
                                                           message):
    out = tmp_path / 'model.yaml'
    res = identify(f'bag:={bags[0]}', f'output:={out}', *params)
    assert res.returncode == code, res.stderr
    assert message in res.stderr
    assert not out.exists()


def test_validation_bag_at_another_rate_is_refused(bags, tmp_path):
    other = tmp_path / 'fast'
    write_signal_bag(other, np.linspace(3.0, 4.0, 500), np.linspace(0.0, 0.4, 500),
                     period_ns=10_000_000)
    res = identify(f'bag:={bags[0]}', 'model:=linear', f'validation_bag:={other}')
    assert res.returncode == 1
    assert 'is sampled at 100 Hz, the bag at 20 Hz: a model runs at one rate' in res.stderr
