"""
The managed node both rigs share: lifecycle, topics, safety, diagnostics.

``hardware`` and ``sim_plant`` differ only in their backend (a driver or
the simulated wire) and in how time advances, so everything a user relies
on for safety is written once, here:

* current flows only while the node is *active*; deactivate, cleanup,
  shutdown, an error and SIGINT/SIGTERM write 0 A before anything else;
* each ``current_command`` is limited by :class:`~sma_hw.safety.SafetySupervisor`
  and applied at once, and ``current`` is published at that instant;
* each sample runs the watchdog, reads the load cell and checks overload,
  saturation and heating without effect, then publishes ``force`` with the
  acquisition stamp;
* ``/diagnostics`` reports rate, jitter, deadline misses, safety events and
  driver errors.

The order of those steps and their state (the applied current, the last
sample, the failures in a row) are :class:`~sma_hw.rig_rules.RigRules`'s,
the sequence the in-process engine runs too; this node is its host: it
logs, publishes and drives the lifecycle.  Subclasses provide their
parameters, ``make_backend`` and, for simulated time, their own sampling
schedule.
"""
import math
import time
from typing import Dict, List, Optional

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.time import Time
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from sma_control.rosutil import diagnostics as diag
from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher
from sma_control.rosutil.lifecycle import ManagedNode
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import ConfigurationError
from sma_hw.backends import ForceSample, RigBackend
from sma_hw.drivers.base import DriverError
from sma_hw.rig_rules import RigRules
from sma_hw.safety import EVENTS, SafetyConfig, SafetySupervisor
from sma_hw.timing import RateMonitor

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE

#: driver errors are reported as WARN for this long after the last one [s]
ERROR_HOLD = 2.0
#: a non-zero command while not active is warned about at most this often [s]
INACTIVE_WARN_PERIOD = 5.0
#: the status while configured and not active (the rig itself is in the value 'rig')
INACTIVE = 'inactive: 0 A (configured; activate to drive current)'


def common_specs(autostart: bool) -> List[ParamSpec]:
    """Parameters every rig node has (the names of docs/interfaces.md)."""
    return [
        ParamSpec('autostart', autostart,
                  'configure and activate at start (else drive the lifecycle services)',
                  read_only=True),
        ParamSpec('sample_rate', 20.0, 'force sampling rate (fixed while active: deactivate, '
                  'set, activate)', value_range=(0.1, 1000.0), unit='Hz'),
        ParamSpec('frame_id', 'sma_wire', 'header.frame_id of the force messages'),
        ParamSpec('max_current', 0.4,
                  'largest current ever applied; commands are clamped to [0, max_current]',
                  read_only=True, value_range=(0.0, 10.0), unit='A'),
        ParamSpec('command_timeout', 0.5,
                  'watchdog: no current_command for this long -> 0 A',
                  value_range=(0.001, 60.0), unit='s'),
        ParamSpec('max_force', 15.0,
                  'overload: a force above this -> 0 A and ERROR until ~/reset_fault',
                  read_only=True, value_range=(0.0, 1000.0), unit='N'),
        ParamSpec('heating_fraction', 0.9,
                  'heating without effect: the watch runs while the current is at or above '
                  'this fraction of max_current', read_only=True, value_range=(0.1, 1.0)),
        ParamSpec('heating_timeout', 20.0,
                  'heating without effect: current this long at or above heating_fraction x '
                  'max_current, the force never heating_min_rise above its rest -> 0 A and '
                  'ERROR until ~/reset_fault', read_only=True, value_range=(0.1, 3600.0),
                  unit='s'),
        ParamSpec('heating_min_rise', 0.5,
                  'heating without effect: a force this far above the rest force (the lowest '
                  'since configure) is the wire answering', read_only=True,
                  value_range=(0.001, 1000.0), unit='N'),
        ParamSpec('max_driver_errors', 5,
                  'consecutive failed driver operations before the node gives up: '
                  '0 A, deactivate, ERROR', value_range=(1, 1000)),
    ]


class RigNode(ManagedNode):
    """A lifecycle node that samples a load cell and drives a wire's current."""

    def __init__(self, name: str, extra_specs: List[ParamSpec], autostart: bool,
                 more_parameters: bool = False, hardware_id: str = '',
                 **node_kwargs) -> None:
        """
        Declare the common and ``extra_specs`` parameters and the rig's topics.

        ``more_parameters``: the subclass declares another ParameterSet later
        (which then refuses undeclared overrides).  ``hardware_id`` of the
        diagnostics: the node's name unless given (a wire of several).
        """
        super().__init__(name, **node_options(**node_kwargs))
        self.rules: Optional[RigRules] = None    # the backend behind the safety rules
        self.identity = ''
        self.active = False
        self._current_told = False               # current published since the last sample
        self.rate: Optional[RateMonitor] = None
        self._timer = None
        #: the steady wall clock of the node's own timers (sampling, lockstep timeouts)
        self.steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._driver_errors = 0                  # all driver errors
        self._last_error = ''
        self._last_error_time = -math.inf
        self._failed = ''                        # why the node gave up / configure failed
        self._failed_status = ''                 # the same, short, for /diagnostics
        self.exit_requested = False              # finalized: the runner ends the process
        self._ignored = 0                        # commands received while not active
        self._last_log: Dict[str, float] = {}
        # the details are read when a status is sent (1 Hz, or a change of level),
        # not at every sample: building them cost more than the physics
        self.diagnostics = DiagnosticsPublisher(self, hardware_id=hardware_id or name,
                                                values=self._status_values)
        self._force_pub = self.create_publisher(WrenchStamped, topics.FORCE, SENSOR_QOS)
        self._force_msg = WrenchStamped()
        self._current_pub = self.create_publisher(Float64, topics.CURRENT, SENSOR_QOS)
        self.params = ParameterSet(self, common_specs(autostart) + extra_specs,
                                   self._validate, self._apply, last=not more_parameters)
        self._command_sub = self.create_subscription(
            Float64, topics.CURRENT_COMMAND, self._on_command, SENSOR_QOS)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self._set_status(diag.OK, 'unconfigured: no current (configure, then activate)')

    # --- the rules' state, as the node and its subclasses read it ----------------------
    @property
    def backend(self) -> Optional[RigBackend]:
        """Return the open backend, or None unless configured."""
        return None if self.rules is None else self.rules.backend

    @property
    def supervisor(self) -> Optional[SafetySupervisor]:
        """Return the safety supervisor, kept after cleanup (its counters stay readable)."""
        return None if self.rules is None else self.rules.supervisor

    @property
    def applied(self) -> float:
        """Return the current [A] the backend applies now."""
        return 0.0 if self.rules is None else self.rules.applied

    @property
    def last_sample(self) -> Optional[ForceSample]:
        """Return the latest force sample (None before the first)."""
        return None if self.rules is None else self.rules.last_sample

    def finish_startup(self) -> None:
        """Autostart if asked, else say how to start; subclasses call this last."""
        if self.params.values['autostart']:
            self._autostart()
            return
        name = self.get_fully_qualified_name()
        self.get_logger().info(f'unconfigured, no current: waiting for configure and '
                               f'activate (ros2 lifecycle set {name} configure, then '
                               f'ros2 lifecycle set {name} activate)')

    # --- hooks for subclasses ---------------------------------------------------------
    def make_backend(self, values: Values) -> RigBackend:
        """Build the (unopened) backend from the parameters."""
        raise NotImplementedError

    def validate_extra(self, values: Values) -> Optional[str]:
        """Check the subclass's parameters; return a reason or None."""
        return None

    def apply_extra(self, values: Values) -> None:
        """Use changed subclass parameters."""

    def control_time(self) -> float:
        """Time base of the watchdog and the backend [s] (monotonic wall time here)."""
        return time.monotonic()

    def start_sampling(self) -> None:
        """Start the periodic sampling (a steady wall-clock timer at sample_rate)."""
        period = 1.0 / self.params.values['sample_rate']
        self.rate = RateMonitor(period)
        self._timer = self.create_timer(period, self._on_tick, clock=self.steady_clock)

    def stop_sampling(self) -> None:
        """Stop the periodic sampling."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def after_command(self) -> None:
        """Run after each applied command (lockstep advances the simulation here)."""

    def extra_diagnostics(self) -> Dict[str, object]:
        """Subclass key-values for /diagnostics."""
        return {}

    # --- parameters -------------------------------------------------------------------
    def _safety_config(self, values: Values) -> SafetyConfig:
        return SafetyConfig(max_current=float(values['max_current']),
                            command_timeout=float(values['command_timeout']),
                            max_force=float(values['max_force']),
                            heating_fraction=float(values['heating_fraction']),
                            heating_timeout=float(values['heating_timeout']),
                            heating_min_rise=float(values['heating_min_rise']))

    def _validate(self, values: Values) -> Optional[str]:
        problem = self._safety_config(values).validate()
        if problem:
            return problem
        if not 0.0 < values['sample_rate'] <= 1000.0:
            return f'sample_rate must be in (0, 1000] Hz, got {values["sample_rate"]!r}'
        if self.active and values['sample_rate'] != self.params.values['sample_rate']:
            # a controller's model was identified at one rate: no silent change under it
            return (f'sample_rate cannot change while active (sampling at '
                    f'{self.params.values["sample_rate"]:g} Hz): deactivate first, set it, '
                    f'activate; a model identified at the old rate no longer fits')
        return self.validate_extra(values)

    def _apply(self, values: Values) -> None:
        if self.supervisor is not None:
            self.supervisor.reconfigure(self._safety_config(values))
        self.apply_extra(values)     # sample_rate is fixed while active (_validate)

    # --- lifecycle --------------------------------------------------------------------
    def _autostart(self) -> None:
        if self.trigger_configure() != SUCCESS:
            raise ConfigurationError(f'configure failed: {self._failed}')
        if self.trigger_activate() != SUCCESS:
            self._stop('activation failed')
            self._close_backend()
            raise ConfigurationError(f'activate failed: {self._failed}')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the backend and check it; the output is 0 A afterwards."""
        values = self.params.values
        try:
            backend = self.make_backend(values)
            self.identity = backend.open()
        except (DriverError, ValueError, OSError) as exc:
            self._failed = str(exc)
            self.get_logger().error(f'configure failed: {exc}')
            self._set_status(diag.ERROR, 'configure failed: unconfigured, no current '
                                         '(reason in failure)')
            return FAILURE
        self.rules = RigRules(backend, self._safety_config(values), host=self,
                              last_sample=self.last_sample)
        self._failed = self._failed_status = ''
        hint = '' if self.params.values['autostart'] else (
            f'; inactive, 0 A until activated (ros2 lifecycle set '
            f'{self.get_fully_qualified_name()} activate)')
        self.get_logger().info(f'configured: {self.identity}{hint}')
        self._set_status(diag.OK, INACTIVE)
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start sampling; commands are applied from now on."""
        self.zero_output('activate')
        self.rules.activate()
        self._failed = self._failed_status = ''
        self.active = True
        self.start_sampling()
        self.get_logger().info(f'active: sampling at {self.params.values["sample_rate"]:g} Hz, '
                               f'max_current {self.params.values["max_current"]:g} A')
        self.refresh_status()
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Write 0 A first, then stop sampling."""
        self._stop('deactivate')
        self.get_logger().info(f'deactivated: 0 A, sampling stopped (ros2 lifecycle set '
                               f'{self.get_fully_qualified_name()} activate to resume)')
        self.refresh_status()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Write 0 A first, then release the backend."""
        self._stop('cleanup')
        self._close_backend()
        self.get_logger().info('cleaned up: rig released, unconfigured, no current')
        self._set_status(diag.OK, 'unconfigured: no current')
        return SUCCESS

    def on_shutdown(self, state: Optional[LifecycleState] = None):
        """
        Write 0 A first, then release everything.

        Called with a state by the lifecycle ``shutdown`` transition, and
        without one by ``sma_control.rosutil.runner`` on SIGINT/SIGTERM or
        an exception: then the output is zeroed before the lifecycle
        transition is even attempted.
        """
        if state is None:
            self.zero_output('process shutdown')
            try:
                self.trigger_shutdown()
            except Exception as exc:  # already finalized, or a failed transition
                self.get_logger().debug(f'shutdown transition: {exc}')
            self._close_backend()
            return None
        self._stop('shutdown')
        self._close_backend()
        self._set_status(diag.STALE, 'shut down: no current')
        self.get_logger().info(f'shut down (from {state.label}): 0 A, rig released; the '
                               f'process exits')
        self.exit_requested = True     # finalized: nothing can restart it
        return SUCCESS

    def handle_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Handle a failed transition: write 0 A, release the backend, go unconfigured."""
        self._stop('error')
        self._close_backend()
        reason = ' (reason in failure)' if self._failed else ''
        self._set_status(diag.ERROR, f'error during a transition: unconfigured, 0 A{reason}')
        return SUCCESS

    def _stop(self, why: str) -> None:
        self.zero_output(why)
        self.active = False
        self.stop_sampling()

    def _close_backend(self) -> None:
        if self.backend is not None:
            try:
                self.backend.close()
            except (DriverError, OSError) as exc:
                self.get_logger().error(f'closing the rig failed: {exc}')
            self.rules.backend = None

    # --- output -----------------------------------------------------------------------
    def zero_output(self, why: str) -> None:
        """Write 0 A now (best effort: a failure is logged, never raised)."""
        if self.backend is None:
            return
        try:
            self.rules.zero(self.control_time())
        except Exception as exc:  # must not stop the shutdown path
            self.get_logger().error(f'writing 0 A ({why}) failed: {exc}')

    # --- the rules' host (sma_hw.rig_rules.RigHost) -------------------------------------
    def current_applied(self, current: float) -> None:
        """Publish the current the backend applies from now on."""
        self._current_pub.publish(Float64(data=float(current)))
        self._current_told = True

    def rig_event(self, event: str, message: str) -> None:
        """Log a refused command (throttled), a tripped watchdog or a latched fault."""
        if event == 'fault':
            self.get_logger().error(message)
        elif event == 'watchdog':
            self.get_logger().warning(message)
        else:
            self._log_throttled(event, message)

    def _tell_held_current(self) -> None:
        """At a sample: publish the current held if nothing was applied since the last one."""
        if not self._current_told:       # an idle rig, a lost answer: no hole in a recording
            self.current_applied(self.applied)
        self._current_told = False

    def _on_command(self, msg: Float64) -> None:
        if not self.active:
            self._ignored += 1            # counted; only a current asked for is worth a word
            if msg.data != 0.0:
                self._log_throttled(
                    'inactive', f'current_command {msg.data:g} A ignored: not active, 0 A '
                    f'(ros2 lifecycle set {self.get_fully_qualified_name()} activate)',
                    period=INACTIVE_WARN_PERIOD)
            return
        self.rules.command(msg.data, self.control_time())
        self.after_command()

    # --- sampling ---------------------------------------------------------------------
    def _on_tick(self) -> None:
        self.rate.tick(time.monotonic())
        self.sample_once(self.control_time())

    def sample_once(self, now: float, stamp: Optional[TimeMsg] = None) -> None:
        """Run the rules' sample (watchdog, load cell, check), then publish it."""
        rules = self.rules
        sample = rules.sample(now, self.active, self._clock_ns if stamp is None else None)
        if sample is None:                     # the driver failed (counted, logged)
            self.refresh_status()
            return
        if stamp is None:
            stamp = Time(nanoseconds=rules.acquired_ns,
                         clock_type=self.get_clock().clock_type).to_msg()
        self._tell_held_current()
        msg = self._force_msg                  # reused: building one costs more than the physics
        msg.header.stamp = stamp
        msg.header.frame_id = self.params.values['frame_id']
        msg.wrench.force.z = float(sample.force)
        self._force_pub.publish(msg)
        self.refresh_status()

    # --- errors and diagnostics --------------------------------------------------------
    def driver_failed(self, exc: DriverError) -> None:
        """Count a failed driver operation; give up after max_driver_errors in a row."""
        failures = self.rules.failures           # in a row, counted by the rules
        self._driver_errors += 1
        self._last_error = str(exc)
        self._last_error_time = time.monotonic()
        self._log_throttled('driver', f'driver error: {exc}')
        if failures >= self.params.values['max_driver_errors'] and self.active:
            self._failed = (f'driver failed {failures} times in a row '
                            f'(last: {exc}); 0 A and deactivated, activate again to retry')
            self._failed_status = (f'driver failed {failures} times in a row: 0 A, '
                                   f'deactivated (activate to retry; see failure)')
            self.get_logger().error(self._failed)
            self.trigger_deactivate()

    def _clock_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _log_throttled(self, key: str, text: str, period: float = 1.0) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -math.inf) >= period:
            self._last_log[key] = now
            self.get_logger().warning(text)

    def _set_status(self, level: bytes, message: str) -> None:
        self.diagnostics.set(level, message)

    def show_status(self, message: str) -> None:
        """Show ``message`` on /diagnostics at the level the node is at (a subclass's wait)."""
        self._set_status(self.diagnostics.level, message)

    def peers_connected(self) -> bool:
        """Whether ``force`` has a subscriber and ``current_command`` a publisher."""
        return (self._force_pub.get_subscription_count() >= 1
                and self._command_sub.get_publisher_count() >= 1)

    def _status_values(self) -> Dict[str, object]:
        values: Dict[str, object] = {
            'active': self.active,
            'rig': self.identity,
            'current_A': f'{self.applied:.4f}',
            'max_current_A': self.params.values['max_current'],
            'driver_errors': self._driver_errors,
            'last_driver_error': self._last_error,
            'failure': self._failed,
            'commands_ignored_inactive': self._ignored,
        }
        if self.last_sample is not None:
            values['force_N'] = f'{self.last_sample.force:.4f}'
            values['load_cell_signal'] = f'{self.last_sample.signal:.6g}'
        if self.supervisor is not None:
            values.update({f'{e}_events': self.supervisor.events[e] for e in EVENTS})
            values['fault'] = self.supervisor.fault
            when = self.supervisor.fault_time
            values['fault_time_s'] = '' if when is None else f'{when:.3f}'
            heating = self.supervisor.heating
            values['rest_force_N'] = ('none' if heating.rest is None
                                      else f'{heating.rest:.4f}')
            values['heating_unanswered_s'] = f'{heating.unanswered(self.control_time()):.2f}'
            age = self.supervisor.seconds_since_command(self.control_time())
            values['command_age_s'] = f'{age:.3f}'
        if self.rate is not None:
            st = self.rate.stats()
            values.update({
                'sample_rate_target_Hz': f'{1.0 / self.rate.period:g}',
                'sample_rate_achieved_Hz': f'{st.achieved_rate:.3f}',
                'jitter_rms_ms': f'{st.jitter_rms * 1e3:.3f}',
                'jitter_max_ms': f'{st.jitter_max * 1e3:.3f}',
                'deadline_misses': st.deadline_misses,
                'samples': st.samples,
            })
        if self.backend is not None:
            values.update(self.backend.stats())
        values.update(self.extra_diagnostics())
        return values

    def refresh_status(self) -> None:
        """Recompute level and message from the node's state and publish on change."""
        sup = self.supervisor
        if self._failed:
            level, message = diag.ERROR, (self._failed_status
                                          or 'failed: unconfigured, 0 A (see failure)')
        elif sup is not None and sup.fault:
            level, message = diag.ERROR, f'{sup.fault}; 0 A until ~/reset_fault'
        elif not self.active:
            level, message = diag.OK, INACTIVE
        elif sup.watchdog_tripped:
            level, message = diag.WARN, (f'watchdog: no current_command for '
                                         f'{sup.config.command_timeout:g} s, 0 A')
        elif time.monotonic() - self._last_error_time < ERROR_HOLD:
            level, message = diag.WARN, (f'driver errors: {self._driver_errors} so far '
                                         f'(the last in last_driver_error)')
        else:
            level, message = diag.OK, (f'active: sampling at '
                                       f'{self.params.values["sample_rate"]:g} Hz')
        self._set_status(level, message)

    def _on_reset_fault(self, request: Trigger.Request,
                        response: Trigger.Response) -> Trigger.Response:
        sup = self.supervisor
        if sup is None:
            response.success, response.message = False, 'not configured'
        elif not sup.fault:
            response.success, response.message = True, 'no fault latched'
        elif self.last_sample is None:
            response.success, response.message = False, 'no force sample yet'
        else:
            reason = sup.reset_fault(self.last_sample.force, self.last_sample.saturated)
            if reason:
                response.success, response.message = False, f'fault kept: {reason}'
            else:
                response.success = True
                response.message = 'fault cleared: commands are applied again'
                self.get_logger().info(response.message)
        self.refresh_status()
        return response
