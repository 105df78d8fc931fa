"""
Hunting in a hold, seen from the controller's own samples (pure python, no ROS).

A loop that hunts swings its current across much of its range while the
reference stands still, and the force crosses the reference back and forth:
the wire is thermally cycled (it ages) while the force only looks noisy.
The watch keeps the last ``window`` seconds of a still reference; when the
command swings by more than ``fraction`` of ``max_current`` peak to peak
in *each half* of that window and the force crosses the reference at least
``MIN_CROSSINGS / 2`` times in each half, it reports a :class:`Hunting`
finding: the current's range, the period (two crossings a cycle) and the
reference level.  Both halves, because hunting is sustained: a step's
transient (the current saturating, then settling) is one large swing that
decays, and the load cell's noise makes the force cross a settled reference
many times; together they filled one window after every step of the demo
(45 WARNs a run) when the whole window was judged at once.  For the same
reason the first half window after a change of the reference (the
transient) is not kept: a finding needs 1.5 windows of a still reference,
and its range is the hold's, not the step's.  The window is
judged every ``window / JUDGE_STEPS`` of stamps, not every sample, so a
sample costs an append (the finding is at most that late).  The input
supervisor turns a finding into WARN (``hunting: 0.00–0.40 A every 1.9 s at
5.0 N``) and a field of ``~/state`` (the swing, 0 while none).
"""
from collections import deque
from dataclasses import dataclass
import math
from typing import Deque, List, Optional, Tuple

from sma_control.core.model import finite_number as _finite

#: least number of times the force must cross the reference inside the window
MIN_CROSSINGS = 4
#: a reference moving by more than this [N] between samples is not still
STILL_TOLERANCE = 1e-9
#: the window is judged this many times per window length of stamps
JUDGE_STEPS = 20


@dataclass(frozen=True)
class HuntingConfig:
    """The watch's thresholds (the controller's ``hunting_fraction``, ``hunting_window``)."""

    fraction: float = 0.25        # of max_current, p-p, inside the window
    window: float = 10.0          # s
    max_current: float = 0.4      # A


def validate_hunting_config(config: HuntingConfig) -> Optional[str]:
    """Return why ``config`` cannot be used, or None."""
    if not (_finite(config.fraction) and 0.0 < config.fraction <= 1.0):
        return f'hunting_fraction must be in (0, 1] (of current_limits max), got {config.fraction}'
    if not (_finite(config.window) and 0.0 < config.window <= 3600.0):
        return f'hunting_window must be in (0, 3600] s, got {config.window}'
    if not (_finite(config.max_current) and config.max_current > 0.0):
        return f'max_current must be > 0 A, got {config.max_current}'
    return None


@dataclass(frozen=True)
class Hunting:
    """A finding: the command's range [A], the period [s] and the reference [N]."""

    low: float
    high: float
    period: float
    level: float

    @property
    def swing(self) -> float:
        """Return the command's swing [A] peak to peak."""
        return self.high - self.low

    def describe(self) -> str:
        """Return the diagnostics' message."""
        return (f'hunting: {self.low:.2f}–{self.high:.2f} A every {self.period:.1f} s '
                f'at {self.level:.1f} N')


class HuntingWatch:
    """Samples of the present still stretch, and the finding they make (if any)."""

    def __init__(self, config: HuntingConfig = HuntingConfig()) -> None:
        reason = validate_hunting_config(config)
        if reason:
            raise ValueError(reason)
        self.config = config
        self._samples: Deque[Tuple[float, float, float]] = deque()   # stamp, command, sign
        self._reference: Optional[float] = None
        self._judged = -math.inf          # s, stamp of the last judgement
        self._since = -math.inf           # s, stamp at which the reference last changed
        self.finding: Optional[Hunting] = None

    def reset(self) -> bool:
        """Forget the stretch (reference moved, control stopped); True if a finding ended."""
        self._samples.clear()
        self._reference = None
        self._judged = -math.inf
        ended = self.finding is not None
        self.finding = None
        return ended

    def update(self, stamp: float, reference: float, force: float,
               command: float) -> Optional[bool]:
        """
        Take one answered sample; return True when hunting starts, False when it ends.

        None: nothing changed.  A reference that differs from the last one
        starts a new stretch.  Non-finite values and unstamped samples are
        left out.
        """
        if not (_finite(stamp) and _finite(reference) and _finite(force) and _finite(command)
                and stamp > 0.0):
            return None
        changed: Optional[bool] = None
        if self._reference is None or abs(reference - self._reference) > STILL_TOLERANCE:
            if self.reset():
                changed = False
            self._reference = reference
            self._since = stamp
        if stamp < self._since + self.config.window / 2.0:
            return changed                  # the step's transient
        samples = self._samples
        error = reference - force
        samples.append((stamp, command, 1.0 if error > 0.0 else (-1.0 if error < 0.0 else 0.0)))
        while samples and samples[0][0] < stamp - self.config.window:
            samples.popleft()
        if stamp - self._judged < self.config.window / JUDGE_STEPS:
            return changed
        self._judged = stamp
        finding = self._judge(stamp, reference)
        was = self.finding is not None
        self.finding = finding
        if finding is not None and not was:
            return True
        if finding is None and was:
            return False
        return changed

    def _judge(self, stamp: float, reference: float) -> Optional[Hunting]:
        samples = self._samples
        window = self.config.window
        # a full window of a still reference, else nothing can be said yet
        if not samples or stamp - samples[0][0] < 0.95 * window:
            return None
        middle = stamp - window / 2.0
        halves = ([s for s in samples if s[0] < middle], [s for s in samples if s[0] >= middle])
        threshold = self.config.fraction * self.config.max_current
        crossings: List[float] = []
        for half in halves:
            commands = [c for _, c, _ in half]
            if not commands or max(commands) - min(commands) <= threshold:
                return None
            found = _crossings(half)
            if 2 * len(found) < MIN_CROSSINGS:
                return None
            crossings.extend(found)
        commands = [c for _, c, _ in samples]
        period = 2.0 * (crossings[-1] - crossings[0]) / (len(crossings) - 1)
        return Hunting(min(commands), max(commands), period, reference)

    @property
    def swing(self) -> float:
        """Return the finding's swing [A], 0 while there is none (the ~/state field)."""
        return self.finding.swing if self.finding is not None else 0.0


def _crossings(samples) -> List[float]:
    """Return the stamps [s] at which the error's sign changes (zero errors skipped)."""
    found = []
    last = 0.0
    for t, _, sign in samples:
        if sign == 0.0:
            continue
        if last and sign != last:
            found.append(t)
        last = sign
    return found
