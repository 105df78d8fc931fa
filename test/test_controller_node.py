"""
The installed ``controller`` executable over real DDS, as ``ros2 run`` starts it.

One controller process serves the module (started with the shipped
config/paper_tvp.yaml, as a user would); a second one checks
config/paper_linear.yaml and simulated time.  Every command is checked
numerically against GainScheduledPI fed the same samples.
"""
import math
import os
from typing import Dict, List, Optional

import pytest
from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool

from ros_services import call, ParamClient
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.core.controller import GainScheduledPI
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_control.core.supervisor import gain_range
from sma_control.core.units import GRAM_FORCE
from sma_control.nodes.controller_node import STATE_FIELDS
from sma_control.rosutil.qos import DIAGNOSTICS_QOS, SENSOR_QOS

pytestmark = pytest.mark.ros

TIMEOUT = 10.0


def share_config(name: str) -> str:
    """Return the installed copy of config/<name> (what a user passes)."""
    return os.path.join(get_package_share_directory('sma_control'), 'config', name)


class Loop:
    """The test's side of the controller: force and reference out, commands in."""

    def __init__(self, ros: RosTestNode, namespace: str = '', period: float = 1.0) -> None:
        self.ros = ros
        self.period = period     # s between the stamps of successive force samples
        ns = f'{namespace}/' if namespace else ''
        self.node = node = f'{ns}controller'
        n = ros.node
        self.commands: List[float] = []
        self.states: Dict[int, Dict[str, float]] = {}
        self.diagnostics: List[DiagnosticStatus] = []
        n.create_subscription(Float64, f'{ns}current_command',
                              lambda m: self.commands.append(m.data), SENSOR_QOS)
        self.state_sub = n.create_subscription(Float64MultiArray, f'{node}/state',
                                               self._on_state, SENSOR_QOS)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, DIAGNOSTICS_QOS)
        self.force_pub = n.create_publisher(WrenchStamped, f'{ns}force', SENSOR_QOS)
        self.reference_pub = n.create_publisher(Float64, f'{ns}reference', SENSOR_QOS)
        self.clock_pub = n.create_publisher(Clock, '/clock', 10)
        self.enable_client = n.create_client(SetBool, f'{node}/enable')
        self.params = ParamClient(ros, node)
        self.stamp = 0
        self.labels: Optional[str] = None

    def _on_state(self, msg: Float64MultiArray) -> None:
        self.labels = msg.layout.dim[0].label
        state = dict(zip(STATE_FIELDS, msg.data))
        self.states[int(round(state['stamp'] / self.period))] = state

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diagnostics += [s for s in msg.status if s.name == self.node]

    def wait_connected(self, tick=None) -> None:
        # Matched on both sides: this test's writers count the controller's readers, and
        # the controller says in /diagnostics that its readers matched them (discovery is
        # not symmetric: a sample published before the controller's side matched is
        # never delivered, docs/reliability.md "Known middleware behaviour").
        def matched() -> bool:
            for s in reversed(self.diagnostics):
                values = {kv.key: kv.value for kv in s.values}
                if 'force publishers matched' in values:
                    return (int(values['force publishers matched']) >= 1
                            and int(values['reference publishers matched']) >= 1)
            return False
        # ``tick``: called at every poll; a controller on simulated time sends its periodic
        # status only as /clock advances, and its one status at the match can reach this
        # test before the test's /diagnostics reader matched (CI: never connected)

        def connected() -> bool:
            if tick is not None:
                tick()
            return (self.force_pub.get_subscription_count() > 0
                    and self.reference_pub.get_subscription_count() > 0
                    and self.state_sub.get_publisher_count() > 0
                    and self.enable_client.service_is_ready() and matched())
        assert self.ros.spin_until(connected, TIMEOUT), 'controller not connected'

    def force(self, value: float) -> Dict[str, float]:
        """Publish one force sample (stamped ``period`` after the last); return its state."""
        self.stamp += 1
        stamp = self.stamp
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
            int(round(stamp * self.period * 1e9)), 1_000_000_000)
        msg.wrench.force.z = value
        self.force_pub.publish(msg)
        assert self.ros.spin_until(lambda: stamp in self.states, TIMEOUT), 'no state'
        return self.states[stamp]

    def silent_force(self, value: float, wait: float = 0.3) -> int:
        """Publish a sample expected to produce nothing; return the states it produced."""
        before = len(self.states), len(self.commands)
        msg = WrenchStamped()
        msg.wrench.force.z = value
        self.force_pub.publish(msg)
        self.ros.spin_for(wait)
        return len(self.states) - before[0] + len(self.commands) - before[1]

    def reference(self, value: float) -> None:
        self.reference_pub.publish(Float64(data=value))
        self.ros.spin_for(0.15)   # topics are not ordered against each other

    def enable(self, on: bool) -> SetBool.Response:
        return call(self.ros, self.enable_client, SetBool.Request(data=on), TIMEOUT)

    def set(self, atomic: bool = False, **values):
        """Set parameters (``model__b1`` for ``model.b1``); return the results."""
        return self.params.set({k.replace('__', '.'): v for k, v in values.items()}, atomic)

    def get(self, *names: str) -> list:
        """Return the values of ``names``, in order."""
        return list(self.params.get(names).values())

    def wait_diagnostic(self, level: bytes, words: str, timeout: float = TIMEOUT):
        def found():
            return any(s.level == level and words in s.message for s in self.diagnostics)
        assert self.ros.spin_until(found, timeout), \
            [(s.level, s.message) for s in self.diagnostics[-5:]]
        return [s for s in self.diagnostics if s.level == level and words in s.message][-1]

    def wait_values(self, expected: Dict[str, str], timeout: float = TIMEOUT):
        """Wait for a diagnostic whose key-values include ``expected``; return them all."""
        def latest():
            for s in reversed(self.diagnostics):
                values = {kv.key: kv.value for kv in s.values}
                if all(values.get(k) == v for k, v in expected.items()):
                    return values
            return None
        assert self.ros.spin_until(lambda: latest() is not None, timeout), \
            [{kv.key: kv.value for kv in s.values} for s in self.diagnostics[-2:]]
        return latest()


def reset_both(loop: Loop, core: GainScheduledPI) -> None:
    """Disable and re-enable: both the node and the core restart from 0 A."""
    assert loop.enable(False).success
    assert loop.enable(True).success
    core.reset(0.0)


@pytest.fixture(scope='module')
def rig():
    params_file = share_config('paper_tvp.yaml')
    with RosTestNode() as ros, NodeProcess('controller', params={'force_timeout': 3.0},
                                           ros_args=['--params-file', params_file]) as proc:
        loop = Loop(ros)
        loop.wait_connected()
        values = load_params_file(params_file)
        values['force_timeout'] = 3.0
        yield loop, GainScheduledPI(config_from_parameters(values)), proc


def test_zero_current_before_the_first_reference(rig):
    loop, _, proc = rig
    state = loop.force(4.0)
    assert state['command'] == 0.0 and math.isnan(state['reference'])
    assert loop.commands[-1] == 0.0
    assert loop.labels == ','.join(STATE_FIELDS)
    loop.wait_diagnostic(DiagnosticStatus.OK, 'waiting for the first reference')
    assert 'commanding 0 A until it arrives' in proc.output()


def test_params_file_loaded_and_command_line_overrides_it(rig):
    loop, _, _ = rig
    assert loop.get('model.b1', 'model.a1', 'model.input', 'force_timeout') == \
        [1.64e-4, [-0.9665, -3e-4], 'current_squared', 3.0]


def test_commands_match_the_core_law_in_closed_loop(rig):
    loop, core, _ = rig
    reset_both(loop, core)
    force, last = 3.2, None
    for reference in [6.0] * 15 + [8.0] * 15:
        if reference != last:
            loop.reference(reference)
            last = reference
        state = loop.force(force)
        expect = core.step(force, reference)
        assert state['reference'] == reference
        assert state['command'] == pytest.approx(expect.command, abs=1e-12)
        assert state['kp'] == pytest.approx(expect.kp) and state['ki'] == expect.ki
        assert state['saturated'] == float(expect.saturated)
        assert loop.commands[-1] == state['command']
        # a first-order lag of the command as the plant: the loop really closes
        force += 0.3 * (2.9 + 55.0 * state['command'] ** 2 - force)
    assert 0.0 <= min(loop.commands) and max(loop.commands) <= 0.4
    assert any(s['command'] > 0.1 for s in loop.states.values())


def test_reference_outside_limits_is_clamped_with_warn(rig):
    loop, core, _ = rig
    reset_both(loop, core)
    loop.reference(20.0)
    state = loop.force(5.0)
    assert state['reference'] == 12.0
    assert state['command'] == pytest.approx(core.step(5.0, 12.0).command, abs=1e-12)
    loop.wait_diagnostic(DiagnosticStatus.WARN, 'reference 20 N clamped to 12 N')
    loop.reference(6.0)


def test_non_finite_force_and_reference_never_reach_the_output(rig):
    loop, core, _ = rig
    reset_both(loop, core)
    loop.reference(6.0)
    loop.force(5.0)
    core.step(5.0, 6.0)
    assert loop.silent_force(math.nan) == 0
    assert loop.silent_force(math.inf) == 0
    loop.reference_pub.publish(Float64(data=math.nan))
    loop.ros.spin_for(0.15)
    state = loop.force(5.1)
    assert state['reference'] == 6.0
    assert state['command'] == pytest.approx(core.step(5.1, 6.0).command, abs=1e-12)
    assert all(math.isfinite(c) for c in loop.commands)
    loop.wait_diagnostic(DiagnosticStatus.WARN, 'ignored non-finite inputs')
    values = loop.wait_values({'non-finite force samples ignored': '2',
                               'non-finite references ignored': '1'})
    assert values['force samples'] != '0'


def test_enable_service_zero_current_and_bumpless_return(rig):
    loop, core, _ = rig
    loop.reference(7.0)
    state = loop.force(5.0)
    assert state['command'] > 0.0
    n = len(loop.commands)
    response = loop.enable(False)
    assert response.success and 'commanding 0 A' in response.message
    assert loop.ros.spin_until(lambda: len(loop.commands) > n, TIMEOUT)
    assert loop.commands[-1] == 0.0
    state = loop.force(5.0)
    assert state['command'] == 0.0 and state['enabled'] == 0.0
    loop.wait_diagnostic(DiagnosticStatus.OK, 'disabled')
    assert loop.enable(True).success
    core.reset(0.0)
    state = loop.force(5.0)
    expect = core.step(5.0, 7.0)
    # a repeated enable changes nothing (no reset, no bump)
    response = loop.enable(True)
    assert response.success and response.message == 'already enabled'
    assert loop.force(5.0)['command'] == pytest.approx(core.step(5.0, 7.0).command, abs=1e-12)
    # back from 0 A by the integral increment only: no proportional kick
    assert state['command'] == pytest.approx(expect.command, abs=1e-12)
    assert state['command'] == pytest.approx(
        1e-3 * math.sqrt(expect.ki * 2.0 / GRAM_FORCE), rel=1e-9)


@pytest.mark.parametrize('change, words', [
    (dict(poles=[1.2, 0.8]), 'poles must each lie in (0, 1)'),
    (dict(poles=[0.0, 0.8]), 'poles must each lie in (0, 1)'),
    (dict(model__b1=0.0), 'model.b1 must not be 0'),
    (dict(model__b1=-1e-4), 'kI'),
    (dict(max_current=1.0), 'read-only'),
    (dict(current_limits=[0.0, 0.5]), 'exceeds max_current'),
    (dict(model__input='voltage'), 'model.input must be one of'),
    (dict(reference_limits=[8.0, 2.0]), 'reference_limits'),
    (dict(reference_limits=[0.0, 1001.0]), 'reference_limits must lie within [-1000, 1000] N'),
    (dict(model__force_scale=1e-300), 'model.force_scale must be within [1e-06, 10000] N'),
    (dict(model__b1=5e-324), 'model.b1 = 4.94066e-324 is outside'),
    (dict(use_sim_time=True), 'use_sim_time is fixed at start'),
])
def test_invalid_parameters_are_refused_with_reason(rig, change, words):
    loop, _, _ = rig
    (result,) = loop.set(**change)
    assert not result.successful and words in result.reason


def test_issue_10_sequence_is_refused_through_both_parameter_services(rig):
    # accepted before the fix, and from then on every command was NaN
    loop, core, _ = rig
    reset_both(loop, core)
    loop.reference(6.0)
    (result,) = loop.set(model__input='current')
    assert result.successful
    (result,) = loop.set(model__force_scale=1e-300)
    assert not result.successful and 'model.force_scale' in result.reason
    (result,) = loop.set(atomic=True, model__force_scale=1e-300, model__a1=[-0.9, 0.0, 1e10])
    assert not result.successful
    (result,) = loop.set(model__a1=[-0.9, 0.0, 1e10])
    assert not result.successful and 'model.a1 coefficients' in result.reason
    states = [loop.force(f) for f in (5.0, 5.0, 5.5, 6.0)]
    assert all(math.isfinite(s['command']) and 0.0 <= s['command'] <= 0.4 for s in states)
    (result,) = loop.set(model__input='current_squared')
    assert result.successful
    assert all(math.isfinite(c) for c in loop.commands)


def test_extreme_references_are_clamped_without_overflow(rig):
    loop, core, _ = rig
    reset_both(loop, core)
    for value, used in ((1e308, 12.0), (-1e308, 0.0), (5e-324, 5e-324), (-0.0, 0.0),
                        (1e-300, 1e-300)):
        loop.reference(value)
        state = loop.force(5.0)
        assert state['reference'] == used
        assert state['command'] == pytest.approx(core.step(5.0, used).command, abs=1e-12)
    assert all(math.isfinite(c) and 0.0 <= c <= 0.4 for c in loop.commands)
    loop.reference(6.0)


def test_a_force_no_wire_reads_gets_no_command_and_a_warning(rig):
    loop, core, _ = rig
    reset_both(loop, core)
    loop.reference(6.0)
    assert loop.force(5.0)['command'] == pytest.approx(core.step(5.0, 6.0).command, abs=1e-12)
    for bad in (1e308, -2000.0):
        assert loop.silent_force(bad) == 0
    loop.wait_diagnostic(DiagnosticStatus.WARN, 'ignored force samples beyond +-1000 N')
    loop.wait_values({'implausible force samples ignored': '2'})
    assert loop.force(5.0)['command'] == pytest.approx(core.step(5.0, 6.0).command, abs=1e-12)


#: a set validated over reference_limits [0, 12] N whose a1 overflows at 900 N:
#: chi^400 at chi = sqrt(900 / 20) = 6.7 (the runtime guard's case)
FRAGILE = {'model__force_offset': 0.0, 'model__force_scale': 20.0,
           'model__a1': [-0.9] + [0.0] * 399 + [1e5]}


def test_a_sample_that_does_not_compute_gives_0_A_and_error_then_control_resumes(rig):
    loop, core, _ = rig
    before = dict(zip(FRAGILE, loop.get(*(name.replace('__', '.') for name in FRAGILE))))
    (result,) = loop.set(atomic=True, **FRAGILE)
    assert result.successful, result.reason
    values = load_params_file(share_config('paper_tvp.yaml'))
    values.update({name.replace('__', '.'): v for name, v in FRAGILE.items()})
    values['force_timeout'] = 3.0
    core = GainScheduledPI(config_from_parameters(values))
    try:
        _fault_and_recovery(loop, core)
    finally:
        (result,) = loop.set(atomic=True, **before)
        assert result.successful, result.reason


def _fault_and_recovery(loop, core) -> None:
    reset_both(loop, core)
    loop.reference(6.0)
    for f in (5.0, 5.0):
        assert loop.force(f)['command'] == pytest.approx(core.step(f, 6.0).command, abs=1e-12)
    assert loop.commands[-1] > 0.0
    state = loop.force(900.0)             # a plausible force where this a1 overflows
    assert core.step(900.0, 6.0).fault    # the core resets the same way
    assert state['command'] == 0.0 and loop.commands[-1] == 0.0
    status = loop.wait_diagnostic(DiagnosticStatus.ERROR, 'non-finite control law at force '
                                  '900 N, reference 6 N')
    assert status.message.endswith('0 A, state reset')
    # the first report, published at once (later ones may follow the recovery below)
    first = next(s for s in loop.diagnostics if s.message == status.message)
    assert {kv.key: kv.value for kv in first.values}['last command [A]'] == '0'
    after_error = loop.diagnostics.index(first)
    # the next sample computes: control resumes from 0 A, as the reset core
    for f in (5.0, 5.0, 5.1):
        state = loop.force(f)
        assert state['command'] == pytest.approx(core.step(f, 6.0).command, abs=1e-12)
    assert state['command'] > 0.0

    def recovered():
        return [s for s in loop.diagnostics[after_error:]
                if s.level == DiagnosticStatus.OK and s.message == 'controlling']
    assert loop.ros.spin_until(recovered, TIMEOUT), loop.diagnostics[-3:]
    values = {kv.key: kv.value for kv in recovered()[0].values}
    assert values['non-finite law samples (0 A)'] == '1'
    assert float(values['last command [A]']) == pytest.approx(state['command'], rel=1e-5)


def test_clock_source_is_fixed_at_start(rig):
    loop, _, _ = rig
    (result,) = loop.set(use_sim_time=True)
    assert not result.successful and 'switching the clock' in result.reason
    assert loop.get('use_sim_time') == [False]
    (result,) = loop.set(use_sim_time=False)       # no change: accepted
    assert result.successful


def test_refused_atomic_set_changes_nothing_and_a_valid_set_is_bumpless(rig):
    loop, core, _ = rig
    (result,) = loop.set(atomic=True, poles=[0.7, 0.7], model__b1=0.0)
    assert not result.successful and 'model.b1' in result.reason
    assert loop.get('poles', 'model.b1') == [[0.8, 0.8], 1.64e-4]
    reset_both(loop, core)
    loop.reference(6.0)
    for f in (4.0, 4.2, 4.4):
        assert loop.force(f)['command'] == pytest.approx(core.step(f, 6.0).command, abs=1e-12)
    (result,) = loop.set(atomic=True, poles=[0.7, 0.75], model__a1=[-0.96, -2e-4])
    assert result.successful
    new_values = dict(load_params_file(share_config('paper_tvp.yaml')),
                      poles=[0.7, 0.75], **{'model.a1': [-0.96, -2e-4]})
    # the accepted change is logged at INFO with the gains before and after
    (limits,) = loop.get('reference_limits')
    before = gain_range(config_from_parameters(load_params_file(share_config(
        'paper_tvp.yaml'))), tuple(limits))
    after = gain_range(config_from_parameters(new_values), tuple(limits))
    line = (f'[INFO] [controller]: model changed (model.a1, poles): {before} -> {after} '
            f'(model units, over reference_limits {limits[0]:g} .. {limits[1]:g} N)')
    assert loop.ros.spin_until(lambda: line.split('] [')[1] in _log(rig), 5.0), _log(rig)
    assert before.startswith('kp ') and after != before
    core.reconfigure(config_from_parameters(new_values))
    state = loop.force(4.4)
    expect = core.step(4.4, 6.0)
    assert state['command'] == pytest.approx(expect.command, abs=1e-12)
    assert state['kp'] == pytest.approx(-(expect.a1 + 0.7 * 0.75) / 1.64e-4)
    (result,) = loop.set(atomic=True, poles=[0.8, 0.8], model__a1=[-0.9665, -3e-4])
    assert result.successful
    core.reconfigure(config_from_parameters(load_params_file(share_config('paper_tvp.yaml'))))


def _log(rig) -> str:
    return rig[2].output()


def test_deadband_and_feedforward_options_match_the_core(rig):
    loop, core, _ = rig
    (result,) = loop.set(atomic=True, error_deadband=0.05, feedforward=True)
    assert result.successful
    tvp = load_params_file(share_config('paper_tvp.yaml'))
    optioned = GainScheduledPI(config_from_parameters(
        dict(tvp, error_deadband=0.05, feedforward=True)))
    reset_both(loop, optioned)
    loop.reference(6.0)
    commands = []
    for f in (4.0, 5.0, 5.98, 5.99, 5.99, 6.2):
        state = loop.force(f)
        assert state['command'] == pytest.approx(optioned.step(f, 6.0).command, abs=1e-12)
        commands.append(state['command'])
    assert commands[3] == commands[4]   # inside the deadband with a steady force: held
    (result,) = loop.set(atomic=True, error_deadband=0.0, feedforward=False)
    assert result.successful


def test_watchdog_zero_current_and_error_then_recovery(rig):
    loop, core, _ = rig
    (result,) = loop.set(force_timeout=0.3)
    assert result.successful
    reset_both(loop, core)
    loop.reference(6.0)
    assert loop.force(5.0)['command'] > 0.0
    n = len(loop.commands)
    status = loop.wait_diagnostic(DiagnosticStatus.ERROR, 'no force sample for 0.3 s')
    assert 'commanding 0 A' in status.message
    assert loop.ros.spin_until(lambda: len(loop.commands) > n, TIMEOUT)
    assert loop.commands[n:] == [0.0] * (len(loop.commands) - n)
    (result,) = loop.set(force_timeout=3.0)
    assert result.successful
    # back: control restarts from 0 A
    core.reset(0.0)
    state = loop.force(5.0)
    assert state['command'] == pytest.approx(core.step(5.0, 6.0).command, abs=1e-12)
    loop.wait_diagnostic(DiagnosticStatus.OK, 'controlling')


def test_paper_linear_file_in_a_namespace_and_watchdog_on_simulated_time(rig):
    # a second wire beside the module's controller: its own namespace, the same file key
    params_file = share_config('paper_linear.yaml')
    with RosTestNode() as ros, NodeProcess(
            'controller', params={'use_sim_time': True},
            ros_args=['-r', '__ns:=/left_wire', '--params-file', params_file]) as proc:
        loop = Loop(ros, namespace='left_wire')

        def clock(t: float) -> None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = int(t), int(round((t % 1) * 1e9))
            loop.clock_pub.publish(msg)
        ticks = [50.0]

        def tick() -> None:          # simulated time runs while the test connects
            ticks[0] += 0.05
            clock(ticks[0])
        loop.wait_connected(tick)
        assert loop.get('model.b1', 'model.a1', 'model.input', 'model.current_scale') == \
            [0.0284, [-0.9656], 'current', 0.4], proc.output()
        core = GainScheduledPI(config_from_parameters(load_params_file(params_file)))
        assert ros.spin_until(lambda: loop.clock_pub.get_subscription_count() > 0, TIMEOUT)
        t = 100.0
        for _ in range(15):     # 0.75 s of simulated time before any force sample
            clock(t)
            t += 0.05
            ros.spin_for(0.02)
        loop.wait_diagnostic(DiagnosticStatus.ERROR,
                             "no force sample received yet on '/left_wire/force'")
        assert loop.commands and loop.commands[-1] == 0.0
        loop.reference(6.0)
        state = loop.force(5.0)
        assert state['command'] == pytest.approx(core.step(5.0, 6.0).command, abs=1e-12)
        assert state['kp'] == pytest.approx((0.9656 - 0.64) / 0.0284)
        # wall time passes but simulated time stands still: no timeout
        ros.spin_for(1.2)
        assert loop.diagnostics[-1].level == DiagnosticStatus.OK, loop.diagnostics[-1]
        # simulated time passes force_timeout (0.5 s): 0 A and ERROR
        n_errors = sum(s.level == DiagnosticStatus.ERROR for s in loop.diagnostics)
        for _ in range(20):
            t += 0.05
            clock(t)
            ros.spin_for(0.02)
        loop.wait_diagnostic(DiagnosticStatus.ERROR, 'no force sample for 0.5 s')
        assert loop.commands[-1] == 0.0
        assert sum(s.level == DiagnosticStatus.ERROR for s in loop.diagnostics) > n_errors
