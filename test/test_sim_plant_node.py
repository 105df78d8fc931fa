"""The installed ``sim_plant`` executable: wall time, lockstep, watchdog, parameters."""
import signal
import time
from typing import List, Tuple

from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
import pytest
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from rig_support import RigClient
from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.backends import SimulatedRig
from sma_hw.plant.presets import preset

pytestmark = pytest.mark.ros


def stamp_s(msg: WrenchStamped) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def law(force: float) -> float:
    """Return the command of a deterministic test-side P controller around 0.25 A."""
    return min(max(0.25 + 0.08 * (7.0 - force), 0.0), 0.4)


def lockstep_run(seed: int, samples: int, **extra) -> Tuple[List[Tuple[float, float]],
                                                            List[float], List[float], float,
                                                            dict]:
    """
    Close a loop with ``law`` on a lockstep sim_plant.

    Return the (stamp, force) trace, the commands sent, the currents
    received, the wall time [s] and the last diagnostics values.
    """
    params = {'lockstep': True, 'seed': seed, 'lockstep_timeout': 5.0, **extra}
    with NodeProcess('sim_plant', params=params) as sim, RosTestNode() as ros:
        trace, commands = [], []

        def on_force(msg: WrenchStamped) -> None:
            trace.append((stamp_s(msg), msg.wrench.force.z))
            if len(trace) < samples:
                commands.append(law(msg.wrench.force.z))
                rig.command(commands[-1])

        # one force reader: sim_plant's writer counts one and starts, so a second
        # reader here could still be unmatched on its side at sample 0 (stop 22's CI:
        # the trace began at 0.05 s)
        rig = RigClient(ros, 'sim_plant', commands=False, on_force=on_force)
        # sim_plant starts when it sees a current_command publisher and its force
        # matched (its writer's view).  This side's reader matching sim_plant's writer
        # can come later (asymmetric discovery, bench/discovery_race.py): sample 0
        # would be dropped.  So the command publisher exists only once this reader
        # matched, which is the peer's part of the lockstep start (docs/reliability.md).
        assert ros.spin_until(lambda: rig.force_sub.get_publisher_count() >= 1
                              and rig.current_sub.get_publisher_count() >= 1, 20.0), \
            sim.output()
        rig.command_pub = ros.node.create_publisher(Float64, 'current_command', SENSOR_QOS)
        # (its writer matches sim_plant's long-discovered command reader at creation)
        assert rig.command_pub.get_subscription_count() >= 1 or ros.spin_until(
            lambda: rig.command_pub.get_subscription_count() >= 1, 20.0)
        assert ros.spin_until(lambda: trace, 20.0), sim.output()
        start = time.monotonic()
        assert ros.spin_until(lambda: len(trace) >= samples, 60.0), sim.output()
        wall = time.monotonic() - start
        ros.spin_for(0.2)
        assert rig.diagnostics, sim.output()
        return trace, commands, list(rig.currents), wall, rig.diagnostics[-1][2]


def answered(currents: List[float], commands: List[float]) -> List[float]:
    """
    Return the currents that answered ``commands``, one each.

    The node also publishes the 0 A it applies at activation, while this
    test's ``current`` subscription may not be matched yet (volatile QoS):
    that message arrives in some runs and not in others.  Nothing else is
    published in a lockstep run, so the answers are the last
    ``len(commands)`` currents and at most that one 0 A precedes them.
    """
    extra = len(currents) - len(commands)
    assert extra in (0, 1), f'{len(currents)} currents for {len(commands)} commands'
    assert currents[:extra] == [0.0] * extra, currents[:extra]
    return currents[extra:]


def test_lockstep_is_deterministic_for_a_seed_and_faster_than_real_time():
    samples = 300
    first, commands, currents, wall, values = lockstep_run(seed=7, samples=samples)
    again, commands_again, currents_again, _, _ = lockstep_run(seed=7, samples=samples)
    other, _, _, _, _ = lockstep_run(seed=8, samples=samples)
    assert len(first) == samples and first == again[:samples]
    assert len(commands) == samples - 1 and commands == commands_again
    # every command applied as sent (the law stays within max_current), in both runs
    assert answered(currents, commands) == commands
    assert answered(currents_again, commands_again) == commands
    assert [f for _, f in first] != [f for _, f in other[:samples]]    # the seed matters
    # sample k is stamped k / sample_rate: no sample lost at the start, none skipped
    assert [t for t, _ in first] == pytest.approx([k / 20.0 for k in range(samples)])
    assert values['lockstep_timeouts'] == '0'
    simulated = first[-1][0] - first[1][0]
    assert simulated > wall, f'{simulated:.2f} s simulated in {wall:.2f} s of wall time'
    # the loop did something physical: heating above the preload, and the law saturated
    assert max(f for _, f in first) > 5.0
    assert max(commands) == 0.4


def test_lockstep_handshake_waits_and_watchdog_runs_on_simulated_time():
    # lockstep_timeout 5 s while this side answers (no race against wall time), then
    # 0.02 s so that simulated time runs on without commands and the watchdog trips
    params = {'lockstep': True, 'lockstep_timeout': 5.0, 'command_timeout': 0.25}
    with NodeProcess('sim_plant', params=params) as sim, RosTestNode() as ros:
        clocks, zero_at, answered, pub = [], [], [], []
        clock_sub = ros.node.create_subscription(Clock, '/clock', clocks.append, SENSOR_QOS)

        def on_force(msg):
            if pub and len(answered) < 40:       # (nothing comes before pub exists)
                answered.append(stamp_s(msg))
                pub[0].publish(Float64(data=0.35))

        # one force reader (see lockstep_run); no command publisher yet
        rig = RigClient(ros, 'sim_plant', commands=False, on_force=on_force)

        def on_current(msg):
            if msg.data == 0.0 and answered and not zero_at:
                zero_at.append(len(rig.forces))

        current_sub = ros.node.create_subscription(Float64, 'current', on_current, SENSOR_QOS)
        assert rig.wait_diagnostic(lambda lvl, msg, v: 'lockstep: waiting' in msg, 15.0), \
            sim.output()
        # this side matched sim_plant's writers before the command publisher exists
        # (docs/reliability.md, "Known middleware behaviour")
        assert ros.spin_until(lambda: all(sub.get_publisher_count() >= 1 for sub in (
            clock_sub, current_sub, rig.force_sub, rig.current_sub)), 20.0), \
            sim.output()
        assert rig.forces == [] and clocks == []  # nothing is sampled before the peers exist
        pub.append(ros.node.create_publisher(Float64, 'current_command', SENSOR_QOS))
        assert ros.spin_until(lambda: len(answered) == 40, 30.0), sim.output()
        assert rig.set_param('lockstep_timeout', 0.02).successful
        assert ros.spin_until(lambda: zero_at, 20.0), sim.output()
        assert stamp_s(rig.forces[0]) == 0.0 and clocks[0].clock.sec == 0
        assert answered == pytest.approx([k / 20.0 for k in range(40)])   # none skipped
        # the last command answered sample 39; 0.25 s = 5 samples of simulated time later
        # (checked at the next sample) the current is off
        assert 40 + 4 <= zero_at[0] <= 40 + 7, zero_at
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 1 and 'watchdog' in msg
                                   and int(v['lockstep_timeouts']) > 0, 5.0)


def test_wall_time_default_lifecycle_limits_and_plant_overrides():
    params = {'plant.preload': 3.5, 'seed': 2}
    with NodeProcess('sim_plant', params=params) as sim, RosTestNode() as ros:
        rig = RigClient(ros, 'sim_plant')
        assert rig.wait_connected(), sim.output()
        assert rig.state() == 'active'                 # autostart is true for sim_plant
        # no command yet: the current held (0 A) is still published at every sample
        assert ros.spin_until(lambda: len(rig.currents) >= 10, 5.0), rig.currents
        assert set(rig.currents) == {0.0}
        assert not rig.transition_id(Transition.TRANSITION_CONFIGURE)   # invalid from active
        assert rig.state() == 'active' and sim.alive()
        refused = ("transition 1 'configure' refused: not available from 'active' "
                   "(available: 4 'deactivate', 7 'shutdown')")
        assert ros.spin_until(lambda: refused in sim.output(), 5.0), sim.output()
        assert 'No transition matching' not in sim.output()       # rcl never saw the id
        assert ros.spin_until(lambda: len(rig.forces) >= 3, 5.0)
        n = len(rig.forces)
        ros.spin_for(1.0)
        assert 14 <= len(rig.forces) - n <= 26         # 20 Hz on wall time
        assert rig.last_force() == pytest.approx(3.5, abs=0.1)   # the overridden preload
        assert rig.get_param('plant.preload') == 3.5
        assert rig.get_param('plant.diameter') == pytest.approx(0.203e-3)  # preset value
        refused = rig.set_param('plant.preload', 5.0)
        assert not refused.successful and 'read-only' in refused.reason
        # the rate a running controller's model was identified at: fixed while active
        refused = rig.set_param('sample_rate', 50.0)
        assert not refused.successful and refused.reason.startswith(
            'sample_rate cannot change while active (sampling at 20 Hz): deactivate first')
        assert rig.get_param('sample_rate') == 20.0
        assert not rig.set_param('max_current', 2.0).successful

        for _ in range(10):
            rig.command(5.0)
            ros.spin_for(0.05)
        assert rig.currents and max(rig.currents) == 0.4   # clamped to max_current
        # no further command: the watchdog (command_timeout 0.5 s) sets 0 A
        assert ros.spin_until(lambda: rig.currents[-1] == 0.0, 3.0)
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 1 and 'watchdog' in msg, 3.0)

        rig.command(0.3)
        assert ros.spin_until(lambda: rig.currents[-1] == 0.3, 3.0)
        assert rig.transition('deactivate')
        assert rig.currents[-1] == 0.0
        n = len(rig.currents)
        rig.command(0.3)
        ros.spin_for(0.3)
        assert len(rig.currents) == n                       # inactive: nothing applied
        assert rig.set_param('sample_rate', 50.0).successful   # inactive: it may change
        assert rig.transition('activate')
        n = len(rig.forces)
        ros.spin_for(1.0)
        assert 35 <= len(rig.forces) - n <= 65         # 50 Hz on wall time
        sim.signal(signal.SIGTERM)
        sim.proc.wait(10)
        assert sim.proc.returncode == 0


def replay(rig: SimulatedRig, commands: List[float], samples: int) -> List[float]:
    """Return the forces ``rig`` reads when driven, sample by sample, with ``commands``."""
    rig.open()
    rig.apply(0.0, 0.0)
    forces = []
    for k in range(samples):
        t = k * 50_000_000 * 1e-9
        forces.append(rig.sample(t).force)
        if k < len(commands):
            rig.apply(commands[k], t)
    return forces


def test_physics_selects_the_family_and_its_first_preset():
    # physics:=sublayer with no preset is the sublayer family's sublayer_ht wire, sample
    # for sample what the in-process backend of that family gives for the same commands
    samples = 200
    trace, commands, _, _, _ = lockstep_run(seed=7, samples=samples, physics='sublayer')
    expected = replay(SimulatedRig(preset('sublayer_ht'), seed=7, physics='sublayer'),
                      commands, samples)
    assert [f for _, f in trace] == expected
    # same constants, the other law
    assert replay(SimulatedRig(preset('sublayer_ht'), seed=7), commands, samples) != expected


@pytest.mark.parametrize('params, text', [
    ({'preset': 'nope'}, "unknown plant preset 'nope'; choose one of: paper_rig, flexinol_ht"),
    ({'physics': 'brinson'}, "unknown physics 'brinson'; choose one of: cosine, sublayer"),
    ({'physics': 'sublayer', 'preset': 'paper_rig'},
     "unknown plant preset 'paper_rig'; choose one of: sublayer_ht, bias_spring (it is a "
     'cosine preset: -p physics:=cosine)'),
    ({'plant.diameter': -1.0}, 'diameter must be > 0'),
    ({'plant.length': 'long'}, "Trying to set parameter 'plant.length' to 'long'"),
])
def test_bad_plant_parameters_are_refused_at_start(params, text):
    with NodeProcess('sim_plant', params=params) as sim:
        sim.proc.wait(20)
        assert sim.proc.returncode == 2, sim.output()
        assert text in sim.output()
