"""
The ``controller`` node: gain-scheduled PI force control over ROS topics.

Event-driven: every force sample yields one ``current_command``, computed
by the law of ``model.kind`` (``tvp``: the paper's gain-scheduled PI;
``hysteresis``: docs/hysteresis-control.md) from that sample and the newest
reference, so the loop runs at whatever rate
the force source samples (20 Hz on the rig, many times faster on a lockstep
simulator).  This module only translates: parameters, topics, the
``~/enable`` service, the watchdog timer and the log.  What reaches the law
and what is answered (ignored inputs, reference clamping, the force timeout,
0 A before the first reference and while disabled, the status) is decided by
the pure :class:`sma_control.core.supervisor.InputSupervisor`; the law is
the core's; parameter sets that could overflow are refused by
``parameters.parse`` (docs/safety.md).  The per-sample path does no
parameter look-ups and builds no configuration.
"""
import math
import time
from array import array
from typing import Dict, List, Optional

from geometry_msgs.msg import WrenchStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool

from sma_control.core.controller_kinds import KINDS
from sma_control.core.parameters import (controller_rows, ControllerParameters, parse,
                                         READ_ONLY)
from sma_control.core.staged_load import abandoned_note, opening_note, StagedLoad
from sma_control.core.supervisor import (ERROR as STATUS_ERROR, gain_range,
                                         InputSupervisor, OK as STATUS_OK, STATE_FIELDS,
                                         Status, WARN as STATUS_WARN)
from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from sma_control.rosutil.params import (node_options, ParameterSet, ParamSpec, USE_SIM_TIME,
                                        Values)
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import main_for, PER_SAMPLE_EXECUTOR

#: ``~/state`` (std_msgs/Float64MultiArray) carries one ``StateRow`` per answered force
#: sample; its field names (``STATE_FIELDS``) are in ``layout.dim[0].label``, comma
#: separated (docs/controller.md).

#: Seconds between repeats of a throttled log line.
WARN_THROTTLE = 2.0
_LEVELS = {STATUS_OK: OK, STATUS_WARN: WARN, STATUS_ERROR: ERROR}

PURPOSE = ('Gain-scheduled PI force control of one SMA wire: every force sample on '
           "'force' is answered by one 'current_command' (A), computed from the newest "
           "'reference' (N) with gains placed on the model frozen at that force "
           '(model.kind tvp), or on the local linearisation of a hysteresis model run '
           'alongside, plus its inverse feedforward (model.kind hysteresis). 0 A '
           'before the first reference, while ~/enable is false and when force samples '
           'stop for force_timeout.')

#: every parameter, one per row of the kinds' schemas and the node's limits
#: (``parameters.controller_rows``): here only the rcl descriptor is added
SPECS = tuple(
    ParamSpec(row.name, row.default, row.meaning, read_only=row.name in READ_ONLY,
              value_range=row.value_range, constraints=row.constraints,
              element_type=row.element_type, unit=row.unit)
    for row in controller_rows())


class ControllerNode(Node):
    """Subscribe ``force`` and ``reference``, publish ``current_command`` and ``~/state``."""

    def __init__(self) -> None:
        super().__init__('controller', **node_options())
        self._supervisor: Optional[InputSupervisor] = None
        self._applied: Optional[Values] = None   # the parameters in use (for change logs)
        self._in_use: Optional[ControllerParameters] = None   # what they parse to
        self._parsed: Optional[tuple] = None     # (values, parse(values)) of the last check
        self._watchdog = None
        self._watchdog_period = 0.0
        self._logged: Dict[str, float] = {}   # throttle key -> monotonic time of its last line

        self._command_msg = Float64()
        self._command_pub = self.create_publisher(Float64, topics.CURRENT_COMMAND, SENSOR_QOS)
        self._publish_command = self._command_pub.publish
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [MultiArrayDimension(
            label=','.join(STATE_FIELDS), size=len(STATE_FIELDS), stride=len(STATE_FIELDS))]
        self._state_pub = self.create_publisher(Float64MultiArray, topics.STATE, SENSOR_QOS)
        self._publish_state = self._state_pub.publish
        self._diagnostics = DiagnosticsPublisher(self, values=self._matched)

        self._staged: Optional[StagedLoad] = None     # a law file arriving entry by entry
        self._setting: Optional[StagedLoad] = None    # the held file being set together
        self._params = ParameterSet(self, SPECS, self._validate, self._apply)
        self.add_pre_set_parameters_callback(self._pre_set)
        # The reference subscription first: when a reference and a force sample
        # are both waiting, the executor takes them in creation order, so the
        # command uses the newest reference.
        # matched: this side of discovery, said at once (docs/reliability.md)
        events = SubscriptionEventCallbacks(matched=lambda _info: self._diagnostics.publish())
        self._reference_sub = self.create_subscription(
            Float64, topics.REFERENCE, self._on_reference, SENSOR_QOS, event_callbacks=events)
        self._force_sub = self.create_subscription(
            WrenchStamped, topics.FORCE, self._on_force, SENSOR_QOS, event_callbacks=events)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.get_logger().info(
            f"waiting for the first reference on '{self.resolve_topic_name(topics.REFERENCE)}': "
            f'commanding 0 A until it arrives')
        self._flush()

    # -- parameters ---------------------------------------------------------
    def _pre_set(self, params: List[Parameter]) -> List[Parameter]:
        """
        Hold a law file that arrives one entry at a time; set it whole (staged_load.py).

        A lone ``model.kind`` opens the file; a held entry is answered by
        setting its current value again (nothing changes); the entry that
        completes the kind's law is replaced by every held entry, set together.
        """
        self._setting = None
        staged = self._staged
        if len(params) != 1:           # an atomic set of several: whole by itself
            if staged is not None:
                self._drop('an atomic set of several parameters came first')
            return params
        param = params[0]
        if param.name == 'model.kind' and param.value in KINDS:
            if staged is not None:
                self._drop('model.kind was set again')
            self._staged = staged = StagedLoad(param.value)
            staged.hold(param.name, param)
            self.get_logger().info(opening_note(staged.kind, staged.missing()))
            return [self.get_parameter(param.name)]
        if (staged is None or param.name == USE_SIM_TIME
                or param.name not in self._params.names()):
            return params
        if staged.repeats(param.name):
            self._drop(f'{param.name} came a second time')
            return params
        if not staged.hold(param.name, param):
            return [self.get_parameter(param.name)]
        self._staged, self._setting = None, staged
        return staged.items()

    def _drop(self, why: str) -> None:
        self.get_logger().warning(abandoned_note(self._staged, why))
        self._staged = None

    def _validate(self, values: Values) -> Optional[str]:
        parsed = parse(values)
        self._parsed = (values, parsed)      # _apply uses it: each set is parsed once
        reason = parsed if isinstance(parsed, str) else None
        if reason and self._setting is not None:
            return (f'the {self._setting.kind} law file, its {len(self._setting.held)} '
                    f'entries set together, is refused and nothing changed: {reason}')
        return reason

    def _apply(self, values: Values) -> None:
        if self._setting is not None:
            self.get_logger().info(f'applied the {self._setting.kind} law file: its '
                                   f'{len(self._setting.held)} entries set together')
            self._setting = None
        checked, parsed = self._parsed if self._parsed is not None else (None, None)
        if checked != values or isinstance(parsed, str):
            parsed = parse(values)            # not the set _validate saw: parse it here
        self._parsed = None
        law, limits = parsed.law, parsed.limits
        if self._supervisor is None:
            self._supervisor = InputSupervisor(law, limits,
                                               self.resolve_topic_name(topics.FORCE))
        else:
            self._supervisor.configure(law, limits)   # bumpless: the law keeps its state
        period = self._supervisor.watchdog_period
        if period != self._watchdog_period:
            if self._watchdog is not None:
                self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(period, self._on_watchdog)
            self._watchdog_period = period
        if self._applied is not None:
            self._log_model_change(self._applied, self._in_use, values, parsed)
        self._applied = dict(values)
        self._in_use = parsed
        self._flush()

    def _log_model_change(self, old: Values, old_parsed: ControllerParameters, new: Values,
                          new_parsed: ControllerParameters) -> None:
        """Log an accepted change of the model or poles with the gains before and after."""
        changed = [n for n in new if (n.startswith('model.') or n == 'poles')
                   and old.get(n) != new[n]]
        if not changed:
            return
        lo, hi = new['reference_limits']
        before = gain_range(old_parsed.law, old_parsed.limits.reference_limits)
        after = gain_range(new_parsed.law, (lo, hi))
        self.get_logger().info(f'model changed ({", ".join(changed)}): {before} -> {after} '
                               f'(model units, over reference_limits {lo:g} .. {hi:g} N)')

    # -- topics, service, watchdog ------------------------------------------
    def _on_force(self, msg: WrenchStamped) -> None:
        stamp = msg.header.stamp
        supervisor = self._supervisor
        row = supervisor.force_sample(msg.wrench.force.z, stamp.sec + stamp.nanosec * 1e-9)
        if row is not None:
            self._command_msg.data = row.command
            self._publish_command(self._command_msg)
            self._state_msg.data = array('d', tuple(row))   # a tuple: the fast copy
            self._publish_state(self._state_msg)
        if supervisor.notes or supervisor.status_changed:
            self._flush()

    def _on_reference(self, msg: Float64) -> None:
        supervisor = self._supervisor
        supervisor.reference(msg.data)
        if supervisor.notes or supervisor.status_changed:
            self._flush()

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        changed, response.message = self._supervisor.set_enabled(request.data)
        response.success = True
        if changed and not self._supervisor.enabled:
            self._command_zero()
        self._flush()
        return response

    def _on_watchdog(self) -> None:
        timed_out, status = self._supervisor.tick()
        self._flush()
        if timed_out:
            self._command_zero()
        self._publish_status(status)

    def _command_zero(self) -> None:
        self._command_msg.data = 0.0
        self._publish_command(self._command_msg)

    # -- log and diagnostics ------------------------------------------------
    def _flush(self) -> None:
        """Log the supervisor's notes (a throttled kind at most every WARN_THROTTLE s)."""
        supervisor = self._supervisor
        logger = self.get_logger()
        now = time.monotonic()
        for note in supervisor.drain_notes():
            if note.throttle:
                if now - self._logged.get(note.throttle, -math.inf) < WARN_THROTTLE:
                    continue
                self._logged[note.throttle] = now
            # one call site per severity: rclpy refuses a site that changes severity
            if note.level == 'error':
                logger.error(note.text)
            elif note.level == 'warning':
                logger.warning(note.text)
            else:
                logger.info(note.text)
        if supervisor.status_changed:
            self._publish_status(supervisor.status())

    def _matched(self) -> Dict[str, object]:
        """
        Return the publishers the force and reference subscriptions matched (this side).

        A publisher can count this node's subscription before this node
        matched the publisher: what it publishes until then is not delivered.
        """
        subs = (('force publishers matched', getattr(self, '_force_sub', None)),
                ('reference publishers matched', getattr(self, '_reference_sub', None)))
        return {key: sub.get_publisher_count() for key, sub in subs if sub is not None}

    def _publish_status(self, status: Status) -> None:
        self._diagnostics.set(_LEVELS[status.level], status.message, status.values)

    def on_shutdown(self) -> None:
        """Leave the actuator at 0 A when the controller stops."""
        self._command_zero()


main = main_for(ControllerNode, executor=PER_SAMPLE_EXECUTOR)
