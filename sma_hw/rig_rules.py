"""
A rig's per-command and per-sample sequence, written once (pure python, no ROS).

``hardware`` and ``sim_plant`` (``sma_hw.nodes.rig_node``, also each wire of
``sma_hw.nodes.wire_set``) and the in-process engine's simulated wire
(``sma_loop.engine.WirePlant``) all drive their backend through one
:class:`RigRules`, so the order of the safety steps cannot drift apart:

* per command: the supervisor's limits (clamped into ``[0, max_current]``,
  a non-finite command 0 A, 0 A while a fault is latched), then the backend;
* per sample: the watchdog first (no command for ``command_timeout`` -> 0 A,
  while active), then the load cell, then the supervisor's per-sample check
  (``SafetySupervisor.check_sample``: overload, saturation, heating without
  effect) -> 0 A and a latched fault.

A failed backend operation (:class:`~sma_hw.drivers.base.DriverError`) is
counted and told to the host, not raised: the sequence goes on as the node
always did (a failed 0 A of the watchdog does not skip the sample).  What happened
reaches the caller through a :class:`RigHost` (the node logs and publishes);
without a host (the engine reads the state instead) nothing is told, and a
driver error is raised: where no one listens it must not pass silently.
"""
from typing import Callable, Optional, Protocol

from sma_hw.backends import ForceSample, RigBackend
from sma_hw.drivers.base import DriverError
from sma_hw.safety import SafetyConfig, SafetySupervisor

#: events told to :meth:`RigHost.rig_event` (the command's two come from ``Decision.event``)
RIG_EVENTS = ('clamped', 'rejected', 'watchdog', 'fault')


class RigHost(Protocol):
    """What a rig tells whoever runs it."""

    def current_applied(self, current: float) -> None:
        """Take note that ``current`` [A] flows from now on (a node publishes it)."""

    def rig_event(self, event: str, message: str) -> None:
        """Hear of one of ``RIG_EVENTS``, with the line for the log."""

    def driver_failed(self, exc: DriverError) -> None:
        """Hear of a failed backend operation (``RigRules.failures`` counts them in a row)."""


def watchdog_message(config: SafetyConfig) -> str:
    """Return the log line of a tripped watchdog."""
    return f'watchdog: no current_command for {config.command_timeout:g} s: 0 A'


def fault_message(fault: str) -> str:
    """Return the log line of a newly latched fault."""
    return f'{fault}: 0 A until ~/reset_fault'


class RigRules:
    """
    One backend behind one :class:`~sma_hw.safety.SafetySupervisor`: the state of a rig.

    ``applied`` is the current [A] the backend applies now, ``last_sample``
    the latest reading (kept from an earlier backend, if given, until the
    first sample of this one), ``failures`` the failed backend operations
    in a row.  ``host`` hears what happens (None: the engine, which hears
    nothing and on which a driver error is raised).
    """

    def __init__(self, backend: RigBackend, config: SafetyConfig,
                 host: Optional[RigHost] = None,
                 last_sample: Optional[ForceSample] = None) -> None:
        self.backend: Optional[RigBackend] = backend
        self.supervisor = SafetySupervisor(config)
        self.host = host
        self.applied = 0.0
        self.last_sample = last_sample
        self.failures = 0
        #: ns of the clock given to :meth:`sample`, half-way through the last acquisition
        self.acquired_ns = 0

    # --- output -------------------------------------------------------------------------
    def zero(self, now: float) -> float:
        """Write 0 A now; raise what the backend raises (on a shutdown path the caller logs)."""
        self.applied = self.backend.apply(0.0, now)
        if self.host is not None:
            self.host.current_applied(self.applied)
        return self.applied

    def activate(self) -> None:
        """Start a run: the watchdog waits for the first command, earlier failures are past."""
        self.supervisor.disarm_watchdog()
        self.failures = 0

    def set_current(self, current: float, now: float) -> float:
        """Apply an already limited ``current`` [A] from ``now`` [s]; return what flows."""
        try:
            self.applied = self.backend.apply(current, now)
        except DriverError as exc:          # told; the current held is unchanged
            self._failed(exc)
            return self.applied
        self.failures = 0
        if self.host is not None:
            self.host.current_applied(self.applied)
        return self.applied

    def command(self, value: float, now: float) -> float:
        """Limit the current asked for at ``now`` [s], apply it; return the current flowing."""
        decision = self.supervisor.command(value, now)
        if decision.event in ('clamped', 'rejected') and self.host is not None:
            self.host.rig_event(decision.event, decision.reason)
        return self.set_current(decision.current, now)

    # --- sampling -----------------------------------------------------------------------
    def sample(self, now: float, active: bool = True,
               clock: Optional[Callable[[], int]] = None) -> Optional[ForceSample]:
        """
        Run one sample at ``now`` [s]: watchdog, load cell, the supervisor's check.

        The watchdog's 0 A only while ``active`` (it is timed regardless).
        ``clock`` (ns), if given, is read just before and after the
        acquisition: ``acquired_ns`` is their midpoint.  Return the sample,
        or None if the backend failed to take it (told to the host).
        """
        supervisor = self.supervisor
        if supervisor.watchdog_expired(now) and active:
            self._tell('watchdog', watchdog_message(supervisor.config))
            self.set_current(0.0, now)
        before = clock() if clock is not None else 0
        try:
            sample = self.backend.sample(now)
        except DriverError as exc:
            self._failed(exc)
            return None
        self.failures = 0
        if clock is not None:
            self.acquired_ns = (before + clock()) // 2
        self.last_sample = sample
        if supervisor.check_sample(sample.force, sample.saturated, self.applied, now):
            self._tell('fault', fault_message(supervisor.fault))
            self.set_current(0.0, now)
        return sample

    def _tell(self, event: str, message: str) -> None:
        if self.host is not None:
            self.host.rig_event(event, message)

    def _failed(self, exc: DriverError) -> None:
        self.failures += 1
        if self.host is None:
            raise exc
        self.host.driver_failed(exc)
