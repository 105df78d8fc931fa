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
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from ros_services import change_state
from sma_control.rosutil.errors import ConfigurationError
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.nodes.wire_set import plan_wires, validate_wires

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config', 'sim_tvp.yaml')
#: wire -> (preset, seed, constant reference [N])
WIRES = {'left_wire': ('paper_rig', 1, 6.0), 'right_wire': ('flexinol_ht', 2, 5.0)}
SAMPLES = 150
SIM = {'lockstep': True, 'use_sim_time': True, 'autostart': False, 'lockstep_timeout': 5.0}

Trace = List[Tuple[float, float]]


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def closed_loops(plant: NodeProcess, wires: List[str],
                 ros: RosTestNode) -> Tuple[Dict[str, Trace], List[float], Dict[str, dict]]:
    """
    Close each wire's loop with its own controller and record SAMPLES force samples.

    The controllers get their constant reference before simulated time
    starts (checked on their diagnostics), so every answer uses it and the
    trace depends only on the wire's preset, seed and reference.  Return the
    (stamp, force) trace per wire, the /clock stamps and each wire's last
    diagnostics (values plus 'hardware_id').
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
                             SENSOR_QOS)
    references = {}
    for wire in wires:
        node.create_subscription(
            WrenchStamped, f'/{wire}/force',
            lambda m, t=traces[wire]: t.append((stamp_s(m.header.stamp), m.wrench.force.z)),
            SENSOR_QOS)
        references[wire] = node.create_publisher(Float64, f'/{wire}/reference', SENSOR_QOS)
    assert ros.spin_until(lambda: all(
        references[w].get_subscription_count() > 0
        and node.count_publishers(f'/{w}/current_command') > 0
        and node.count_subscribers(f'/{w}/force') > 1 for w in wires), 30.0), plant.output()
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
        alone, _, _ = run([wire], multi=False)
        assert together[wire] == alone[wire], wire
        # one clock: sample k of every wire stamped k / sample_rate, none lost or repeated
        assert [t for t, _ in together[wire]] == pytest.approx(period)
        assert diags[wire]['lockstep_timeouts'] == '0', diags[wire]
        assert diags[wire]['hardware_id'] == wire
        # the loop did something physical: the force rose from the preload toward the reference
        assert max(f for _, f in together[wire]) > 4.5, together[wire][-5:]
    # the wires differ (preset, seed, reference), so the comparison above could fail
    assert [f for _, f in together['left_wire']] != [f for _, f in together['right_wire']]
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
def test_wire_parameters_that_do_not_fit_are_refused_at_start():
    params = {'wires': ['left_wire', 'right_wire'], 'seeds': [1]}
    with NodeProcess('sim_plant', params=params) as sim:
        sim.proc.wait(20)
        assert sim.proc.returncode == 2, sim.output()
        assert ('[sim_plant] error: invalid parameters: seeds has 1 values for 2 wires'
                in sim.output())


def test_wire_plans_and_their_refusals():
    values = {'wires': ['left_wire', 'right_wire'], 'presets': [], 'seeds': [4, 5]}
    assert plan_wires('/rig', values) == [('left_wire', '/rig/left_wire', {'seed': 4}),
                                          ('right_wire', '/rig/right_wire', {'seed': 5})]
    assert plan_wires('/', dict(values, seeds=[])) == [('left_wire', '/left_wire', {}),
                                                       ('right_wire', '/right_wire', {})]
    assert plan_wires('/', {'wires': [], 'presets': [], 'seeds': []}) == []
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
