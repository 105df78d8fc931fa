"""
Lifecycle error and shutdown paths of ``hardware``, in this process.

A failing transition callback cannot be provoked from outside the node, so
these tests build the real :class:`HardwareNode` in a private rclpy context,
against the rig emulator on a pty, make one step of a transition fail, and
check what reached the emulator.
"""
from typing import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from sma_hw.emulator import RigEmulator
from sma_hw.nodes.hardware_node import HardwareNode


@pytest.fixture
def rig() -> Iterator:
    with RigEmulator('paper_rig') as emu:
        context = Context()
        rclpy.init(context=context)
        s = emu.scales
        overrides = [Parameter(k, value=v) for k, v in {
            'serial.port': emu.port, 'force_gain': 1.0 / s.counts_per_newton,
            'force_offset': float(s.adc_zero), 'current_gain': s.counts_per_amp,
            'autostart': True}.items()]
        node = HardwareNode(context=context, parameter_overrides=overrides)
        try:
            yield emu, node
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)


def heat(emu: RigEmulator, node: HardwareNode, amps: float = 0.25) -> None:
    node._on_command(Float64(data=amps))        # the subscription callback, directly
    assert emu.current == pytest.approx(amps, abs=1e-3)


def test_a_failing_transition_writes_zero_in_on_error(rig, monkeypatch):
    emu, node = rig
    heat(emu, node)
    original = node._stop

    def broken_stop(why: str) -> None:
        if why == 'deactivate':
            raise RuntimeError('injected failure inside on_deactivate')
        original(why)

    monkeypatch.setattr(node, '_stop', broken_stop)
    assert node.trigger_deactivate() == TransitionCallbackReturn.ERROR
    assert emu.last_received_current == 0.0          # written by on_error
    assert node.lifecycle_state.label == 'unconfigured'
    assert node.backend is None                      # the port was released
    node._on_command(Float64(data=0.25))
    assert emu.last_received_current == 0.0          # and nothing is applied any more


def test_runner_shutdown_hook_writes_zero_first_then_finalizes(rig):
    emu, node = rig
    heat(emu, node)
    node.on_shutdown()                               # what the runner calls on a signal
    assert emu.last_received_current == 0.0
    assert node.lifecycle_state.label == 'finalized'
    node.on_shutdown()                               # a second call is harmless


def test_driver_failure_during_a_command_deactivates_after_max_errors(rig):
    emu, node = rig
    heat(emu, node)
    emu.faults.drop = 1.0
    for _ in range(node.params.values['max_driver_errors']):
        node._on_command(Float64(data=0.3))
    assert node.lifecycle_state.label == 'inactive'
    assert 'driver failed' in node.diagnostics.message
    assert emu.current == 0.0        # the 0 A frame got through even though replies did not
