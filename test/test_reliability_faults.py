"""
Faults a wire rig meets, against the installed executables over real DDS.

* force dropouts (shorter and longer than ``force_timeout``) and bursts of
  NaN samples: the controller's commands are replayed exactly by the core
  law with the same samples (NaN samples absent, a reset at the timeout);
* duplicated and out-of-order stamps: ignored (no command, a WARN), the loop
  goes on; an unstamped sample or a restarted time base is answered;
* a 10 kHz reference flood: every force sample is still answered;
* the controller killed and restarted under a running ``sim_plant``: the
  plant's watchdog writes 0 A, the new controller resumes from 0 A without
  a proportional kick and tracks again; then the plant restarted under the
  running controller: force timeout, 0 A, ERROR, and control resumes.

Here the test process plays the plant (it publishes ``force``) wherever the
exact samples matter, and the real ``sim_plant`` wherever the physics does.
"""
import math
import signal
import time
from typing import List, Tuple

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64, Float64MultiArray

from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.core.controller import GainScheduledPI
from sma_control.core.parameters import config_from_parameters
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros

#: the test's own readers keep everything (a miss is then the node's)
DEEP = QoSProfile(depth=50000)
REFERENCE = 6.0
PERIOD = 0.02                # s between the test's force samples (50 Hz)


class FakePlant:
    """The test as the plant: publishes force and reference, records the controller."""

    def __init__(self, ros: RosTestNode) -> None:
        n = ros.node
        self.ros = ros
        self.force = n.create_publisher(WrenchStamped, 'force', SENSOR_QOS)
        self.reference = n.create_publisher(Float64, 'reference', SENSOR_QOS)
        self.commands: List[float] = []
        self.states: List[Tuple[float, ...]] = []
        self.diagnostics: List[Tuple[int, str]] = []
        n.create_subscription(Float64, 'current_command',
                              lambda m: self.commands.append(m.data), DEEP)
        n.create_subscription(Float64MultiArray, '/controller/state',
                              lambda m: self.states.append(tuple(m.data)), DEEP)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, DEEP)
        self.t_ns = 1_000_000_000_000

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.endswith('controller'):
                self.diagnostics.append((ord(s.level), s.message))

    def wait_ready(self, proc: NodeProcess) -> None:
        """Wait for the controller, give it its reference."""
        assert self.ros.spin_until(lambda: self.force.get_subscription_count() > 0
                                   and self.reference.get_subscription_count() > 0,
                                   20.0), proc.output()
        self.ros.spin_for(0.3)
        self.reference.publish(Float64(data=REFERENCE))
        self.ros.spin_for(0.3)

    def sample(self, force: float, stamp_ns: int = None) -> int:
        """Publish one force sample, stamped with the next 20 ms tick unless told."""
        if stamp_ns is None:
            self.t_ns += int(PERIOD * 1e9)
            stamp_ns = self.t_ns
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.wrench.force.z = force
        self.force.publish(msg)
        return stamp_ns

    def stream(self, forces) -> None:
        """Publish samples at 50 Hz, spinning in between."""
        for f in forces:
            self.sample(f)
            self.ros.spin_for(PERIOD)


def assert_commands_safe(commands: List[float], hi: float = 0.4) -> None:
    """Every command is a number inside [0, hi] A."""
    bad = [c for c in commands if not (math.isfinite(c) and 0.0 <= c <= hi)]
    assert not bad, bad[:10]


def test_dropouts_and_nan_bursts_give_exactly_the_core_law_with_a_reset_at_timeout():
    ramp = [3.0 + 0.05 * k for k in range(25)]
    with RosTestNode('fake_plant') as ros, NodeProcess('controller') as ctl:
        plant = FakePlant(ros)
        plant.wait_ready(ctl)
        plant.stream(ramp[:10])
        plant.stream([math.nan] * 10 + [math.inf, -math.inf])      # a burst of bad samples
        plant.stream(ramp[10:15])
        ros.spin_for(0.2)                                          # dropout < force_timeout
        plant.stream(ramp[15:20])
        n_before = len(plant.commands)
        ros.spin_for(1.2)                                          # dropout > force_timeout
        timeout_zeros = plant.commands[n_before:]
        plant.stream(ramp[20:25])
        ros.spin_until(lambda: len(plant.states) >= 25, 3.0)
        assert ctl.alive(), ctl.output()

    answered = [s for s in plant.states if not math.isnan(s[1])]
    assert [s[2] for s in answered] == ramp           # every finite sample, no NaN one
    assert timeout_zeros and set(timeout_zeros) == {0.0}
    assert any(lvl == 2 and 'no force sample' in msg for lvl, msg in plant.diagnostics)
    assert any(lvl == 1 and 'non-finite' in msg for lvl, msg in plant.diagnostics)
    pi = GainScheduledPI(config_from_parameters({}))
    replay = []
    for k, f in enumerate(ramp):
        if k == 20:
            pi.reset(0.0)                               # what the timeout does
        replay.append(pi.step(f, REFERENCE).command)
    assert [s[8] for s in answered] == pytest.approx(replay, abs=1e-12)
    assert_commands_safe(plant.commands)


def test_duplicated_and_out_of_order_stamps_stay_safe_and_control_goes_on():
    with RosTestNode('fake_plant') as ros, NodeProcess('controller') as ctl:
        plant = FakePlant(ros)
        plant.wait_ready(ctl)
        plant.stream([3.0] * 5)
        t = plant.t_ns
        sent = []
        for stamp, force in ((t, 3.1), (t, 3.1), (t - 40_000_000, 3.2), (t + 1, 2.9),
                             (0, 3.0), (t + 10 ** 12, 3.0), (t - 10 ** 9, 3.05)):
            sent.append(plant.sample(force, stamp))         # dup, older, tiny step, epoch,
            ros.spin_for(PERIOD)                            # far future, back again
        plant.stream([3.0 + 0.1 * k for k in range(10)])
        ros.spin_until(lambda: len(plant.states) >= 19, 3.0)
        ros.spin_for(0.5)                                   # nothing more may come
        assert ctl.alive(), ctl.output()
        assert 'duplicated or out of order' in ctl.output()
    # the repeat of the last stamp, its duplicate and the 40 ms older sample
    # are ignored; the rest (newer, unstamped, far future, a restarted time
    # base far in the past) are answered in arrival order
    stamps = [round(s[0] * 1e9) for s in plant.states[5:9]]
    assert stamps == pytest.approx(sent[3:], abs=1000)
    assert len(plant.states) == 19
    assert_commands_safe(plant.commands)
    assert all(math.isfinite(v) for s in plant.states for v in s if not math.isnan(v))


def test_a_reference_flood_at_10_khz_does_not_starve_the_force_samples():
    with RosTestNode('fake_plant') as ros, NodeProcess('controller') as ctl:
        plant = FakePlant(ros)
        plant.wait_ready(ctl)
        refs = [4.0, 8.0, -50.0, 1e6, math.nan, 7.0, 6.5, math.inf, 5.0, 6.0]
        start = time.monotonic()
        sent = 0
        forces = 0
        next_force = start
        while time.monotonic() - start < 2.0:
            now = time.monotonic()
            if now >= next_force:
                plant.sample(4.0 + 0.01 * forces)
                forces += 1
                next_force += PERIOD
            for value in refs:                              # 10 per pass, ~1000 passes/s
                plant.reference.publish(Float64(data=value))
            sent += len(refs)
            time.sleep(max(0.0, 0.001 - (time.monotonic() - now)))
        rate = sent / (time.monotonic() - start)
        plant.reference.publish(Float64(data=REFERENCE))
        ros.spin_until(lambda: len(plant.states) >= forces, 10.0)
        assert ctl.alive(), ctl.output()
    assert rate > 5000.0, f'the flood reached only {rate:.0f} Hz'
    assert len(plant.states) == forces                      # every force sample answered
    assert all(0.0 <= s[1] <= 12.0 for s in plant.states)   # clamped to reference_limits
    assert_commands_safe(plant.commands)


# --- the real loop ---------------------------------------------------------------------------
class Loop:
    """Watches a sim_plant + controller loop: force, applied current, diagnostics."""

    def __init__(self, ros: RosTestNode) -> None:
        n = ros.node
        self.ros = ros
        self.force: List[Tuple[float, float]] = []        # (monotonic s, N)
        self.current: List[Tuple[float, float]] = []      # (monotonic s, A)
        self.states: List[Tuple[float, Tuple[float, ...]]] = []
        self.diag: List[Tuple[str, int, str]] = []
        self.reference = n.create_publisher(Float64, 'reference', SENSOR_QOS)
        n.create_subscription(WrenchStamped, 'force', lambda m: self.force.append(
            (time.monotonic(), m.wrench.force.z)), DEEP)
        n.create_subscription(Float64, 'current', lambda m: self.current.append(
            (time.monotonic(), m.data)), DEEP)
        n.create_subscription(Float64MultiArray, '/controller/state', lambda m: self.states.append(
            (time.monotonic(), tuple(m.data))), DEEP)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, DEEP)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            self.diag.append((s.name, ord(s.level), s.message))

    def run(self, seconds: float) -> None:
        """Spin, re-sending the reference twice a second (a new controller needs it)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.reference.publish(Float64(data=REFERENCE))
            self.ros.spin_for(0.5)

    def mean_force(self, since: float) -> float:
        """Mean force [N] received after monotonic time ``since``."""
        values = [f for t, f in self.force if t >= since]
        return sum(values) / len(values)


SIM = {'sample_rate': 20.0, 'command_timeout': 0.5}


def test_controller_and_plant_restarts_zero_the_current_and_resume_without_a_kick():
    with RosTestNode('loop_watch') as ros, NodeProcess('sim_plant', params=SIM) as sim:
        loop = Loop(ros)
        ctl = NodeProcess('controller')
        try:
            loop.run(8.0)
            tracked = loop.mean_force(time.monotonic() - 2.0)
            assert tracked == pytest.approx(REFERENCE, abs=0.5)
            ctl.proc.send_signal(signal.SIGKILL)          # no clean 0 A from the controller
            ctl.proc.wait(5)
            killed = time.monotonic()
            loop.run(2.0)
            zero_at = next(t for t, a in loop.current if t > killed and a == 0.0)
            assert zero_at - killed < SIM['command_timeout'] + 2.0 / SIM['sample_rate'] + 0.3
            assert all(a == 0.0 for t, a in loop.current if t > zero_at)
            assert any(n.endswith('sim_plant') and lvl == 1 and 'watchdog' in m
                       for n, lvl, m in loop.diag)

            ctl = NodeProcess('controller')              # restarted
            restarted = time.monotonic()
            loop.run(10.0)
            fresh = [s for t, s in loop.states if t > restarted and not math.isnan(s[3])]
            assert fresh, ctl.output()
            first = fresh[0]
            # resumes from 0 A: the first command is the core law from a reset state
            expected = GainScheduledPI(config_from_parameters({})).step(first[2], first[1])
            assert first[8] == pytest.approx(expected.command, abs=1e-12)
            tracked = loop.mean_force(time.monotonic() - 2.0)
            assert tracked == pytest.approx(REFERENCE, abs=0.5)
            assert sim.alive() and ctl.alive()

            sim.proc.send_signal(signal.SIGKILL)          # the plant dies under the controller
            sim.proc.wait(5)
            n_diag = len(loop.diag)
            ros.spin_for(1.5)
            assert any(n.endswith('controller') and lvl == 2 and 'no force sample' in m
                       for n, lvl, m in loop.diag[n_diag:])
            with NodeProcess('sim_plant', params=SIM) as sim2:
                back = time.monotonic()
                loop.run(8.0)
                resumed = [s for t, s in loop.states if t > back and not math.isnan(s[3])]
                assert resumed, sim2.output()
                expected = GainScheduledPI(config_from_parameters({})).step(resumed[0][2],
                                                                            resumed[0][1])
                assert resumed[0][8] == pytest.approx(expected.command, abs=1e-12)
                assert loop.mean_force(time.monotonic() - 1.0) > 4.0       # tracking again
                assert sim2.alive() and ctl.alive(), ctl.output()
        finally:
            ctl.stop()
    assert all(0.0 <= a <= 0.4 for _, a in loop.current)
