"""
The ``controller`` node: gain-scheduled PI force control over ROS topics.

Event-driven: every force sample yields one ``current_command``, computed
by :class:`GainScheduledPI` from that sample and the newest reference, so the
loop runs at whatever rate the force source samples (20 Hz on the rig, many
times faster on a lockstep simulator).  This module only translates topics,
parameters and services to and from the core; the per-sample path does no
parameter look-ups and builds no configuration.

Safety, in the order it is applied:
- a NaN/inf force or reference is ignored (counted, throttled WARN);
- no finite force sample for ``force_timeout`` -> 0 A and ERROR, checked by a
  timer on the node clock (so it follows /clock with ``use_sim_time``);
- the reference is clamped to ``reference_limits`` (WARN);
- before the first reference, and while ``~/enable`` is false: 0 A;
- the command is saturated to ``current_limits``, whose max is capped by
  the read-only ``max_current``;
- a sample whose arithmetic is not finite -> 0 A, the law reset, ERROR with
  the reason; the next finite sample resumes from 0 A.  Parameter sets that
  could overflow over the operating range are refused (docs/safety.md).
"""
import math
from array import array
from typing import Optional

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool

from sma_control.core.controller import GainScheduledPI
from sma_control.core.bounds import (A1_LIMIT, B1_RANGE, CURRENT_OFFSET_LIMIT,
                                     CURRENT_SCALE_RANGE, FORCE_LIMIT, FORCE_SCALE_RANGE)
from sma_control.core.gains import kp_warning
from sma_control.core.model import INPUTS
from sma_control.core.parameters import (config_from_parameters, DEFAULTS, NODE_DEFAULTS,
                                         validate_parameters)
from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from sma_control.rosutil.params import ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import main_for

#: Fields of ``~/state`` (std_msgs/Float64MultiArray), in this order; the same
#: names are in ``layout.dim[0].label``.  NaN marks a value not computed on
#: that sample (no reference yet, or disabled).
STATE_FIELDS = (
    'stamp',       # s: header.stamp of the force sample this command answers
    'reference',   # N: reference used (after clamping)
    'force',       # N: the force sample
    'error',       # N: reference - force
    'chi',         # sqrt(max(y, 0)), the scheduling variable (model units)
    'a1',          # frozen-model a1(chi)
    'kp',          # proportional gain (model units)
    'ki',          # integral gain (model units)
    'command',     # A: current_command published for this sample
    'saturated',   # 1 if the law asked for a current outside current_limits
    'enabled',     # 1 if ~/enable is true
)

#: The watchdog timer ticks this many times per force_timeout.
WATCHDOG_TICKS = 4
#: Seconds between repeats of a throttled warning.
WARN_THROTTLE = 2.0
#: Operating points (forces across reference_limits) checked for kp <= 0.
KP_CHECK_POINTS = 64

PURPOSE = ('Gain-scheduled PI force control of one SMA wire: every force sample on '
           "'force' is answered by one 'current_command' (A), computed from the newest "
           "'reference' (N) with gains placed on the model frozen at that force. 0 A "
           'before the first reference, while ~/enable is false and when force samples '
           'stop for force_timeout.')

SPECS = (
    ParamSpec('model.b1', DEFAULTS['model.b1'],
              'model input gain b1 of y[k+1] = -a1(chi) y[k] + b1 u[k] (model units)',
              constraints=f'> 0 for kI > 0; {B1_RANGE[0]:g} <= |b1| <= {B1_RANGE[1]:g}'),
    ParamSpec('model.a1', DEFAULTS['model.a1'],
              'coefficients [c0, c1, ...] of a1(chi) = sum c_i chi^i, chi = sqrt(max(y, 0)); '
              'one coefficient = the linear (fixed-gain) PI', element_type=float,
              constraints=f'each |c_i| <= {A1_LIMIT:g}'),
    ParamSpec('model.force_offset', DEFAULTS['model.force_offset'],
              'force at model output y = 0 (y = (F - force_offset) / force_scale)', unit='N',
              constraints=f'within [-{FORCE_LIMIT:g}, {FORCE_LIMIT:g}]'),
    ParamSpec('model.force_scale', DEFAULTS['model.force_scale'],
              'force per model output unit', unit='N',
              constraints=f'in [{FORCE_SCALE_RANGE[0]:g}, {FORCE_SCALE_RANGE[1]:g}]'),
    ParamSpec('model.current_offset', DEFAULTS['model.current_offset'],
              'current at model input v = 0 (v = (I - current_offset) / current_scale)',
              unit='A',
              constraints=f'within [-{CURRENT_OFFSET_LIMIT:g}, {CURRENT_OFFSET_LIMIT:g}]'),
    ParamSpec('model.current_scale', DEFAULTS['model.current_scale'],
              'current per model input unit', unit='A',
              constraints=f'in [{CURRENT_SCALE_RANGE[0]:g}, {CURRENT_SCALE_RANGE[1]:g}]'),
    ParamSpec('model.input', DEFAULTS['model.input'],
              'model input u: current (u = v) or current_squared (u = v^2, Joule heating)',
              constraints=' | '.join(INPUTS)),
    ParamSpec('poles', DEFAULTS['poles'],
              'closed-loop pole locations [lambda1, lambda2] in the z-plane',
              constraints='each in (0, 1)', element_type=float),
    ParamSpec('current_limits', DEFAULTS['current_limits'],
              '[min, max] of current_command', constraints='0 <= min < max <= max_current',
              element_type=float, unit='A'),
    ParamSpec('reference_limits', NODE_DEFAULTS['reference_limits'],
              '[min, max]; a reference outside is clamped (WARN)',
              constraints=f'min < max, within [-{FORCE_LIMIT:g}, {FORCE_LIMIT:g}]',
              element_type=float, unit='N'),
    ParamSpec('force_timeout', NODE_DEFAULTS['force_timeout'],
              'no finite force sample for this long -> 0 A and ERROR',
              value_range=(1e-3, 3600.0), unit='s'),
    ParamSpec('error_deadband', DEFAULTS['error_deadband'],
              'while |reference - force| is below this, the integral increment is skipped '
              '(0 = the paper\'s law)', value_range=(0.0, 100.0), unit='N'),
    ParamSpec('feedforward', DEFAULTS['feedforward'],
              'add the model steady-state current for the reference (inside the saturation)'),
    ParamSpec('max_current', NODE_DEFAULTS['max_current'],
              'rated current of the wire; caps current_limits',
              read_only=True, value_range=(0.0, 10.0), unit='A'),
)


class ControllerNode(Node):
    """Subscribe ``force`` and ``reference``, publish ``current_command`` and ``~/state``."""

    def __init__(self) -> None:
        super().__init__('controller')
        self._pi: Optional[GainScheduledPI] = None
        self._watchdog = None
        self._watchdog_period = 0.0
        self._reference: Optional[float] = None       # N, clamped
        self._reference_raw: Optional[float] = None   # N, as received
        self._clamped = False
        self._enabled = True
        self._timed_out = False
        self._silent_ticks = 0
        self._last_step = None
        self._kp_warning: Optional[str] = None
        self._fault: Optional[str] = None   # the law's last non-finite sample, until one computes
        self._last_fault = ''               # the reason of the last one, for the status
        self._last_stamp = 0.0   # s, newest accepted force stamp (0: none / unstamped)
        self._counts = dict(samples=0, nan_force=0, stale_force=0, nan_reference=0,
                            clamped=0, saturated=0, timeouts=0, faults=0)
        self._counts_at_tick = dict(self._counts)

        self._command_msg = Float64()
        self._command_pub = self.create_publisher(Float64, topics.CURRENT_COMMAND, SENSOR_QOS)
        self._publish_command = self._command_pub.publish
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [MultiArrayDimension(
            label=','.join(STATE_FIELDS), size=len(STATE_FIELDS), stride=len(STATE_FIELDS))]
        self._state_pub = self.create_publisher(Float64MultiArray, topics.STATE, SENSOR_QOS)
        self._publish_state = self._state_pub.publish
        self._diagnostics = DiagnosticsPublisher(self)

        self._params = ParameterSet(self, SPECS, validate_parameters, self._apply)
        # The reference subscription first: when a reference and a force sample
        # are both waiting, the executor takes them in creation order, so the
        # command uses the newest reference.
        self.create_subscription(Float64, topics.REFERENCE, self._on_reference, SENSOR_QOS)
        self.create_subscription(WrenchStamped, topics.FORCE, self._on_force, SENSOR_QOS)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.get_logger().info(
            f"waiting for the first reference on '{self.resolve_topic_name(topics.REFERENCE)}': "
            f'commanding 0 A until it arrives')
        self._refresh_status()

    # -- parameters ---------------------------------------------------------
    def _apply(self, values: Values) -> None:
        config = config_from_parameters(values)
        if self._pi is None:
            self._pi = GainScheduledPI(config)
        else:
            self._pi.reconfigure(config)   # bumpless: the state is kept
        self._reference_limits = tuple(values['reference_limits'])
        self._force_timeout = values['force_timeout']
        period = self._force_timeout / WATCHDOG_TICKS
        if period != self._watchdog_period:
            if self._watchdog is not None:
                self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(period, self._on_watchdog)
            self._watchdog_period = period
        model = config.model
        forces = np.linspace(*self._reference_limits, KP_CHECK_POINTS)
        self._kp_warning = kp_warning(model.a1_of_y(model.force_to_y(forces)), model.b1,
                                      config.poles)
        if self._kp_warning:
            self.get_logger().warning(f'over reference_limits: {self._kp_warning}')
        if self._reference_raw is not None:
            self._set_reference(self._reference_raw)
        self._refresh_status()

    # -- per-sample path ----------------------------------------------------
    def _on_force(self, msg: WrenchStamped) -> None:
        force = msg.wrench.force.z
        if not math.isfinite(force):
            self._counts['nan_force'] += 1
            self.get_logger().warning(
                f'ignored a non-finite force sample ({force}): no command for it',
                throttle_duration_sec=WARN_THROTTLE)
            return
        stamp = msg.header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        if not self._is_new_sample(t):
            return
        self._silent_ticks = 0
        if self._timed_out:
            self._timed_out = False
            self.get_logger().info('force samples are back: control resumes from 0 A')
            self._refresh_status()
        counts = self._counts
        counts['samples'] += 1
        reference = self._reference
        if reference is None or not self._enabled:
            self._command_msg.data = 0.0
            self._publish_command(self._command_msg)
            nan = math.nan
            self._state_msg.data = array('d', (
                t, nan if reference is None else reference,
                force, nan, nan, nan, nan, nan, 0.0, 0.0, 1.0 if self._enabled else 0.0))
            self._publish_state(self._state_msg)
            return
        step = self._pi.step(force, reference)
        self._command_msg.data = step.command
        self._publish_command(self._command_msg)
        if step.fault is not None or self._fault is not None:
            self._fault_changed(step.fault)
        if step.saturated:
            counts['saturated'] += 1
        self._last_step = step
        self._state_msg.data = array('d', (
            t, reference, force, step.error, step.chi,
            step.a1, step.kp, step.ki, step.command, 1.0 if step.saturated else 0.0, 1.0))
        self._publish_state(self._state_msg)

    def _fault_changed(self, fault: Optional[str]) -> None:
        """Count, log and report a non-finite sample of the law, or the first finite one after."""
        first = self._fault is None
        self._fault = fault
        if fault is None:
            self.get_logger().info('the control law computes finitely again: '
                                   'control resumes from 0 A')
        else:
            self._counts['faults'] += 1
            self._last_fault = fault
            self.get_logger().error(fault, throttle_duration_sec=WARN_THROTTLE)
        if first or fault is None:
            self._refresh_status()

    def _is_new_sample(self, t: float) -> bool:
        """
        Accept a force sample unless it repeats or predates the last one.

        A duplicated or late sample answered as new would apply its integral
        increment twice.  Unstamped samples (0 s) are taken in arrival order;
        a stamp older by more than ``force_timeout`` is a restarted source
        (e.g. a lockstep simulator starting again at 0 s): a new time base.
        """
        last = self._last_stamp
        if t == 0.0 or last == 0.0 or t > last:
            self._last_stamp = t
            return True
        if last - t >= self._force_timeout:
            self.get_logger().info(
                f'force stamps went back {last - t:.3f} s (> force_timeout): '
                'a restarted source, new time base')
            self._last_stamp = t
            return True
        self._counts['stale_force'] += 1
        self.get_logger().warning(
            f'ignored a force sample stamped {t:.6f} s, not newer than the last one '
            f'({last:.6f} s): duplicated or out of order, no command for it',
            throttle_duration_sec=WARN_THROTTLE)
        return False

    def _on_reference(self, msg: Float64) -> None:
        value = msg.data
        if not math.isfinite(value):
            self._counts['nan_reference'] += 1
            self.get_logger().warning(
                f'ignored a non-finite reference ({value}): keeping '
                f'{self._reference if self._reference is not None else "none"}',
                throttle_duration_sec=WARN_THROTTLE)
            return
        self._set_reference(value)

    def _set_reference(self, value: float) -> None:
        self._reference_raw = value
        lo, hi = self._reference_limits
        clamped = lo if value < lo else hi if value > hi else value
        if clamped != value:
            self._counts['clamped'] += 1
            self.get_logger().warning(
                f'reference {value:g} N outside reference_limits [{lo:g}, {hi:g}] N: '
                f'clamped to {clamped:g} N', throttle_duration_sec=WARN_THROTTLE)
        first = self._reference is None
        clamp_changed = (clamped != value) != self._clamped
        self._clamped = clamped != value
        self._reference = clamped
        if first:
            self.get_logger().info(f'first reference {clamped:g} N: control starts')
        if first or clamp_changed:
            self._refresh_status()

    # -- services, watchdog, diagnostics ------------------------------------
    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        response.success = True
        if bool(request.data) == self._enabled:   # no reset: a repeated call is no bump
            response.message = f"already {'enabled' if self._enabled else 'disabled'}"
            return response
        self._enabled = bool(request.data)
        self._pi.reset(0.0)
        if self._enabled:
            response.message = 'enabled: control resumes from 0 A'
        else:
            self._command_msg.data = 0.0
            self._publish_command(self._command_msg)
            response.message = 'disabled: commanding 0 A, integrator reset'
        self.get_logger().info(response.message)
        self._refresh_status()
        return response

    def _on_watchdog(self) -> None:
        self._silent_ticks += 1
        if not self._timed_out and self._silent_ticks >= WATCHDOG_TICKS:
            self._timed_out = True
            self._counts['timeouts'] += 1
            self._pi.reset(0.0)
            if self._counts['samples']:
                self.get_logger().error(self._timeout_text())
            else:   # normal while the force source starts: say it, without alarm
                self.get_logger().warning(self._timeout_text())
        if self._timed_out:
            self._command_msg.data = 0.0
            self._publish_command(self._command_msg)
        self._refresh_status()
        self._counts_at_tick = dict(self._counts)

    def _timeout_text(self) -> str:
        if not self._counts['samples']:
            return (f"no force sample received yet on '{self.resolve_topic_name(topics.FORCE)}'"
                    f' (force_timeout {self._force_timeout:g} s): commanding 0 A')
        return f'no force sample for {self._force_timeout:g} s (force_timeout): commanding 0 A'

    def _refresh_status(self) -> None:
        counts, before = self._counts, self._counts_at_tick
        new_nan_force = counts['nan_force'] - before['nan_force']
        new_stale_force = counts['stale_force'] - before['stale_force']
        new_nan_reference = counts['nan_reference'] - before['nan_reference']
        new_faults = counts['faults'] - before['faults']
        if self._timed_out:
            level, message = ERROR, self._timeout_text()
        elif self._fault is not None or new_faults:
            level, message = ERROR, self._fault or self._last_fault
        elif not self._enabled:
            level, message = OK, 'disabled (~/enable false): commanding 0 A'
        elif self._reference is None:
            level, message = OK, 'waiting for the first reference: commanding 0 A'
        elif new_nan_force or new_nan_reference:
            level, message = WARN, (f"ignored non-finite inputs: {counts['nan_force']} force, "
                                    f"{counts['nan_reference']} reference samples so far")
        elif new_stale_force:
            level, message = WARN, (f"ignored duplicated or out-of-order force samples: "
                                    f"{counts['stale_force']} so far")
        elif self._clamped:
            level, message = WARN, (f'reference {self._reference_raw:g} N clamped to '
                                    f'{self._reference:g} N (reference_limits)')
        elif self._kp_warning:
            level, message = WARN, self._kp_warning
        else:
            level, message = OK, 'controlling'
        step = self._last_step
        values = {
            'force samples': counts['samples'],
            'non-finite force samples ignored': counts['nan_force'],
            'stale force samples ignored': counts['stale_force'],
            'non-finite references ignored': counts['nan_reference'],
            'references clamped': counts['clamped'],
            'saturated samples': counts['saturated'],
            'force timeouts': counts['timeouts'],
            'non-finite law samples (0 A)': counts['faults'],
            'enabled': self._enabled,
            'reference [N]': 'none' if self._reference is None else f'{self._reference:g}',
            'last command [A]': 'none' if step is None else f'{step.command:.6g}',
            'last kp': 'none' if step is None else f'{step.kp:.6g}',
            'last ki': 'none' if step is None else f'{step.ki:.6g}',
        }
        self._diagnostics.set(level, message, values)

    def on_shutdown(self) -> None:
        """Leave the actuator at 0 A when the controller stops."""
        self._command_msg.data = 0.0
        self._publish_command(self._command_msg)


main = main_for(ControllerNode)
