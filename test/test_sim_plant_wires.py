"""
Several wires in one ``sim_plant`` under one lockstep clock, and the refused second clock.

Real processes over DDS: the installed ``sim_plant`` and one installed
``controller`` per wire.  The parameter checks of ``wire_set`` are tested
directly (no ROS).
"""
import os
from contextlib import ExitStack
from typing import Dict, List, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
import pytest
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray

from ros_services import change_state, ParamClient
from sma_control.nodes.controller_node import STATE_FIELDS
from sma_control.rosutil.errors import ConfigurationError
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.nodes.wire_set import plan_wires, validate_wires

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config', 'sim_tvp.yaml')
#: wire -> (preset, seed, constant reference [N])
WIRES = {'left_wire': ('paper_rig', 1, 6.0), 'right_wire': ('flexinol_ht', 2, 5.0)}
SAMPLES = 150
SIM = {'lockstep': True, 'use_sim_time': True, 'autostart': False, 'lockstep_timeout': 5.0}

#: the observer keeps every row and clock tick: a lockstep loop on the EventsExecutor can
#: outrun this process's executor by more than SENSOR_QOS's 500 samples (on a loaded
#: machine it lost a block of 71-81 rows: docs/reliability.md, "Known middleware behaviour")
DEEP = QoSProfile(depth=50000)
#: the columns of the controller's ~/state a trace keeps
COLUMNS = [STATE_FIELDS.index(name) for name in ('stamp', 'force', 'command')]

Trace = List[Tuple[float, ...]]


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def closed_loops(plant: NodeProcess, wires: List[str],
                 ros: RosTestNode) -> Tuple[Dict[str, Trace], List[float], Dict[str, dict]]:
    """
    Close each wire's loop with its own controller and record SAMPLES samples.

    The controllers get their constant reference before simulated time
    starts (checked on their diagnostics), so every answer uses it and the
    trace depends only on the wire's preset, seed and reference.  The trace
    is the controller's own record (``~/state``: stamp, force, command per
    sample): a test-side ``force`` subscriber would let the plant's start-up
    handshake pass before the controller's subscription matched.  Return the
    trace per wire, the /clock stamps and each wire's last diagnostics
    (values plus 'hardware_id').
    """
    traces: Dict[str, Trace] = {w: [] for w in wires}
    clocks: List[float] = []
    diags: Dict[str, dict] = {}
    waiting: Dict[str, bool] = {w: True for w in wires}
    node = ros.node

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            wire, _, name = status.name.partition('/')
            if wire in waiting and name == 'controller':
                waiting[wire] = 'waiting for the first reference' in status.message
            if wire in waiting and name == 'sim_plant':
                diags[wire] = dict({kv.key: kv.value for kv in status.values},
                                   hardware_id=status.hardware_id)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(stamp_s(m.clock)),
                             DEEP)
    references = {}
    for wire in wires:
        node.create_subscription(
            Float64MultiArray, f'/{wire}/controller/state',
            lambda m, t=traces[wire]: t.append(tuple(m.data[i] for i in COLUMNS)), DEEP)
        references[wire] = node.create_publisher(Float64, f'/{wire}/reference', SENSOR_QOS)
    assert ros.spin_until(lambda: all(
        references[w].get_subscription_count() > 0
        and node.count_publishers(f'/{w}/current_command') > 0
        and node.count_subscribers(f'/{w}/force') > 0 for w in wires), 30.0), plant.output()
    for wire in wires:
        references[wire].publish(Float64(data=WIRES[wire][2]))
    assert ros.spin_until(lambda: not any(waiting.values()), 20.0), waiting
    for wire in wires:
        for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            assert change_state(ros, f'/{wire}/sim_plant', transition), plant.output()
    assert ros.spin_until(lambda: all(len(t) >= SAMPLES for t in traces.values()), 120.0), \
        f'{ {w: len(t) for w, t in traces.items()} }\n{plant.output()}'
    ros.spin_for(1.2)                          # one more diagnostics period
    return {w: t[:SAMPLES] for w, t in traces.items()}, clocks, diags


def run(wires: List[str], multi: bool) -> Tuple[Dict[str, Trace], List[float], Dict[str, dict]]:
    """Run the wires' loops: one multi-wire sim_plant, or one single-wire sim_plant (one wire)."""
    with ExitStack() as stack:
        for wire in wires:
            stack.enter_context(NodeProcess(
                'controller', params={'use_sim_time': True},
                ros_args=['--params-file', CONFIG, '-r', f'__ns:=/{wire}']))
        if multi:
            params = dict(SIM, wires=wires, presets=[WIRES[w][0] for w in wires],
                          seeds=[WIRES[w][1] for w in wires])
            plant = stack.enter_context(NodeProcess('sim_plant', params=params))
        else:
            (wire,) = wires
            params = dict(SIM, preset=WIRES[wire][0], seed=WIRES[wire][1])
            plant = stack.enter_context(NodeProcess('sim_plant', params=params,
                                                    ros_args=['-r', f'__ns:=/{wire}']))
        ros = stack.enter_context(RosTestNode())
        return closed_loops(plant, wires, ros)


@pytest.mark.ros
def test_two_wires_under_one_clock_give_each_wire_its_single_wire_trace():
    wires = list(WIRES)
    together, clocks, diags = run(wires, multi=True)
    period = [k / 20.0 for k in range(SAMPLES)]
    for wire in wires:
        assert diags[wire]['lockstep_timeouts'] == '0', diags[wire]
        assert diags[wire]['hardware_id'] == wire
        alone, _, diags_alone = run([wire], multi=False)
        assert diags_alone[wire]['lockstep_timeouts'] == '0', diags_alone[wire]
        # the same forces and commands, sample by sample
        assert together[wire] == alone[wire], wire
        # one clock: sample k of every wire stamped k / sample_rate, none lost or repeated
        assert [row[0] for row in together[wire]] == pytest.approx(period)
        # the loop did something physical: the force rose from the preload toward the reference
        assert max(row[1] for row in together[wire]) > 4.5, together[wire][-5:]
    # the wires differ (preset, seed, reference), so the comparison above could fail
    assert [row[1] for row in together['left_wire']] != \
        [row[1] for row in together['right_wire']]
    # one clock: never a step backward, one message per sample
    assert clocks and all(b - a == pytest.approx(0.05) for a, b in zip(clocks, clocks[1:]))


@pytest.mark.ros
@pytest.mark.parametrize('second', [
    {'lockstep': True},
    {'lockstep': True, 'wires': ['c_wire', 'd_wire']},
], ids=['single', 'wires'])
def test_a_second_lockstep_clock_is_refused_at_start(second):
    with NodeProcess('sim_plant', params={'lockstep': True},
                     ros_args=['-r', '__ns:=/a_wire']) as first, RosTestNode() as ros:
        forces: List[float] = []
        command = ros.node.create_publisher(Float64, '/a_wire/current_command', SENSOR_QOS)

        def on_force(msg: WrenchStamped) -> None:
            forces.append(msg.wrench.force.z)
            command.publish(Float64(data=0.1))

        ros.node.create_subscription(WrenchStamped, '/a_wire/force', on_force, SENSOR_QOS)
        assert ros.spin_until(lambda: len(forces) > 5, 30.0), first.output()
        with NodeProcess('sim_plant', params=second,
                         ros_args=['-r', '__ns:=/b_wire']) as other:
            assert ros.spin_until(lambda: not other.alive(), 30.0), other.output()
            out = other.output()
            assert other.proc.returncode == 2, out
            assert ('[sim_plant] error: lockstep: /a_wire/sim_plant already publishes /clock; '
                    'a second lockstep clock would step simulated time backward') in out, out
            assert 'wires:=[left_wire,right_wire]' in out
        n = len(forces)
        assert ros.spin_until(lambda: len(forces) > n + 5, 10.0)   # the first runs on
        assert first.alive()


@pytest.mark.ros
def test_wire_parameters_that_do_not_fit_are_refused_at_start(tmp_path):
    params = {'wires': ['left_wire', 'right_wire'], 'seeds': [1]}
    with NodeProcess('sim_plant', params=params) as sim:
        sim.proc.wait(20)
        assert sim.proc.returncode == 2, sim.output()
        assert ('[sim_plant] error: invalid parameters: seeds has 1 values for 2 wires'
                in sim.output())
    # one wire keyed by its node name in a params file, at another sample rate
    params_file = tmp_path / 'wires.yaml'
    params_file.write_text('/right_wire/sim_plant:\n  ros__parameters:\n'
                           '    sample_rate: 50.0\n')
    with NodeProcess('sim_plant', params={'wires': ['left_wire', 'right_wire'],
                                          'lockstep': True},
                     ros_args=['--params-file', str(params_file)]) as sim:
        sim.proc.wait(20)
        assert sim.proc.returncode == 2, sim.output()
        assert ('[sim_plant] error: invalid parameters: wires: every wire of one sim_plant '
                'has the same sample_rate (left_wire: 20.0, right_wire: 50.0); set it once '
                'for all wires') in sim.output()


def test_wire_plans_and_their_refusals():
    values = {'wires': ['left_wire', 'right_wire'], 'presets': [], 'seeds': [4, 5]}
    assert plan_wires('/rig', values) == [('left_wire', '/rig/left_wire', {'seed': 4}),
                                          ('right_wire', '/rig/right_wire', {'seed': 5})]
    assert plan_wires('/', dict(values, seeds=[])) == [('left_wire', '/left_wire', {}),
                                                       ('right_wire', '/right_wire', {})]
    assert plan_wires('/', {'wires': [], 'presets': [], 'seeds': []}) == []
    # a preset names its physics family, so one process can mix the families
    mixed = {'wires': ['a', 'b'], 'presets': ['paper_rig', 'bias_spring'], 'seeds': []}
    assert plan_wires('/', mixed) == [
        ('a', '/a', {'preset': 'paper_rig', 'physics': 'cosine'}),
        ('b', '/b', {'preset': 'bias_spring', 'physics': 'sublayer'})]
    bad = [
        ({'wires': ['left wire']}, "wires: 'left wire' is not a wire name"),
        ({'wires': ['2nd']}, "wires: '2nd' is not a wire name"),
        ({'wires': ['a', 'a']}, 'wires: a given twice'),
        ({'wires': [], 'presets': ['paper_rig']}, 'presets is given without wires'),
        ({'wires': ['a', 'b'], 'presets': ['paper_rig']}, 'presets has 1 values for 2 wires'),
        ({'wires': ['a'], 'presets': ['nope']}, "presets: unknown plant preset 'nope'"),
    ]
    for given, text in bad:
        values = dict({'wires': [], 'presets': [], 'seeds': []}, **given)
        assert text in validate_wires(values)
        with pytest.raises(ConfigurationError, match='invalid parameters: '):
            plan_wires('/', values)


@pytest.mark.ros
def test_a_wire_leaves_and_rejoins_the_clock_through_its_lifecycle():
    """The first wire (whose node carries the clock) deactivated: the other runs on."""
    params = {'wires': ['l_wire', 'r_wire'], 'lockstep': True, 'lockstep_timeout': 5.0}
    with NodeProcess('sim_plant', params=params) as sim, RosTestNode() as ros:
        stamps: Dict[str, List[float]] = {'l_wire': [], 'r_wire': []}
        for wire, seen in stamps.items():
            pub = ros.node.create_publisher(Float64, f'/{wire}/current_command', SENSOR_QOS)

            def on_force(msg: WrenchStamped, seen=seen, pub=pub) -> None:
                seen.append(stamp_s(msg.header.stamp))
                pub.publish(Float64(data=0.2))

            ros.node.create_subscription(WrenchStamped, f'/{wire}/force', on_force, SENSOR_QOS)
        left, right = stamps['l_wire'], stamps['r_wire']
        assert ros.spin_until(lambda: len(left) >= 20, 30.0), sim.output()
        assert change_state(ros, '/l_wire/sim_plant', Transition.TRANSITION_DEACTIVATE)
        n_left, n_right = len(left), len(right)
        assert ros.spin_until(lambda: len(right) >= n_right + 40, 20.0), sim.output()
        assert len(left) == n_left                         # the left wire takes no samples
        assert change_state(ros, '/l_wire/sim_plant', Transition.TRANSITION_ACTIVATE)
        assert ros.spin_until(lambda: len(left) >= n_left + 20, 20.0), sim.output()
        ros.spin_for(0.2)
        # one clock throughout: the right wire's samples one period apart, never repeated
        assert all(b - a == pytest.approx(0.05) for a, b in zip(right, right[1:])), right
        # the left wire rejoined at a later sample of that clock, then kept step with it
        rejoined = left[n_left:]
        assert rejoined[0] > left[n_left - 1] + 40 * 0.05
        assert set(rejoined[:10]) <= set(right)
        assert all(b - a == pytest.approx(0.05) for a, b in zip(rejoined, rejoined[1:]))
        assert sim.alive() and 'lockstep: peers found' in sim.output()
        # the set's parameters, as every wire reports them, fixed while it runs
        params = ParamClient(ros, '/r_wire/sim_plant')
        assert params.get_one('wires') == ['l_wire', 'r_wire']
        assert params.get_one('seeds') == []
        refused = params.set_one('wires', ['l_wire'])
        assert not refused.successful and refused.reason == \
            'wires is fixed at start (-p wires:=[...])'
        refused = params.set_one('sample_rate', 50.0)
        assert not refused.successful and 'while active' in refused.reason   # every rig
        # inactive, a wire still keeps the one rate of its clock
        assert change_state(ros, '/l_wire/sim_plant', Transition.TRANSITION_DEACTIVATE)
        refused = ParamClient(ros, '/l_wire/sim_plant').set_one('sample_rate', 50.0)
        assert not refused.successful and 'one for every wire' in refused.reason
        # a wire's shutdown ends that wire; the process ends with the last one
        assert change_state(ros, '/l_wire/sim_plant', Transition.TRANSITION_INACTIVE_SHUTDOWN)
        n_right = len(right)
        assert ros.spin_until(lambda: len(right) >= n_right + 20, 20.0), sim.output()
        assert sim.alive()
        assert change_state(ros, '/r_wire/sim_plant', Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert sim.proc.wait(10) == 0, sim.output()
