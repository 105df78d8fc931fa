"""
Heating without effect: the rig's thermal-runaway rule (pure python, no ROS).

A slack or slipped wire, a detached load cell or a broken crimp leave the
force where it was while the controller saturates at ``max_current`` for as
long as the reference stands.  3D-printer firmware treats the same failure
(full heating, no temperature rise) as a fault; this is the rig's version:

* the watch runs while the applied current is at or above
  ``fraction * max_current``;
* the wire *answers* at a sample whose force is at least ``min_rise`` above
  its **rest force**, the lowest force read since the watch was (re)started
  (configure, or a change of the load-cell calibration): a wire that has
  been heated that hard for that long pulls well above its cold preload;
* the current stays high for ``timeout`` without one answering sample ->
  the supervisor latches the fault (0 A until ``~/reset_fault``).

Why the rest force and not the force at the start of the heating: a wire
held hot (a high reference, the current flickering about the threshold)
does not rise any further, and must not trip.  The rule cannot see a
reading frozen above rest + ``min_rise``: heating did raise it, and a frozen
reading looks like a hot wire holding its force (the controller, which knows
the reference, warns of that case).  The derivation of the defaults is in
docs/safety.md.
"""
from dataclasses import dataclass
import math
from typing import Optional

#: A below the threshold still counted as at it (0.9 x 0.4 A is 0.36000000000000004)
CURRENT_TOLERANCE = 1e-9


@dataclass
class HeatingWatch:
    """The state of the rule: the rest force and when the unanswered heating began."""

    rest: Optional[float] = None      # N, lowest force read since the last restart
    since: Optional[float] = None     # s, start of the unanswered stretch at high current

    def restart(self) -> None:
        """Forget the rest force (a new calibration, a new wire)."""
        self.rest = None
        self.since = None

    def clear(self) -> None:
        """Restart the clock, keeping the rest force (after a reset of the fault)."""
        self.since = None

    def unanswered(self, now: float) -> float:
        """Return for how long [s] the current has been high without an answer (0 if not)."""
        return 0.0 if self.since is None else max(0.0, now - self.since)

    def update(self, force: float, current: float, now: float, threshold: float,
               timeout: float, min_rise: float) -> Optional[str]:
        """
        Take one sample: force [N], the current applied [A] while it was taken, its time [s].

        Return why heating has no effect (then the caller latches the fault
        and applies 0 A), else None.  A non-finite force is left to the
        overload check.
        """
        if not math.isfinite(force):
            return None
        rest = self.rest
        if rest is None or force < rest:
            self.rest = rest = force
        if not current >= threshold - CURRENT_TOLERANCE:
            self.since = None
            return None
        if force >= rest + min_rise:
            self.since = now
            return None
        if self.since is None:
            self.since = now
            return None
        elapsed = now - self.since
        if elapsed < timeout:
            return None
        return (f'heating without effect: {current:.2f} A for {elapsed:.1f} s, force '
                f'{force:.2f} N rose {force - rest:.2f} N above rest (< {min_rise:g} N)')
