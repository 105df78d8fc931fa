"""
Sampling-loop timing statistics (pure python, no ROS).

A timer-driven loop in Python on a shared machine does not tick exactly at
``sample_rate``; the user must be able to see how far off it is, because the
controller's design model assumes a constant sample time.  ``RateMonitor``
is fed the monotonic instant of every tick and reports the achieved rate,
the jitter of the intervals and the deadline misses.
"""
from collections import deque
from dataclasses import dataclass
import math
from typing import Deque, Optional


@dataclass(frozen=True)
class RateStats:
    """Timing of the recent ticks."""

    samples: int             # ticks since start
    achieved_rate: float     # Hz over the window
    jitter_rms: float        # s, RMS of (interval - period) over the window
    jitter_max: float        # s, largest |interval - period| over the window
    deadline_misses: int     # intervals longer than 1.5 periods, since start


class RateMonitor:
    """Collect tick instants; intervals over 1.5 periods count as deadline misses."""

    def __init__(self, period: float, window: int = 200) -> None:
        if not period > 0.0:
            raise ValueError(f'period must be > 0, got {period!r}')
        self.period = period
        self._intervals: Deque[float] = deque(maxlen=window)
        self._last: Optional[float] = None
        self.samples = 0
        self.deadline_misses = 0

    def tick(self, now: float) -> None:
        """Record one tick at monotonic time ``now`` [s]."""
        self.samples += 1
        if self._last is not None:
            interval = now - self._last
            self._intervals.append(interval)
            if interval > 1.5 * self.period:
                self.deadline_misses += 1
        self._last = now

    def stats(self) -> RateStats:
        """Return the statistics of the window."""
        n = len(self._intervals)
        if n == 0:
            return RateStats(self.samples, 0.0, 0.0, 0.0, self.deadline_misses)
        total = sum(self._intervals)
        errors = [i - self.period for i in self._intervals]
        return RateStats(
            samples=self.samples,
            achieved_rate=n / total if total > 0 else math.inf,
            jitter_rms=math.sqrt(sum(e * e for e in errors) / n),
            jitter_max=max(abs(e) for e in errors),
            deadline_misses=self.deadline_misses,
        )
