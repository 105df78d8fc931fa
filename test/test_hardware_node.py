"""
The installed ``hardware`` executable on the serial driver, against the rig emulator.

The emulator runs in this process on a real pseudo-terminal with the
simulated wire of ``sma_hw.plant`` behind it, and records every current it
receives over the line: the safety promises are checked where the current
would reach a wire.
"""
import math
import os
import signal
import time

from ament_index_python.packages import get_package_share_directory
import pytest
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from rig_support import RigClient
from sma_hw.emulator import Faults, RigEmulator
from sma_hw.plant.faults import FaultSpec

pytestmark = pytest.mark.ros

MAX_CURRENT = 0.3          # A, below the emulated wire's 0.4 A and the DAC's 0.5 A
TIMEOUT = 0.5              # s, command_timeout
RATE = 20.0                # Hz


def rig_params(emu: RigEmulator, **extra) -> dict:
    """Parameters of ``hardware`` for the emulated board (its calibration)."""
    s = emu.scales
    return {'driver': 'serial', 'serial.port': emu.port,
            'force_gain': 1.0 / s.counts_per_newton, 'force_offset': float(s.adc_zero),
            'current_gain': s.counts_per_amp, 'max_current': MAX_CURRENT,
            'command_timeout': TIMEOUT, 'sample_rate': RATE, **extra}


def test_lifecycle_limits_and_read_only_max_current():
    with RigEmulator('paper_rig') as emu, \
            NodeProcess('hardware', params=rig_params(emu)) as hw, RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        assert rig.wait_connected(), hw.output()
        assert rig.state() == 'unconfigured'
        rig.command(0.2)
        ros.spin_for(0.3)
        assert emu.received == []                    # nothing opened the line yet

        assert rig.transition('configure'), hw.output()
        assert rig.state() == 'inactive'
        assert emu.received and {a for _, a in emu.received} == {0.0}  # open writes 0 A
        for _ in range(5):
            rig.command(0.2)
            ros.spin_for(0.05)
        ros.spin_for(0.2)
        assert emu.max_received_current == 0.0       # inactive: commands never applied
        assert rig.forces == []                       # and no sampling

        assert rig.transition('activate')
        assert ros.spin_until(lambda: len(rig.forces) >= 5, 5.0)
        msg = rig.forces[-1]
        assert msg.header.frame_id == 'sma_wire'
        now = ros.node.get_clock().now().nanoseconds * 1e-9
        assert abs(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - now) < 1.0
        assert msg.wrench.force.z == pytest.approx(2.89, abs=0.15)   # the preload

        assert rig.command_until(0.2, lambda: emu.current > 0.19, 3.0)
        assert rig.currents[-1] == pytest.approx(0.2, abs=1e-3)
        for bad in (1.0, 50.0, math.inf):
            rig.command(bad)
            ros.spin_for(0.1)
        assert ros.spin_until(lambda: len(rig.currents) >= 4, 2.0)
        for bad in (math.nan, -math.inf, -1.0):
            rig.command(bad)
            ros.spin_for(0.1)
        ros.spin_for(0.2)
        assert emu.max_received_current <= MAX_CURRENT
        assert max(rig.currents) <= MAX_CURRENT
        assert emu.current == 0.0                    # the last ones were NaN, -inf, -1 A
        assert MAX_CURRENT - 0.001 <= emu.max_received_current   # 1 A was clamped, not lost

        refused = rig.set_param('max_current', 1.0)
        assert not refused.successful and 'read-only' in refused.reason
        assert rig.get_param('max_current') == MAX_CURRENT
        refused = rig.set_param('command_timeout', -1.0)
        assert not refused.successful
        refused = rig.set_param('serial.port', '/dev/ttyUSB9')
        assert not refused.successful and 'unconfigured' in refused.reason
        assert rig.set_param('command_timeout', 0.4).successful

        assert rig.wait_diagnostic(lambda lvl, msg, v: int(v.get('clamped_events', 0)) >= 2
                                   and int(v.get('rejected_events', 0)) >= 2, 3.0)

        assert rig.command_until(0.25, lambda: emu.current > 0.24, 3.0)
        assert rig.transition('deactivate')
        assert emu.last_received_current == 0.0
        assert rig.currents[-1] == 0.0
        rig.command(0.25)
        ros.spin_for(0.3)
        assert emu.last_received_current == 0.0

        assert rig.transition('activate')
        assert rig.command_until(0.25, lambda: emu.current > 0.24, 3.0)
        assert rig.transition('shutdown')            # straight from active
        assert rig.state() == 'finalized'
        assert emu.last_received_current == 0.0


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_writes_zero_before_exit(sig):
    with RigEmulator('paper_rig') as emu, \
            NodeProcess('hardware', params=rig_params(emu, autostart=True)) as hw, \
            RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        assert rig.wait_connected(), hw.output()
        assert rig.command_until(0.25, lambda: emu.current > 0.24, 5.0)
        before = len(emu.received)
        hw.signal(sig)
        hw.proc.wait(10)
        assert hw.proc.returncode == 0, hw.output()
        assert emu.last_received_current == 0.0
        assert len(emu.received) > before            # written by the node, after the signal
        assert emu.watchdog_trips == 0               # not the board's own watchdog


def test_closed_loop_with_controller_tracks_a_step_and_killing_it_trips_the_watchdog():
    config = os.path.join(get_package_share_directory('sma_control'), 'config',
                          'paper_linear.yaml')
    with RigEmulator('paper_rig') as emu, \
            NodeProcess('hardware', params=rig_params(emu, autostart=True,
                                                      max_current=0.4)) as hw, \
            NodeProcess('controller', ros_args=['--params-file', config]) as ctl, \
            RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        reference = ros.node.create_publisher(Float64, 'reference', 10)
        assert rig.wait_connected(), hw.output()
        trace = []
        start = time.monotonic()
        while time.monotonic() - start < 11.0:
            target = 4.0 if time.monotonic() - start < 5.0 else 8.0
            reference.publish(Float64(data=target))
            ros.spin_for(0.05)
            trace.append((time.monotonic() - start, rig.last_force()))
        tail = [f for t, f in trace if t > 9.0 and f is not None]
        assert len(tail) > 20, ctl.output()
        assert sum(tail) / len(tail) == pytest.approx(8.0, rel=0.02), (trace, ctl.output())
        assert emu.max_received_current <= 0.4
        assert emu.current > 0.1                      # the controller is holding 8 N

        ctl.proc.send_signal(signal.SIGKILL)           # the command source dies
        ctl.proc.wait(5)
        assert ros.spin_until(lambda: emu.current == 0.0, 3.0)
        last_nonzero = max(t for t, a in emu.received if a > 0.0)
        zeroed = min(t for t, _ in emu.received if t > last_nonzero)
        # The watchdog runs before each sample: the first sample taken when the last
        # command is older than command_timeout writes 0 A.  So no sample acquired
        # after that deadline may precede the zero (stamps: system clock -> monotonic).
        offset = time.time() - time.monotonic()
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - offset
                  for m in rig.forces]
        late = [t for t in stamps if last_nonzero + TIMEOUT + 0.005 < t < zeroed - 0.005]
        assert late == [], (late, last_nonzero, zeroed)
        assert zeroed - last_nonzero <= TIMEOUT + 1.0 / RATE + 0.5   # and no stall
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 1 and 'watchdog' in msg, 3.0)
        assert hw.alive()


def test_noisy_line_is_survived_with_errors_reported():
    faults = Faults(garbage=0.05, drop=0.03, corrupt=0.03)
    with RigEmulator('paper_rig', faults=faults, fault_seed=11) as emu, \
            NodeProcess('hardware', params=rig_params(
                emu, autostart=True, **{'serial.timeout': 0.02, 'serial.retries': 3})) as hw, \
            RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        assert rig.wait_connected(), hw.output()
        ros.spin_until(lambda: rig.forces, 5.0)
        first = len(rig.forces)
        start = time.monotonic()
        rig.command_until(0.1, lambda: time.monotonic() - start > 3.0, 4.0)
        assert len(rig.forces) - first >= 0.75 * 3.0 * RATE     # sampling went on
        assert rig.state() == 'active'
        assert emu.current == pytest.approx(0.1, abs=1e-3)
        values = rig.diagnostics[-1][2]
        assert int(values['serial_timeouts']) > 0
        assert int(values['serial_bad_frames']) > 0
        assert int(values['serial_retries']) > 0


def test_overload_saturation_tare_and_driver_failure():
    with RigEmulator('paper_rig') as emu, \
            NodeProcess('hardware', params=rig_params(emu, autostart=True,
                                                      max_force=4.0)) as hw, \
            RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        assert rig.wait_connected(), hw.output()
        # overload: heat until the force passes max_force.  Any sample since, not the
        # newest: the rig trips at that sample and cools at 0 A, and one spin of the test
        # can take the next, lower sample too (CI: the trip logged, the newest 3.99 N)
        n0 = len(rig.forces)
        assert rig.command_until(
            MAX_CURRENT, lambda: any(f.wrench.force.z > 4.0 for f in rig.forces[n0:]),
            10.0), hw.output()
        assert ros.spin_until(lambda: emu.current == 0.0, 1.0)
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 2 and 'overload' in msg, 2.0)
        n = len(emu.received)
        rig.command_until(0.2, lambda: False, 0.3)
        assert all(a == 0.0 for _, a in emu.received[n:])     # latched: commands give 0 A
        if (rig.last_force() or 0.0) > 4.0:
            kept = rig.trigger('reset_fault')
            assert not kept.success and 'fault kept' in kept.message
        assert ros.spin_until(lambda: (rig.last_force() or 9.0) < 3.5, 15.0)
        cleared = rig.trigger('reset_fault')
        assert cleared.success, cleared.message
        assert rig.command_until(0.1, lambda: emu.current > 0.09, 2.0)

        # a saturated ADC is an overload too: the force is unknown
        emu.saturate = True
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 2 and 'saturated' in msg, 2.0)
        assert emu.current == 0.0
        emu.saturate = False
        ros.spin_for(0.2)
        assert rig.trigger('reset_fault').success

        # tare: refused with current flowing, then zeroes the reading.  The client is
        # found before the current flows and 0.1 A is published while the call runs: a
        # service lookup blocks without spinning, and a lookup longer than
        # command_timeout would let the watchdog zero the current (CI: tare accepted)
        tare = ros.node.create_client(Trigger, '/hardware/tare')
        assert tare.wait_for_service(timeout_sec=20.0)
        assert rig.command_until(0.1, lambda: emu.current > 0.09, 2.0)
        feed = ros.node.create_timer(0.05, lambda: rig.command(0.1))
        future = tare.call_async(Trigger.Request())
        assert ros.spin_until(future.done, 20.0)
        ros.node.destroy_timer(feed)
        refused = future.result()
        assert not refused.success and 'tare needs 0 A' in refused.message
        assert rig.command_until(0.0, lambda: emu.current == 0.0, 2.0)
        tared = rig.trigger('tare')
        assert tared.success, tared.message
        offset = rig.get_param('force_offset')
        assert offset > emu.scales.adc_zero + 2000       # preload counts were removed
        n = len(rig.forces)
        assert ros.spin_until(lambda: len(rig.forces) > n + 5, 2.0)
        assert all(abs(m.wrench.force.z) < 0.3 for m in rig.forces[n + 2:])

        # a dead line: after max_driver_errors failures in a row, 0 A and inactive
        emu.faults.drop = 1.0
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 2 and 'driver failed' in msg,
                                   10.0), hw.output()
        assert rig.state() == 'inactive'
        emu.faults.drop = 0.0
        assert rig.transition('activate')
        assert rig.wait_diagnostic(lambda lvl, msg, v: lvl == 0, 3.0)


@pytest.mark.parametrize('fault', ['none', 'slack_wire', 'dead_load_cell'])
def test_heating_without_effect_trips_on_the_emulator_and_a_healthy_wire_does_not(fault):
    """
    Wall time, heating_timeout 2 s, max_current 0.3 A held by the test (threshold 0.27 A).

    The emulator's ADC reads 0 N at 1000 counts, not at a rail: a dead load cell
    there is caught by the heating rule, not the saturation latch.
    """
    with RigEmulator('paper_rig', load_cell=FaultSpec(fault, 0.0)) as emu, \
            NodeProcess('hardware', params=rig_params(emu, autostart=True,
                                                      heating_timeout=2.0)) as hw, \
            RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        assert rig.wait_connected(), hw.output()
        assert ros.spin_until(lambda: len(rig.forces) >= 5, 5.0)
        start = time.monotonic()
        rig.command_until(MAX_CURRENT, lambda: time.monotonic() - start > 4.0, 5.0)
        faulted = [d for d in rig.diagnostics if d[0] == 2]
        if fault == 'none':
            assert faulted == [], faulted[:1]
            assert emu.current == pytest.approx(MAX_CURRENT, abs=1e-3)
            assert (rig.last_force() or 0.0) > 4.0        # the wire pulls
            return
        assert faulted and faulted[0][1].startswith('heating without effect: 0.30 A for 2.'), \
            (faulted[:1], hw.output())
        assert emu.current == 0.0
        tripped = float(faulted[0][2]['fault_time_s'])
        first_high = min(t for t, a in emu.received if a >= 0.27)
        print(f'\n{fault}: tripped {tripped - first_high:.3f} s after 0.27 A reached the emulator')
        assert 2.0 <= tripped - first_high <= 2.0 + 3.0 / RATE + 0.2   # a busy machine's lag
        n = len(emu.received)
        rig.command_until(MAX_CURRENT, lambda: False, 0.3)
        assert all(a == 0.0 for _, a in emu.received[n:])     # latched
        assert rig.trigger('reset_fault').success


def test_the_log_says_how_to_start_and_each_transition_and_shutdown_ends_the_process(
        tmp_path):
    """A first hour on the rig: what the log says, no noise, short diagnostics, exit."""
    from sma_control.rosutil.diagnostics import MESSAGE_LIMIT
    with RigEmulator('paper_rig') as emu:
        # a /dev/serial/by-id style name: long, and part of the rig's identity
        port = tmp_path / ('usb-Arduino_LLC_Arduino_Leonardo_HIDFG-if00-port0-serial-'
                           '75833353035351F0D0E1')
        port.symlink_to(emu.port)
        with NodeProcess('hardware', params=rig_params(emu, **{'serial.port': str(port)})) \
                as hw, RosTestNode() as ros:
            rig = RigClient(ros, 'hardware')
            assert rig.wait_connected(), hw.output()
            assert ('unconfigured, no current: waiting for configure and activate (ros2 '
                    'lifecycle set /hardware configure, then ros2 lifecycle set /hardware '
                    'activate)') in hw.output()
            rig.command_until(0.0, lambda: False, 2.5)        # a controller at rest, 50 x 0 A
            assert 'ignored' not in hw.output()
            rig.command(0.1)
            assert ros.spin_until(lambda: 'current_command 0.1 A ignored: not active, 0 A '
                                  '(ros2 lifecycle set /hardware activate)' in hw.output(), 5)
            for label, text in (('configure', f'configured: sma-emulator on {port}'),
                                ('activate', 'active: sampling at 20 Hz'),
                                ('deactivate', 'deactivated: 0 A, sampling stopped'),
                                ('cleanup', 'cleaned up: rig released, unconfigured'),
                                ('shutdown', 'shut down (from unconfigured): 0 A, rig '
                                             'released; the process exits')):
                assert rig.transition(label), hw.output()
                assert ros.spin_until(lambda: text in hw.output(), 5.0), hw.output()
            assert hw.proc.wait(10) == 0, hw.output()
    messages = {msg for _, msg, _ in rig.diagnostics}
    assert 'inactive: 0 A (configured; activate to drive current)' in messages
    assert all(len(m) <= MESSAGE_LIMIT for m in messages), max(messages, key=len)
    assert any(str(port) in v['rig'] for _, _, v in rig.diagnostics)


def test_configure_failure_is_reported_and_can_be_fixed():
    with RigEmulator('paper_rig') as emu, \
            NodeProcess('hardware', params=rig_params(emu, **{
                'serial.port': '/dev/nonexistent-rig'})) as hw, RosTestNode() as ros:
        rig = RigClient(ros, 'hardware')
        assert rig.wait_connected(), hw.output()
        assert not rig.transition('configure')
        assert rig.state() == 'unconfigured'
        assert ros.spin_until(lambda: any(
            lvl == 2 and msg.startswith('configure failed')
            and v['failure'].startswith("cannot open serial port '/dev/nonexistent-rig'")
            for lvl, msg, v in rig.diagnostics), 3.0)
        assert rig.set_param('serial.port', emu.port).successful
        assert rig.transition('configure'), hw.output()
        assert rig.state() == 'inactive'


@pytest.mark.parametrize('params, text', [
    ({'serial.port': '/dev/nonexistent-rig'}, "cannot open serial port '/dev/nonexistent-rig'"),
    ({'driver': 'nidaqmx'}, 'pip install nidaqmx'),
    ({'driver': 'phidgets'}, "unknown driver 'phidgets'; available: nidaqmx, serial"),
    ({'current_gain': -5.0}, 'current_gain must be > 0'),
])
def test_autostart_refuses_bad_setups_with_a_message(params, text):
    with NodeProcess('hardware', params={'autostart': True, **params}) as hw:
        hw.proc.wait(20)
        assert hw.proc.returncode == 2, hw.output()
        assert text in hw.output()
