"""
``tune -p plant:=live``: the trial (pure), and tuning through a running controller over DDS.

The ROS tests close a real loop: ``sim_plant`` in lockstep and ``controller``
on its simulated time, each its own process (``NodeProcess``), and ``tune``
either as the installed executable or, for the refused set, its classes in
this process.  Trials are short (a few simulated seconds each) so that a
test takes seconds of wall time.
"""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rosbags.highlevel import AnyReader

from ros_services import ParamClient
from sma_control.core.parameters import law_entries, load_params_file, validate_parameters
from sma_control.rosutil.node_process import executable_path, NodeProcess, RosTestNode
from sma_loop.demo import model_file
from sma_loop.live_trial import (current_swing, limit_breach, no_force, score_trial,
                                 TrialShape, validate_shape, violations)
from sma_loop.live_wire import LiveController, LiveError
from sma_loop.sweep import Candidate
from sma_loop.tune_live import (better, LiveSettings, LiveTuner, neighbours, Trial,
                                TRIAL_TOPIC)
from sma_loop.tune_live_cli import _restore, force_period, TRIAL_PARAMETERS

SHORT = ['trial_rest:=3.0', 'trial_hold:=4.0', 'trial_window:=2.0', 'poles_grid:=3',
         'live_candidates:=1', 'kinds:=[tvp]']


def tvp_file() -> str:
    return model_file('tvp', 'paper_rig', {'tvp_file': ''})


# --- the trial, pure ----------------------------------------------------------------------
def test_the_trial_rests_then_steps_through_its_levels():
    shape = TrialShape(base=4.0, levels=(8.0, 5.0), rest=2.0, hold=3.0, window=1.0)
    assert shape.duration == 8.0
    assert [shape.reference(t) for t in (0.0, 1.99, 2.0, 4.99, 5.0, 7.99, 8.0)] == \
        [4.0, 4.0, 8.0, 8.0, 5.0, 5.0, 4.0]
    assert validate_shape(shape, 0.0, 10.0) is None
    assert 'inside force_min .. force_max' in validate_shape(shape, 0.0, 7.0)
    assert 'trial_window must lie in' in validate_shape(
        TrialShape(4.0, (8.0,), 2.0, 3.0, 4.0), 0.0, 10.0)


def test_a_trial_is_scored_per_level_over_its_window():
    shape = TrialShape(base=4.0, levels=(8.0, 5.0), rest=1.0, hold=2.0, window=1.0)
    t = np.arange(0.0, 5.0, 0.05)
    force = np.array([shape.reference(x) for x in t])
    force[(t >= 1.2) & (t < 1.4)] = 8.4               # 10 % overshoot of the 4 N step up
    command = np.where(t >= 4.0, np.where(np.arange(t.size) % 2, 0.3, 0.1), 0.2)
    force[t >= 4.0] += np.where(np.arange((t >= 4.0).sum()) % 2, 0.05, -0.05)
    score = score_trial(t, force, command, shape)
    up, down = score.levels
    assert up.overshoot == pytest.approx(10.0)
    assert up.mean_abs_error == pytest.approx(0.0) and up.swing == pytest.approx(0.0)
    assert down.swing == pytest.approx(0.2) and down.ripple == pytest.approx(0.1)
    assert down.mean_abs_error == pytest.approx(0.05)
    assert score.iae == pytest.approx(0.4 * 0.2 + 0.05 * 1.0, rel=0.05)
    assert violations(score, 5.0, 0.1) == ('overshoot 10.0 % > 5 %',
                                           'current swing 0.200 A > 0.1 A')
    assert violations(score, 0.0, 0.0) == ()
    assert current_swing([0.1, float('nan'), 0.4]) == pytest.approx(0.3)


def test_limits_and_a_missing_force_are_named():
    assert limit_breach(5.0, 0.0, 10.0) is None
    assert 'above force_max 10 N' in limit_breach(10.5, 0.0, 10.0)
    assert 'below force_min 1 N' in limit_breach(0.5, 1.0, 10.0)
    assert 'not a number' in limit_breach(float('nan'), 0.0, 10.0)
    shape = TrialShape()
    assert 'the force stayed within 0.000 .. 0.020 N' in no_force([0.0, 0.02], shape)
    assert no_force([2.0, 8.0], shape) is None


def test_the_local_search_moves_both_poles_then_each_and_stays_inside():
    found = neighbours(Candidate((0.5, 0.6), 0.0, False), 0.05)
    assert [c.poles for c in found] == [(0.55, 0.65), (0.45, 0.55), (0.55, 0.6),
                                        (0.45, 0.6), (0.5, 0.65), (0.5, 0.55)]
    edge = neighbours(Candidate((0.005, 0.99), 0.0, False), 0.05)
    assert all(0.0 < p < 1.0 for c in edge for p in c.poles)


def test_the_local_search_moves_pi_gains_by_a_fraction_of_their_log_span():
    from sma_control.core.pi_control import MAX_KI
    from sma_loop.sweep import gain_span
    centre = Candidate((), 0.0, False, 'pi', (0.1, 0.1))
    found = neighbours(centre, 0.05)
    assert len(found) == 6 and all(c.is_pi and c.poles == () for c in found)
    factor = (gain_span('kp')[1] / gain_span('kp')[0]) ** 0.05
    assert found[0].gains == (pytest.approx(0.1 * factor), pytest.approx(0.1 * factor))
    assert found[1].gains == (pytest.approx(0.1 / factor), pytest.approx(0.1 / factor))
    assert {c.gains[1] for c in found[2:4]} == {0.1}                # kp alone, then ki alone
    edge = neighbours(Candidate((), 0.0, False, 'pi', (0.1, MAX_KI)), 0.05)
    assert all(c.gains[1] <= MAX_KI for c in edge) and centre not in found


def test_the_search_moves_only_on_a_clear_gain():
    shape = TrialShape(4.0, (6.0,), rest=1.0, hold=2.0, window=1.0)
    t = np.arange(0.0, 3.0, 0.05)

    def trial(error: float, swing: float) -> Trial:
        force = np.array([shape.reference(x) for x in t]) - error
        command = np.where(np.arange(t.size) % 2, swing, 0.0)
        made = Trial(1, Candidate((0.5, 0.5), 0.0, False), 'test')
        made.score = score_trial(t, force, command, shape)
        made.violations = violations(made.score, 0.0, 0.1)
        return made

    centre = trial(0.1, 0.0)
    assert not better(trial(0.0995, 0.0), centre)        # 0.5 % lower: noise
    assert better(trial(0.09, 0.0), centre)               # 10 % lower
    assert better(centre, trial(0.01, 0.2))              # feasible beats a lower IAE
    assert not better(trial(0.01, 0.2), centre)


# --- over DDS -------------------------------------------------------------------------------
class Loop:
    """sim_plant (lockstep) and controller on its simulated time, in namespace ``ns``."""

    def __init__(self, ns: str, params_file: str) -> None:
        self.ns = ns
        common = ['-r', f'__ns:={ns}', '-r', f'/diagnostics:={ns}/diagnostics',
                  '-r', f'/clock:={ns}/clock']
        self.plant = NodeProcess('sim_plant', {'preset': 'paper_rig', 'lockstep': True,
                                               'use_sim_time': True, 'lockstep_timeout': 5.0},
                                 ros_args=common)
        self.controller = NodeProcess('controller', {'use_sim_time': True},
                                      ros_args=['--params-file', params_file] + common)

    def close(self) -> None:
        self.controller.stop()
        self.plant.stop()

    def output(self) -> str:
        return self.plant.output() + self.controller.output()


@pytest.fixture
def loop():
    ns = f'/tune_live_{os.getpid()}_{time.monotonic_ns() % 100000}'
    running = Loop(ns, tvp_file())
    yield running
    running.close()


def tune_process(loop: Loop, tmp_path, *params: str) -> NodeProcess:
    args = [f'params_file:={tvp_file()}', 'plant:=live', f'apply_to:={loop.ns}/controller',
            f'report:={tmp_path / "report"}', f'output:={tmp_path / "tuned.yaml"}',
            'max_current_swing:=0.0'] + SHORT + list(params)
    ros = []
    for a in args:
        ros += ['-p', a]
    ros += ['-r', f'/diagnostics:={loop.ns}/diagnostics']
    return NodeProcess('tune', ros_args=ros)


def wait_exit(proc: NodeProcess, timeout: float) -> int:
    try:
        return proc.proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.stop()
        raise AssertionError(f'tune did not end within {timeout:g} s:\n{proc.output()}')


def trial_events(bag: Path):
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == TRIAL_TOPIC]
        events = [json.loads(reader.deserialize(raw, c.msgtype).data)
                  for c, _, raw in reader.messages(connections=connections)]
        rows = sum(c.msgcount for c in reader.connections if c.topic.endswith('/state'))
    return events, rows


@pytest.mark.ros
def test_tune_live_applies_the_best_trial_and_records_every_trial(loop, tmp_path):
    with RosTestNode('probe') as ros:
        params = ParamClient(ros, f'{loop.ns}/controller')
        assert params.ready(), loop.output()
        start = params.get(list(TRIAL_PARAMETERS))
        tune = tune_process(loop, tmp_path, 'max_trials:=3')
        code = wait_exit(tune, 120.0)
        out = tune.output()
        assert code == 0, out + loop.output()
        summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
        assert summary['counts']['trials'] == 3, out
        chosen = summary['chosen']['parameters']
        assert params.get_one('poles') == chosen['poles']
        written = load_params_file(str(tmp_path / 'tuned.yaml'))
        assert written['poles'] == chosen['poles']
        assert written['model.b1'] == load_params_file(tvp_file())['model.b1']
        assert summary['trials'][0]['parameters']['poles'] == start['poles']
    events, rows = trial_events(tmp_path / 'report' / 'bags' / 'live')
    starts = [e for e in events if e['event'] == 'start']
    assert [e['trial'] for e in starts] == [1, 2, 3]
    assert [e['parameters'] for e in starts] == [t['parameters'] for t in summary['trials']]
    assert rows > 3 * 15 * 20 * 0.9           # every trial's rows (15 s of 20 Hz each)
    for name in ('table.md', 'trials.csv', 'trials.png', 'best_trace.png'):
        assert (tmp_path / 'report' / name).stat().st_size > 0
    assert f'applied {len(TRIAL_PARAMETERS)} tuned parameters' in out


def tune_in_a_later_trial(ros, loop, tmp_path):
    """Start tune live; return (parameter client, start parameters, tune) once trial 2 runs."""
    params = ParamClient(ros, f'{loop.ns}/controller')
    assert params.ready(), loop.output()
    start = params.get(list(TRIAL_PARAMETERS))
    tune = tune_process(loop, tmp_path, 'trial_hold:=20.0')
    deadline = time.monotonic() + 60.0
    while params.get_one('poles') == start['poles']:
        assert tune.alive() and time.monotonic() < deadline, tune.output()
        ros.spin_for(0.2)
    return params, start, tune


@pytest.mark.ros
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_trial_restores_the_start_parameters(loop, tmp_path, sig):
    with RosTestNode('probe') as ros:
        # inside a trial after the first: on poles other than the start's
        params, start, tune = tune_in_a_later_trial(ros, loop, tmp_path)
        tune.signal(sig)
        code = wait_exit(tune, 30.0)
        out = tune.output()
        assert code == 130, out
        assert 'start parameters of' in out and 'restored' in out, out
        assert params.get(list(TRIAL_PARAMETERS)) == start
    assert not (tmp_path / 'tuned.yaml').exists()


@pytest.mark.ros
def test_a_wire_that_stops_answering_mid_trial_restores_the_start_parameters(loop, tmp_path):
    with RosTestNode('probe') as ros:
        # inside a trial after the first: on poles other than the start's
        params, start, tune = tune_in_a_later_trial(ros, loop, tmp_path)
        loop.plant.stop()                  # the force samples stop: no ~/state rows
        code = wait_exit(tune, 40.0)
        out = tune.output()
        assert code == 1, out
        assert (f'no force: controller {loop.ns}/controller sent no ~/state row for 10 s'
                in out), out
        assert f'start parameters of {loop.ns}/controller restored' in out, out
        assert params.get(list(TRIAL_PARAMETERS)) == start
    assert not (tmp_path / 'tuned.yaml').exists()


@pytest.mark.ros
def test_a_controller_that_is_not_there_or_not_matched_changes_nothing(tmp_path):
    # no controller at all
    res = subprocess.run([executable_path('tune'), '--ros-args', '-p',
                          f'params_file:={tvp_file()}', '-p', 'plant:=live', '-p',
                          'apply_to:=/no/such_controller', '-p', f'report:={tmp_path / "r"}'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 1, res.stdout + res.stderr
    assert 'no parameter service /no/such_controller/set_parameters_atomically' in res.stderr
    # a controller with no wire: its ~/state never comes
    ns = f'/tune_live_alone_{os.getpid()}'
    with NodeProcess('controller', ros_args=['--params-file', tvp_file(), '-r',
                                             f'__ns:={ns}']) as controller, \
            RosTestNode('probe') as ros:
        params = ParamClient(ros, f'{ns}/controller')
        assert params.ready(), controller.output()
        res = subprocess.run([executable_path('tune'), '--ros-args', '-p',
                              f'params_file:={tvp_file()}', '-p', 'plant:=live', '-p',
                              f'apply_to:={ns}/controller', '-p', f'report:={tmp_path / "r"}'],
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 1, res.stdout + res.stderr
        assert f'controller {ns}/controller is not matched to a wire' in res.stderr
        assert not (tmp_path / 'r' / 'summary.json').exists()


@pytest.mark.ros
def test_a_refused_set_restores_the_start_parameters(loop):
    context = Context()
    rclpy.init(context=context)
    node = Node('tune_probe', context=context)
    live = LiveController(node, f'{loop.ns}/controller')
    try:
        live.find()
        start = live.get(list(TRIAL_PARAMETERS))
        assert live.wait_for_rows(20.0), loop.output()
        shape = TrialShape(4.0, (6.0,), rest=2.0, hold=3.0, window=1.0)
        tuner = LiveTuner(live, LiveSettings(shape, max_current_swing=0.0), start,
                          log=lambda _line: None)
        first = tuner.run(Candidate((0.3, 0.4), 0.0, False), 'test')
        assert first.ran, first.aborted
        assert live.get(['poles'])['poles'] == [0.3, 0.4]
        with pytest.raises(LiveError, match=r'refused the parameters of trial 2 .*poles'):
            tuner.run(Candidate((0.5, 1.2), 0.0, False), 'test')
        assert live.get(['poles'])['poles'] == [0.3, 0.4]     # the refused set: nothing
        _restore(tuner, live, shape)
        assert live.get(list(TRIAL_PARAMETERS)) == start
    finally:
        live.close()
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_a_pi_trial_switches_the_kind_whole_and_the_restore_switches_it_back(loop):
    context = Context()
    rclpy.init(context=context)
    node = Node('tune_probe_pi', context=context)
    live = LiveController(node, f'{loop.ns}/controller')
    try:
        live.find()
        start = live.get(list(TRIAL_PARAMETERS))
        assert start['model.kind'] == 'tvp' and start['model.sample_time'] == 0.0
        assert live.wait_for_rows(20.0), loop.output()
        period = force_period(live)
        assert period == pytest.approx(0.05)            # sim_plant's 20 Hz, from the stamps
        shape = TrialShape(4.0, (6.0,), rest=2.0, hold=3.0, window=1.0)
        tuner = LiveTuner(live, LiveSettings(shape, max_current_swing=0.0), start,
                          log=lambda _line: None, period=period)
        trial = tuner.run(Candidate((), 0.0, False, 'pi', (0.3, 0.3)), 'test')
        assert trial.ran, trial.aborted
        held = live.get(list(TRIAL_PARAMETERS))
        assert held == dict(start, **{'model.kind': 'pi', 'kp': 0.3, 'ki': 0.3,
                                      'model.sample_time': pytest.approx(0.05)})
        assert 0.0 <= min(trial.command) and max(trial.command) <= 0.4
        tuner.run(Candidate((0.3, 0.4), 0.0, False), 'test')   # back to the file's kind
        held = live.get(list(TRIAL_PARAMETERS))
        assert held['model.kind'] == 'tvp' and held['poles'] == [0.3, 0.4]
        assert (held['kp'], held['ki']) == (start['kp'], start['ki'])
        _restore(tuner, live, shape)
        assert live.get(list(TRIAL_PARAMETERS)) == start
    finally:
        live.close()
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_tune_live_chooses_a_pi_law_and_writes_it_whole(loop, tmp_path):
    with RosTestNode('probe') as ros:
        params = ParamClient(ros, f'{loop.ns}/controller')
        assert params.ready(), loop.output()
        # kinds:=[pi]: the start trial is the baseline, the model ranking's best pi is tried
        tune = tune_process(loop, tmp_path, 'max_trials:=2', 'kinds:=[pi]', 'gains_grid:=2')
        code = wait_exit(tune, 120.0)
        out = tune.output()
        assert code == 0, out + loop.output()
        summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
        assert summary['counts']['trials'] == 2, out
        assert summary['trials'][0]['parameters']['model.kind'] == 'tvp'
        chosen = summary['chosen']['parameters']
        assert chosen['model.kind'] == 'pi', out
        held = params.get(['model.kind', 'kp', 'ki', 'model.sample_time'])
        assert held == {'model.kind': 'pi', 'kp': chosen['kp'], 'ki': chosen['ki'],
                        'model.sample_time': pytest.approx(0.05)}
        written = load_params_file(str(tmp_path / 'tuned.yaml'))
        assert list(written)[0] == 'model.kind' and written['model.kind'] == 'pi'
        assert set(law_entries('pi')) <= set(written) and 'model.b1' not in written
        assert validate_parameters(written) is None
    assert 'chosen: trial 2' in out


def test_docs_name_the_live_errors():
    text = (Path(__file__).resolve().parents[1] / 'docs' / 'errors.md').read_text()
    for message in ('is not matched to a wire', 'found no force', 'refused the parameters of',
                    'start parameters of', 'no live trial meets the constraints'):
        assert message in text, message
