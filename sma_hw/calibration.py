"""
Linear calibration between SI units and a driver's raw units (pure python).

A driver speaks in its own units: volts for the NI DAQ, ADC and DAC counts
for a microcontroller.  The node keeps SI everywhere else, so the two
conversions live here, set from parameters:

* load cell:  ``force [N] = force_gain * (signal - force_offset)``
  (``force_offset`` is the tare: the signal with no load);
* current driver:  ``command = current_offset + current_gain * current [A]``.
"""
from dataclasses import dataclass
import math
from typing import Optional


@dataclass(frozen=True)
class Calibration:
    """Gains and offsets of the load-cell and current-driver conversions."""

    force_gain: float = 1.0       # N per signal unit
    force_offset: float = 0.0     # signal units at zero force (tare)
    current_gain: float = 1.0     # command units per A (> 0)
    current_offset: float = 0.0   # command units at 0 A

    def validate(self) -> Optional[str]:
        """Return why this calibration is unusable, or None."""
        for name in ('force_gain', 'force_offset', 'current_gain', 'current_offset'):
            if not math.isfinite(getattr(self, name)):
                return f'{name} must be finite, got {getattr(self, name)!r}'
        if self.force_gain == 0.0:
            return 'force_gain must not be 0'
        if self.current_gain <= 0.0:
            return (f'current_gain must be > 0 (a larger command must mean a larger '
                    f'current), got {self.current_gain!r}')
        return None

    def force(self, signal: float) -> float:
        """Load-cell signal -> newtons."""
        return self.force_gain * (signal - self.force_offset)

    def command(self, current: float) -> float:
        """Amperes -> driver command units."""
        return self.current_offset + self.current_gain * current

    def current(self, command: float) -> float:
        """Driver command units -> amperes (inverse of :meth:`command`)."""
        return (command - self.current_offset) / self.current_gain
