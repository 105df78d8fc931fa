"""
The safety rules of a rig, independent of any controller (pure python, no ROS).

``hardware`` and ``sim_plant`` pass every command and every force sample
through one :class:`SafetySupervisor`, so both nodes enforce the same
promises:

* a command is clamped into ``[0, max_current]``;
* a NaN or infinite command is rejected and the output goes to 0 A (the
  previous value is *not* kept: a sender that produces NaN has lost track of
  the wire, so its last finite value is not trustworthy either);
* no command for ``command_timeout`` -> 0 A (the watchdog; the next valid
  command resumes normally);
* a force above ``max_force`` or a saturated load-cell reading -> 0 A and a
  latched fault that only :meth:`SafetySupervisor.reset_fault` clears (a
  saturated reading means the force is unknown, so it is treated as an
  overload);
* the current at or above ``heating_fraction * max_current`` for
  ``heating_timeout`` while the force stays within ``heating_min_rise`` of
  the wire's rest force -> 0 A and a latched fault (heating without effect,
  :mod:`sma_hw.heating`).

:meth:`SafetySupervisor.check_sample` is the one per-sample check: the rig
node and the in-process engine (``sma_loop.engine``) both call it.
"""
from dataclasses import dataclass, field
import math
from typing import Dict, Optional

from sma_hw.heating import HeatingWatch

#: event names counted by the supervisor (keys of ``SafetySupervisor.events``)
EVENTS = ('clamped', 'rejected', 'watchdog', 'overload', 'saturation', 'heating')


@dataclass(frozen=True)
class SafetyConfig:
    """The limits of one rig."""

    max_current: float = 0.4      # A, the wire's rating
    command_timeout: float = 0.5  # s without a command -> 0 A
    max_force: float = 15.0       # N, overload threshold
    # heating without effect (docs/safety.md: why these defaults)
    heating_fraction: float = 0.9     # of max_current: the watch runs at or above it
    heating_timeout: float = 20.0     # s at high current without the force answering
    heating_min_rise: float = 0.5     # N above the rest force that counts as an answer

    def validate(self) -> Optional[str]:
        """Return why these limits are unusable, or None."""
        for name in ('max_current', 'command_timeout', 'max_force', 'heating_fraction',
                     'heating_timeout', 'heating_min_rise'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                return f'{name} must be a finite number > 0, got {value!r}'
        if self.heating_fraction > 1.0:
            return (f'heating_fraction must be in (0, 1] (of max_current), '
                    f'got {self.heating_fraction!r}')
        return None

    @property
    def heating_threshold(self) -> float:
        """Return the current [A] from which the heating watch runs."""
        return self.heating_fraction * self.max_current


@dataclass(frozen=True)
class Decision:
    """What the supervisor made of one command."""

    current: float          # A to apply, inside [0, max_current]
    event: Optional[str]    # 'clamped', 'rejected', 'fault' or None
    reason: str = ''        # human-readable, for the log


@dataclass
class SafetySupervisor:
    """Limits commands, runs the watchdog and latches overloads."""

    config: SafetyConfig
    events: Dict[str, int] = field(default_factory=lambda: {e: 0 for e in EVENTS})
    fault: str = ''                   # non-empty while a fault is latched
    fault_time: Optional[float] = None  # s (the rig's control time) when it latched
    watchdog_tripped: bool = False
    heating: HeatingWatch = field(default_factory=HeatingWatch)
    _last_command_time: Optional[float] = None

    def __post_init__(self) -> None:
        """Refuse unusable limits at once."""
        problem = self.config.validate()
        if problem:
            raise ValueError(problem)

    # --- commands -----------------------------------------------------------------------
    def command(self, value: float, now: float) -> Decision:
        """Turn a requested current [A] received at ``now`` [s] into the current to apply."""
        self._last_command_time = now
        self.watchdog_tripped = False
        if self.fault:
            return Decision(0.0, 'fault', f'fault latched ({self.fault}): 0 A')
        try:
            value = float(value)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value):
            self.events['rejected'] += 1
            return Decision(0.0, 'rejected', f'command {value!r} rejected: 0 A applied')
        limited = min(max(value, 0.0), self.config.max_current)
        if limited != value:
            self.events['clamped'] += 1
            return Decision(limited, 'clamped',
                            f'command {value:.4g} A clamped to {limited:.4g} A '
                            f'(limits [0, {self.config.max_current:.4g}] A)')
        return Decision(limited, None)

    def watchdog_expired(self, now: float) -> bool:
        """Return True once when ``command_timeout`` passed since the last command."""
        if self.watchdog_tripped:
            return False
        start = self._last_command_time
        if start is None or now - start < self.config.command_timeout:
            return False
        self.watchdog_tripped = True
        self.events['watchdog'] += 1
        return True

    def disarm_watchdog(self) -> None:
        """Wait for the first command before timing (at activation: 0 A needs no watchdog)."""
        self._last_command_time = None
        self.watchdog_tripped = False

    def seconds_since_command(self, now: float) -> float:
        """Age of the last command [s] (inf if none yet)."""
        if self._last_command_time is None:
            return math.inf
        return now - self._last_command_time

    # --- force samples ------------------------------------------------------------------
    def check_force(self, force: float, saturated: bool) -> bool:
        """Check one sample; return True if it *newly* latched a fault (then apply 0 A)."""
        if self.fault:
            return False
        if saturated:
            self.events['saturation'] += 1
            self.fault = (f'load-cell ADC saturated (reading {force:.3f} N): '
                          'force unknown')
            return True
        if not math.isfinite(force) or force > self.config.max_force:
            self.events['overload'] += 1
            self.fault = (f'overload: force {force:.3f} N > max_force '
                          f'{self.config.max_force:.3f} N')
            return True
        return False

    def check_sample(self, force: float, saturated: bool, current: float, now: float) -> bool:
        """
        Check one sample taken at ``now`` [s] with ``current`` [A] applied: the per-sample rule.

        Overload and saturation first, then heating without effect.  Return
        True if it *newly* latched a fault (then apply 0 A).
        """
        if self.check_force(force, saturated):
            self.fault_time = now
            return True
        if self.fault:
            return False
        config = self.config
        reason = self.heating.update(force, current, now, config.heating_threshold,
                                     config.heating_timeout, config.heating_min_rise)
        if reason is None:
            return False
        self.events['heating'] += 1
        self.fault = reason
        self.fault_time = now
        return True

    def reset_fault(self, force: float, saturated: bool) -> Optional[str]:
        """Clear a latched fault if the latest sample is safe; return why not, or None."""
        if not self.fault:
            return None
        if saturated:
            return 'load-cell ADC still saturated'
        if not math.isfinite(force) or force > self.config.max_force:
            return f'force {force:.3f} N still above max_force {self.config.max_force:.3f} N'
        self.fault = ''
        self.fault_time = None
        self.heating.clear()       # the heating watch starts its clock again
        return None

    def reconfigure(self, config: SafetyConfig) -> None:
        """Use new limits; state (fault, watchdog, counters) is kept."""
        problem = config.validate()
        if problem:
            raise ValueError(problem)
        self.config = config
