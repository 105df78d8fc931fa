"""
The installed ``controller`` with a hysteresis model file, over real DDS.

One controller process serves the module, started with a params file in the
form ``identify`` writes (a wire-like operator of ``hysteresis_models``);
every command and the model's state in ``~/state`` are checked numerically
against :class:`HysteresisPI` fed the same samples, including the samples
the node answers itself (disabled), a change of kind at run time, and files
the node must refuse at start.
"""
import dataclasses
import math
import os

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from sma_control.core.controller_kinds import reconfigure
from sma_control.core.hysteresis_control import HysteresisPI
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_control.core.supervisor import PERIOD_WINDOW
from sma_control.ident.param_file import params_text
from sma_control.rosutil.node_process import NodeProcess, RosTestNode

from hysteresis_models import wire_model  # noqa: I100 - test helpers
from test_controller_node import Loop, share_config, TIMEOUT

pytestmark = pytest.mark.ros

WIRE = wire_model()
OPTIONS = {'feedforward': True, 'error_deadband': 0.03}


def write_params(path, params) -> str:
    path.write_text(params_text(params, ['hysteresis model file for a test']))
    return str(path)


class ModelWire:
    """The model as the plant: the test's own wire, stepped with the node's commands."""

    def __init__(self) -> None:
        self.state = WIRE.initial_state(0.0)

    @property
    def force(self) -> float:
        return WIRE.force(self.state)

    def step(self, current: float) -> None:
        WIRE.step(self.state, current)


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    path = write_params(tmp_path_factory.mktemp('hyst') / 'wire.yaml',
                        dict(WIRE.to_parameters(), **OPTIONS))
    with RosTestNode() as ros, NodeProcess('controller', params={'force_timeout': 3.0},
                                           ros_args=['--params-file', path]) as proc:
        loop = Loop(ros, period=WIRE.sample_time)   # stamped at the model's rate
        loop.wait_connected()
        values = dict(load_params_file(path), force_timeout=3.0)
        yield loop, HysteresisPI(config_from_parameters(values)), proc, values


def close_loop(loop, core, plant, references):
    """Run the node and the core side by side on the same samples; return the states."""
    states = []
    last = None
    for reference in references:
        if reference != last:
            loop.reference(reference)
            last = reference
        force = plant.force
        state = loop.force(force)
        expect = core.step(force, reference)
        assert state['command'] == pytest.approx(expect.command, abs=1e-12)
        for name in ('kp', 'ki', 'theta', 'slope', 'model_force', 'chi', 'a1'):
            assert state[name] == pytest.approx(getattr(expect, name), rel=1e-12, abs=1e-12)
        plant.step(state['command'])
        states.append(state)
    return states


def test_commands_and_model_state_match_the_core_and_the_loop_settles(rig):
    loop, core, _, _ = rig
    assert loop.force(3.0)['command'] == 0.0      # before the first reference: 0 A
    core.idle()                                   # ... which the node's memory followed
    plant = ModelWire()
    states = close_loop(loop, core, plant, [6.0] * 400)
    assert abs(plant.force - 6.0) < 0.05
    assert all(0.0 <= s['command'] <= 0.4 for s in states)
    theta = f"{core.state.theta:.6g}"
    values = loop.wait_values({'model kind': 'hysteresis', 'thermal state': theta})
    assert float(values['model force [N]']) == pytest.approx(core.model_force(), abs=1e-5)
    assert values['branch'] in ('heating', 'cooling')
    rig[3]['plant'] = plant


def test_disabled_samples_cool_the_memory_and_control_resumes_from_0_A(rig):
    loop, core, _, values = rig
    plant = values.get('plant') or ModelWire()
    assert loop.enable(False).success
    theta = core.state.theta
    for _ in range(5):
        state = loop.force(plant.force)
        assert state['command'] == 0.0 and math.isnan(state['theta'])
        core.idle()
        plant.step(0.0)
    core.reset(0.0)
    assert core.state.theta < theta
    assert loop.enable(True).success
    close_loop(loop, core, plant, [6.0] * 10)


def test_switching_to_tvp_and_back_is_bumpless(rig):
    loop, core, _, values = rig
    plant = values.get('plant') or ModelWire()
    states = close_loop(loop, core, plant, [6.5] * 5)
    tvp = load_params_file(share_config('sim_tvp.yaml'))
    switch = {k.replace('.', '__'): v for k, v in tvp.items()}
    assert switch['model__kind'] == 'tvp'    # the shipped file states its kind
    (result,) = loop.set(atomic=True, **switch)
    assert result.successful, result.reason
    core = reconfigure(core, config_from_parameters({**values, **tvp}))
    state = loop.force(plant.force)
    expect = core.step(plant.force, 6.5)
    assert state['command'] == pytest.approx(expect.command, abs=1e-12)
    assert abs(state['command'] - states[-1]['command']) < 0.02    # no bump
    assert math.isnan(state['theta'])
    plant.step(state['command'])
    back = {k.replace('.', '__'): v for k, v in WIRE.to_parameters().items()}
    (result,) = loop.set(atomic=True, **back)
    assert result.successful, result.reason
    core = reconfigure(core, config_from_parameters(values))
    state = loop.force(plant.force)
    assert state['command'] == pytest.approx(core.step(plant.force, 6.5).command, abs=1e-12)
    assert math.isfinite(state['theta'])


@pytest.mark.parametrize('change, words', [
    (dict(model__weights=[-1.0] + list(WIRE.weights[1:])), 'must be >= 0'),
    (dict(model__weights=[1.0, 2.0]), 'model.weights needs'),
    (dict(model__tau=0.0), 'model.tau is not set'),
    (dict(slope_floor=0.0), 'slope_floor'),
    (dict(feedforward_pole=1.0), 'feedforward_pole'),
    (dict(model__kind='preisach'), 'model.kind must be one of tvp, hysteresis, pi'),
])
def test_invalid_hysteresis_parameters_are_refused_with_reason(rig, change, words):
    loop, _, _, _ = rig
    (result,) = loop.set(**change)
    assert not result.successful and words in result.reason, result.reason


@pytest.mark.parametrize('edit, words', [
    (lambda p: p.update({'model.weights': [-0.5] + list(WIRE.weights[1:])}), 'must be >= 0'),
    (lambda p: p.pop('model.weights'), 'model.weights is not set'),
    (lambda p: p.pop('model.thresholds'), 'model.thresholds is not set'),
    (lambda p: p.update({'model.tau': math.nan}), 'model.tau'),
    (lambda p: p.update({'model.force_offset': math.nan}), 'model.force_offset'),
])
def test_bad_hysteresis_files_are_refused_at_start_with_the_reason(tmp_path, edit, words):
    params = dict(WIRE.to_parameters(), **OPTIONS)
    edit(params)
    path = tmp_path / 'bad.yaml'
    text = params_text({k: v for k, v in params.items()
                        if not (isinstance(v, float) and math.isnan(v))}, [])
    for name, value in params.items():       # NaN as YAML writes it (params_text refuses it)
        if isinstance(value, float) and math.isnan(value):
            head, _, tail = name.partition('.')
            text = text.replace(f'    {head}:\n', f'    {head}:\n      {tail}: .nan\n', 1)
    path.write_text(text)
    with NodeProcess('controller', ros_args=['--params-file', str(path)]) as proc:
        proc.proc.wait(TIMEOUT)
        assert proc.proc.returncode not in (0, None)
        out = proc.output()
    assert 'invalid parameters' in out and words in out, out


def test_the_hysteresis_file_names_every_entry_the_node_declares(rig):
    loop, _, _, _ = rig
    names = ['model.kind', 'model.sample_time', 'model.tau', 'model.thresholds',
             'model.weights', 'model.reversible_weights', 'feedforward_pole',
             'reference_lead', 'lead_step', 'slope_floor']
    got = dict(zip(names, loop.get(*names)))
    assert got['model.kind'] == 'hysteresis' and got['model.tau'] == WIRE.tau
    assert got['model.thresholds'] == pytest.approx(list(WIRE.thresholds))
    defaults = dataclasses.asdict(config_from_parameters(WIRE.to_parameters()))
    for name in ('feedforward_pole', 'reference_lead', 'lead_step', 'slope_floor'):
        assert got[name] == defaults[name]
    loop.wait_diagnostic(DiagnosticStatus.OK, 'controlling')


def test_force_samples_at_another_rate_than_the_models_get_0_A_and_error(tmp_path):
    """A rig sampling at 50 Hz under a model identified at 20 Hz: 0 A, ERROR, and why."""
    path = write_params(tmp_path / 'wire.yaml', dict(WIRE.to_parameters(), **OPTIONS))
    # a namespace of its own: the module's ``rig`` fixture keeps a /controller with
    # the same model running, which answered this test's samples in CI (two
    # /controller nodes on one graph; this one, matched later, got none of them)
    ns = f'rate_test_{os.getpid()}'
    with RosTestNode() as ros, NodeProcess('controller', params={'force_timeout': 3.0},
                                           ros_args=['--params-file', path,
                                                     '-r', f'__ns:=/{ns}']) as proc:
        loop = Loop(ros, namespace=ns, period=0.02)
        loop.wait_connected()
        loop.reference(8.0)
        states = [loop.force(4.0) for _ in range(PERIOD_WINDOW + 5)]
        assert states[1]['command'] > 0.0                # not judged before the window is full
        assert [s['command'] for s in states[PERIOD_WINDOW + 1:]] == [0.0] * 4
        loop.wait_diagnostic(DiagnosticStatus.ERROR,
                             'force period off model.sample_time: commanding 0 A')
        line = ('force samples come every 0.02 s (50 Hz), the model was identified at 0.05 s '
                '(model.sample_time): 60% off')
        assert line in proc.output(), proc.output()
