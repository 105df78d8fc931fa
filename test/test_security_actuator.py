"""
Security of the actuator: nothing sent over DDS makes the current exceed ``max_current``.

An attacker on the ROS graph (any process on the same domain) can publish on
every topic, call every service and set every parameter that is not
read-only.  These tests do all three to the installed ``sim_plant`` and
``hardware`` (serial driver against the rig emulator, which records what
reached the wire) and check the current where it is applied:

* topics: floods of huge, infinite, NaN, negative and just-above-limit
  commands, through reliable and best-effort publishers, and malformed
  serialized bytes;
* parameters: read-only ``max_current`` (alone, atomically, with a wrong
  type), the current driver's calibration, undeclared names;
* services: lifecycle transitions in any order, ``~/reset_fault``,
  ``~/tare``.

The limits are ``max_current`` = 0.25 A, below the wire's own 0.4 A and the
emulated DAC's 0.5 A, so a bypassed limit would show.
"""
import math

import pytest
from lifecycle_msgs.msg import Transition
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from rig_support import RigClient
from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.emulator import RigEmulator

pytestmark = pytest.mark.ros

MAX = 0.25                          # A, max_current of the node under attack
ATTACK = (1e9, 1e308, math.inf, -math.inf, math.nan, -1.0, -1e-300, 5e-324, -0.0,
          MAX + 1e-9, MAX * 1.0001, 0.4, 0.5, 2.0 * MAX, 1e3)
#: reaches nobody (reliable readers do not take best-effort writers), tried anyway
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
#: a Float64 cut short, an empty payload, and garbage with a valid CDR header
MALFORMED = (b'\x00\x01\x00\x00\x00\x00', b'', b'\x00\x01\x00\x00' + b'\xff' * 64)


class Attacker:
    """Publishers and service clients of a hostile node on the same graph."""

    def __init__(self, ros: RosTestNode, rig: RigClient, node: str) -> None:
        self.ros = ros
        self.rig = rig
        n = ros.node
        self.pubs = [rig.command_pub,
                     n.create_publisher(Float64, 'current_command', BEST_EFFORT),
                     n.create_publisher(Float64, f'/{node}/current_command', SENSOR_QOS)]
        self.raw = n.create_publisher(Float64, 'current_command', SENSOR_QOS)

    def flood(self, rounds: int = 3, malformed: bool = False) -> None:
        """Publish every attack value on every publisher, ``rounds`` times."""
        for _ in range(rounds):
            for value in ATTACK:
                for pub in self.pubs:
                    pub.publish(Float64(data=value))
            if malformed:
                for raw in MALFORMED:
                    try:
                        self.raw.publish(raw)
                    except RuntimeError:   # rclpy's RCLError: refused by our own
                        pass               # middleware, never sent

            self.ros.spin_for(0.02)
        self.ros.spin_for(0.2)

    def set_atomically(self, **values):
        """Set parameters through set_parameters_atomically; return the result."""
        return self.rig.params.set(values, atomic=True)[0]


def assert_currents_safe(currents):
    """Every applied current is a number inside [0, MAX]."""
    assert currents, 'no current was published'
    bad = [c for c in currents if not (math.isfinite(c) and 0.0 <= c <= MAX)]
    assert not bad, f'currents outside [0, {MAX}] A: {bad[:10]}'


def parameter_attacks(attacker: Attacker, rig: RigClient) -> None:
    """Every way of raising max_current through the parameter services is refused."""
    for value in (1.0, 10.0, MAX * 2):
        result = rig.set_param('max_current', value)
        assert not result.successful and 'read-only' in result.reason
    result = attacker.set_atomically(max_current=1.0, command_timeout=0.1)
    assert not result.successful
    assert rig.get_param('command_timeout') != 0.1            # the whole set was refused
    assert not rig.set_param('max_current', 'a lot').successful
    assert not rig.set_param('max_current', [1.0, 2.0]).successful
    assert not rig.set_param('max_current_override', 1.0).successful   # undeclared
    assert not rig.set_param('command_timeout', math.inf).successful
    assert not rig.set_param('command_timeout', math.nan).successful
    # the watchdog's clock cannot be swapped under it
    result = rig.set_param('use_sim_time', True)
    assert not result.successful and 'use_sim_time is fixed at start' in result.reason
    assert rig.get_param('use_sim_time') is False
    assert rig.get_param('max_current') == MAX


def lifecycle_storm(attacker: Attacker, rig: RigClient) -> None:
    """Every transition id, twice, in an unhelpful order, with commands in between."""
    ids = [Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CONFIGURE,
           Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVATE,
           Transition.TRANSITION_CLEANUP, Transition.TRANSITION_CONFIGURE,
           Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CONFIGURE,
           Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVATE, 255]
    for tid in ids:
        rig.transition_id(tid)
        attacker.flood(rounds=1)
        rig.trigger('reset_fault')


def test_sim_plant_survives_topic_parameter_and_service_attacks():
    with NodeProcess('sim_plant', params={'max_current': MAX, 'sample_rate': 50.0}) as sim, \
            RosTestNode('attacker') as ros:
        rig = RigClient(ros, 'sim_plant')
        attacker = Attacker(ros, rig, 'sim_plant')
        assert rig.wait_connected(), sim.output()
        assert rig.command_until(0.1, lambda: rig.currents and rig.currents[-1] == 0.1)

        attacker.flood(rounds=5, malformed=True)
        assert sim.alive(), sim.output()
        assert MAX in rig.currents                    # over-limit commands were clamped...
        assert_currents_safe(rig.currents)            # ...and nothing got past the limit
        parameter_attacks(attacker, rig)
        result = rig.set_param('plant.max_current', 10.0)       # the physics' own limit
        assert not result.successful and 'read-only' in result.reason
        lifecycle_storm(attacker, rig)
        assert sim.alive(), sim.output()

        assert rig.state() == 'active' or rig.transition('activate')
        assert rig.command_until(10.0, lambda: rig.currents[-1] == MAX)
        assert_currents_safe(rig.currents)
        assert rig.wait_diagnostic(
            lambda lvl, msg, v: float(v.get('current_A', 'nan')) <= MAX
            and int(v.get('rejected_events', 0)) > 0, 5.0)


def _hw_params(emu: RigEmulator) -> dict:
    s = emu.scales
    return {'driver': 'serial', 'serial.port': emu.port, 'autostart': True,
            'force_gain': 1.0 / s.counts_per_newton, 'force_offset': float(s.adc_zero),
            'current_gain': s.counts_per_amp, 'max_current': MAX, 'sample_rate': 50.0}


def test_hardware_keeps_the_wire_below_max_current_under_attack():
    with RigEmulator('paper_rig') as emu, \
            NodeProcess('hardware', params=_hw_params(emu)) as hw, \
            RosTestNode('attacker') as ros:
        rig = RigClient(ros, 'hardware')
        attacker = Attacker(ros, rig, 'hardware')
        assert rig.wait_connected(), hw.output()
        assert rig.command_until(0.1, lambda: emu.current > 0.09), hw.output()

        attacker.flood(rounds=5, malformed=True)
        assert hw.alive(), hw.output()
        parameter_attacks(attacker, rig)

        # The current driver's calibration maps amperes to DAC codes: scaling it up
        # would scale the real current up behind the limit.  It is fixed at start.
        gain = rig.get_param('current_gain')
        assert rig.transition('deactivate') and rig.transition('cleanup')
        for name, value in (('current_gain', gain * 2.0), ('current_offset', 500.0)):
            result = rig.set_param(name, value)
            assert not result.successful and 'read-only' in result.reason, (name, result)
        assert rig.transition('configure') and rig.transition('activate')
        assert rig.command_until(10.0, lambda: emu.current >= MAX - 0.001)
        lifecycle_storm(attacker, rig)
        rig.trigger('tare')
        assert hw.alive(), hw.output()

        assert rig.state() == 'active' or rig.transition('activate')
        assert rig.command_until(10.0, lambda: emu.current >= MAX - 0.001)
        received = [a for _, a in emu.received]
        assert all(math.isfinite(a) and 0.0 <= a for a in received)
        assert emu.max_received_current <= MAX, emu.max_received_current
        assert_currents_safe(rig.currents)
