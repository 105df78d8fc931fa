"""
One live tuning trial: its reference, its safety check and its score (pure, no ROS).

A trial of ``tune -p plant:=live`` is a rest at ``base`` followed by a hold
at each of ``levels`` in turn (steps up and down through the band), each
long enough to see a loop hunt.  It is timed by the stamps of the
controller's own ``~/state`` rows, so the same code runs in real time on a
rig and in simulated time around a lockstep plant.  The score of a level
is taken over its last ``window`` seconds: mean |error|, force ripple and
current swing peak to peak; the overshoot over the whole level; the IAE
over every level (not the rest).  Hunting ages a wire, so the current
swing is a constraint (``max_current_swing``) as well as the overshoot.
"""
from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

#: a trial whose force range stays below this fraction of its reference range found no force
NO_FORCE_FRACTION = 0.1


@dataclass(frozen=True)
class TrialShape:
    """The reference of one trial: ``rest`` s at ``base``, then ``hold`` s at each level [N]."""

    base: float = 4.0
    levels: Tuple[float, ...] = (8.0, 5.0, 6.5)
    rest: float = 10.0
    hold: float = 25.0
    window: float = 10.0

    @property
    def duration(self) -> float:
        """Return the trial's length [s]."""
        return self.rest + self.hold * len(self.levels)

    def reference(self, t: float) -> float:
        """Return the reference at ``t`` s into the trial (the base before and after)."""
        if t < self.rest or t >= self.duration:
            return self.base
        return self.levels[int((t - self.rest) // self.hold)]

    def level_spans(self) -> List[Tuple[float, float, float, float]]:
        """Return (start, end, previous level, level) of every hold [s, s, N, N]."""
        spans, previous = [], self.base
        for i, level in enumerate(self.levels):
            start = self.rest + i * self.hold
            spans.append((start, start + self.hold, previous, level))
            previous = level
        return spans


def validate_shape(shape: TrialShape, force_min: float, force_max: float) -> Optional[str]:
    """Return why ``shape`` cannot be run inside the force limits, or None."""
    if not shape.levels:
        return 'trial_levels must hold at least one level [N]'
    values = (shape.base,) + tuple(shape.levels)
    if not all(math.isfinite(v) for v in values + (shape.rest, shape.hold, shape.window)):
        return 'the trial shape must be finite numbers'
    if shape.rest <= 0.0 or shape.hold <= 0.0:
        return f'trial_rest and trial_hold must be > 0 s, not {shape.rest:g} and {shape.hold:g}'
    if not 0.0 < shape.window <= shape.hold:
        return (f'trial_window must lie in (0, trial_hold = {shape.hold:g}] s, '
                f'not {shape.window:g}')
    if not force_min < force_max:
        return f'force_min must be below force_max, not {force_min:g} >= {force_max:g} N'
    outside = [v for v in values if not force_min < v < force_max]
    if outside:
        return (f'trial_base and trial_levels must lie strictly inside force_min .. force_max '
                f'({force_min:g} .. {force_max:g} N): {outside} do not')
    steps = [abs(b - a) for a, b in zip(values, values[1:])]
    if min(steps) <= 0.0:
        return ('each trial level must differ from the one before it (and the first from '
                'trial_base)')
    return None


def limit_breach(force: float, force_min: float, force_max: float) -> Optional[str]:
    """Return why ``force`` [N] ends a trial (outside the limits, or not a number), or None."""
    if not math.isfinite(force):
        return f'force {force} is not a number'
    if force > force_max:
        return f'force {force:.3f} N above force_max {force_max:g} N'
    if force < force_min:
        return f'force {force:.3f} N below force_min {force_min:g} N'
    return None


@dataclass(frozen=True)
class LevelScore:
    """One hold of a trial: its step's overshoot, and its last window."""

    level: float           # N
    overshoot: float       # % of the step, beyond the level in the step's direction
    mean_abs_error: float  # N, over the window
    ripple: float          # N peak to peak, over the window
    swing: float           # A peak to peak of the command, over the window


def _worst(name: str, doc: str) -> property:
    """Return a property: the largest ``name`` over the score's levels."""
    return property(lambda self: max(getattr(level, name) for level in self.levels), doc=doc)


@dataclass(frozen=True)
class TrialScore:
    """A whole trial: the objective and the worst of its levels."""

    iae: float                    # N s over the holds
    levels: Tuple[LevelScore, ...]

    #: the worst level's figure of each kind (what the constraints are held to)
    overshoot = _worst('overshoot', 'the worst step overshoot [%]')
    mean_abs_error = _worst('mean_abs_error', "the worst window's mean |error| [N]")
    ripple = _worst('ripple', "the worst window's force ripple [N p-p]")
    swing = _worst('swing', "the worst window's current swing [A p-p]")


def current_swing(command: Sequence[float]) -> float:
    """
    Return the current swing of a hold [A p-p]: the live score's hunting term.

    Its own function so that a model-side score can count the same term.
    """
    values = np.asarray(command, dtype=float)
    values = values[np.isfinite(values)]
    return float(values.max() - values.min()) if values.size else 0.0


def swing_violation(score: TrialScore, max_current_swing: float) -> Optional[str]:
    """Return how ``score`` misses the current-swing constraint (0 = none), or None."""
    if max_current_swing > 0.0 and score.swing > max_current_swing:
        return f'current swing {score.swing:.3f} A > {max_current_swing:g} A'
    return None


def violations(score: TrialScore, max_overshoot: float,
               max_current_swing: float) -> Tuple[str, ...]:
    """Return the constraints ``score`` misses (a 0 limit is no constraint)."""
    missed = []
    if max_overshoot > 0.0 and score.overshoot > max_overshoot:
        missed.append(f'overshoot {score.overshoot:.1f} % > {max_overshoot:g} %')
    swing = swing_violation(score, max_current_swing)
    if swing:
        missed.append(swing)
    return tuple(missed)


def no_force(force: Sequence[float], shape: TrialShape) -> Optional[str]:
    """Return why a whole trial's force shows no wire (it did not follow at all), or None."""
    values = np.asarray(force, dtype=float)
    values = values[np.isfinite(values)]
    band = max((shape.base,) + tuple(shape.levels)) - min((shape.base,) + tuple(shape.levels))
    if values.size == 0:
        return 'no finite force sample in the whole trial'
    spread = float(values.max() - values.min())
    if spread < NO_FORCE_FRACTION * band:
        return (f'the force stayed within {values.min():.3f} .. {values.max():.3f} N while the '
                f'reference went {band:g} N through the band')
    return None


Span = Tuple[float, float, float, float]


def score_trial(time: Sequence[float], force: Sequence[float], command: Sequence[float],
                shape: TrialShape, spans: Optional[Sequence[Span]] = None) -> TrialScore:
    """
    Score one trial's rows (``time`` in s from the trial's start).

    ``spans``: (start, end, previous level, level) of each hold as the
    controller took its reference (default: the shape's own timing).
    ValueError if a hold has no row in its window (the trial was cut short).
    """
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    u = np.asarray(command, dtype=float)
    scores, iae = [], 0.0
    for start, end, previous, level in (shape.level_spans() if spans is None else spans):
        inside = (t >= start) & (t < end)
        window = inside & (t >= end - shape.window)
        if not window.any():
            raise ValueError(f'no sample in the last {shape.window:g} s of the hold at '
                             f'{level:g} N')
        step = level - previous
        held = f[inside]
        beyond = (held.max() - level) if step > 0 else (level - held.min())
        overshoot = 100.0 * max(0.0, float(beyond)) / abs(step)
        error = np.abs(level - f[inside])
        dt = np.diff(t[inside], append=end)
        iae += float(np.sum(error * np.clip(dt, 0.0, None)))
        scores.append(LevelScore(level, overshoot, float(np.mean(np.abs(level - f[window]))),
                                 float(np.ptp(f[window])), current_swing(u[window])))
    return TrialScore(iae, tuple(scores))
