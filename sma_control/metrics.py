"""
Closed-loop performance figures: step response and tracking error.

Pure numpy.  The inputs are sampled traces on one time base (one row per
force sample): time [s], reference [N], measured force [N], applied current
[A].  Steps are found in the reference itself, so the same code scores a
single step, a staircase or a random step sequence.

Definitions (each step from level r0 to r1 = r0 + d, scored from the first
sample with the new reference until the next step or the end of the trace):

- overshoot [%]: how far the force goes past r1 in the direction of d,
  as a percentage of |d| (0 if it never passes r1);
- rise time [s]: from the first sample at or beyond r0 + 0.1·d to the first
  at or beyond r0 + 0.9·d (NaN if 90 % is never reached);
- settling time [s]: from the step until the force enters and stays inside
  r1 ± 2 % of |d| (NaN if it is outside the band at the end of the segment).
  The band is relative to the step size, not to r1, so a 4 N step on a 4 N
  preload is judged as strictly as a step from zero.  ``min_band`` [N] puts
  a floor under it: a load cell that reads in 2 g (0.02 N) quanta cannot
  stay inside ±0.01 N, the 2 % band of a 0.5 N step.

A segment ends at the next change of the reference of any size; only
changes of at least ``min_step`` are scored as steps (a sine changes a
little every sample and has none).
"""
from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

import numpy as np

#: reference changes smaller than this [N] are not steps: a 2.5 N sine at 0.1 Hz
#: moves at most 0.08 N per 20 Hz sample
DEFAULT_MIN_STEP = 0.2
#: settling band as a fraction of the step size
DEFAULT_SETTLING_BAND = 0.02


@dataclass(frozen=True)
class StepResult:
    """The response to one reference step."""

    time: float            # s, first sample with the new reference
    start: float           # N, reference before the step
    target: float          # N, reference after the step
    overshoot: float       # % of |target - start|
    rise_time: float       # s (10-90 %), NaN if 90 % not reached
    settling_time: float   # s (band 2 % of the step), NaN if not settled

    @property
    def settled(self) -> bool:
        """Return True if the force settled inside the band before the next step."""
        return not math.isnan(self.settling_time)


@dataclass(frozen=True)
class TrackingResult:
    """Tracking error and actuator effort over a time window."""

    rms_error: float       # N
    max_error: float       # N, largest |reference - force|
    mean_error: float      # N, mean of reference - force (a steady offset shows here)
    iae: float             # N·s, integral of |reference - force|
    peak_current: float    # A
    samples: int


def _arrays(*traces: Sequence[float]) -> List[np.ndarray]:
    arrays = [np.asarray(x, dtype=float) for x in traces]
    lengths = {len(a) for a in arrays}
    if len(lengths) != 1:
        raise ValueError(f'traces must have equal lengths, got {sorted(lengths)}')
    if arrays[0].ndim != 1:
        raise ValueError('traces must be one-dimensional')
    if len(arrays[0]) > 1 and np.any(np.diff(arrays[0]) <= 0.0):
        raise ValueError('time must increase strictly')
    return arrays


def detect_steps(reference: Sequence[float], min_step: float = DEFAULT_MIN_STEP) -> List[int]:
    """Return the indices where the reference jumps by at least ``min_step`` [N]."""
    r = np.asarray(reference, dtype=float)
    if len(r) < 2:
        return []
    return [int(k) + 1 for k in np.flatnonzero(np.abs(np.diff(r)) >= min_step)]


def step_response(time: Sequence[float], force: Sequence[float], start: float,
                  target: float, band: float = DEFAULT_SETTLING_BAND,
                  min_band: float = 0.0) -> StepResult:
    """Score one step whose new reference ``target`` holds over the whole trace."""
    t, y = _arrays(time, force)
    if len(t) == 0:
        raise ValueError('a step response needs at least one sample')
    delta = target - start
    if delta == 0.0:
        raise ValueError('a step needs target != start')
    sign = math.copysign(1.0, delta)
    size = abs(delta)
    past = sign * (y - target)
    overshoot = max(0.0, float(np.max(past))) / size * 100.0

    def first_reaching(fraction: float) -> Optional[int]:
        hits = np.flatnonzero(sign * (y - (start + fraction * delta)) >= 0.0)
        return int(hits[0]) if len(hits) else None

    k10, k90 = first_reaching(0.1), first_reaching(0.9)
    rise = float(t[k90] - t[k10]) if k10 is not None and k90 is not None else math.nan

    outside = np.flatnonzero(np.abs(y - target) > max(band * size, min_band))
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(y) - 1:
        settling = math.nan
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    return StepResult(float(t[0]), float(start), float(target), overshoot, rise, settling)


def step_metrics(time: Sequence[float], reference: Sequence[float], force: Sequence[float],
                 min_step: float = DEFAULT_MIN_STEP, band: float = DEFAULT_SETTLING_BAND,
                 min_band: float = 0.0) -> List[StepResult]:
    """Score every step of the reference (a segment runs until the reference next changes)."""
    t, r, y = _arrays(time, reference, force)
    changes = [int(k) + 1 for k in np.flatnonzero(np.diff(r) != 0.0)] + [len(t)]
    results = []
    for k in detect_steps(r, min_step):
        end = next(c for c in changes if c > k)
        results.append(step_response(t[k:end], y[k:end], r[k - 1], r[k], band, min_band))
    return results


def tracking_metrics(time: Sequence[float], reference: Sequence[float],
                     force: Sequence[float], current: Sequence[float],
                     start_time: float = -math.inf) -> TrackingResult:
    """Return the tracking error and peak current over samples at ``time >= start_time``."""
    t, r, y, i = _arrays(time, reference, force, current)
    keep = t >= start_time
    t, r, y, i = t[keep], r[keep], y[keep], i[keep]
    if len(t) == 0:
        raise ValueError(f'no samples at or after {start_time} s')
    e = r - y
    abs_e = np.abs(e)
    iae = float(np.sum(0.5 * (abs_e[1:] + abs_e[:-1]) * np.diff(t))) if len(t) > 1 else 0.0
    return TrackingResult(
        rms_error=float(np.sqrt(np.mean(e * e))),
        max_error=float(np.max(abs_e)),
        mean_error=float(np.mean(e)),
        iae=iae,
        peak_current=float(np.max(i)),
        samples=int(len(t)),
    )
