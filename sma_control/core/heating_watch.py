"""
The controller's view of heating without effect (pure python, no ROS).

The rig faults when its current stays high while the force stays at the
wire's rest (``sma_hw/heating.py``); the controller knows more, the
reference, so it watches the way 3D-printer firmware watches a heater: while
it commands at least ``fraction`` of its top current limit and the force is
short of the reference by more than ``min_rise``, the force must rise by
``min_rise`` every ``timeout`` seconds (each rise restarts the clock).  If it
does not, the input supervisor reports WARN (the rig, not the controller,
switches the current off).  This also names a reading frozen below the
reference, which the rig cannot tell from a hot wire, and a reference out of
the wire's reach.
"""
from dataclasses import dataclass
import math
from typing import Optional

#: A below the threshold still counted as at it (0.9 x 0.4 A is 0.36000000000000004)
CURRENT_TOLERANCE = 1e-9


@dataclass
class HeatingEffectWatch:
    """When the present stretch of high command began, and the force then."""

    since: Optional[float] = None     # s (stamp) of the start, or of the last rise
    base: float = math.nan            # N, the force then
    warning: str = ''                 # non-empty while heating has had no effect

    def clear(self) -> bool:
        """Forget the stretch; return True if a warning ended."""
        self.since = None
        ended = bool(self.warning)
        self.warning = ''
        return ended

    def elapsed(self, stamp: float) -> float:
        """Return how long [s] the present stretch has run without a rise (0 if none)."""
        return 0.0 if self.since is None else max(0.0, stamp - self.since)

    def update(self, force: float, reference: float, command: float, stamp: float,
               threshold: float, timeout: float, min_rise: float) -> Optional[bool]:
        """
        Take one answered sample; return True when a warning starts, False when one ends.

        None: nothing changed.  ``stamp`` 0 (an unstamped sample) gives no
        time, so it is left out.
        """
        if stamp <= 0.0:
            return None
        if not (command >= threshold - CURRENT_TOLERANCE and reference - force > min_rise):
            return False if self.clear() else None
        if self.since is None or force >= self.base + min_rise:
            self.since, self.base = stamp, force
            return False if self.clear_warning() else None
        elapsed = stamp - self.since
        if self.warning or elapsed < timeout:
            return None
        self.warning = (f'heating without effect: {command:.2f} A for {elapsed:.1f} s, '
                        f'force rose {force - self.base:.2f} N')
        return True

    def clear_warning(self) -> bool:
        """End a warning (the force rose); return True if one ended."""
        ended = bool(self.warning)
        self.warning = ''
        return ended
