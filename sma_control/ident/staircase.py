"""
A short staircase that finds where a wire's force moves and how fast it settles.

A hysteretic wire (``flexinol_ht``: no force below ~0.3 A, 8-18 s to
settle) wastes most of an evenly spread experiment: levels where the force
does not move excite nothing, and holds shorter than the settling time never
show the branches.  So ``excite design:=auto`` first walks the current up in
equal stairs from 0 to ``max_current`` and back down to 0, holding each stair,
and reads off the settled force of every stair on the heating (up) and the
cooling (down) branch and the time each step took.  ``auto_design`` then puts
the main experiment's levels where the force moves and its holds at a few
settling times.

Convention of the series (the project's timing convention): ``currents[k]``
is the current held during sample period k and ``forces[k]`` the force
measured at the end of that period, so ``forces[k]`` is the first sample that
sees ``currents[k]`` and a step at period j is seen from ``forces[j]`` on.
"""
from dataclasses import dataclass, field
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

#: fraction of a stair's hold at its end whose median is the stair's settled force
SETTLED_TAIL = 0.2
#: a current interval belongs to the active band when its dF/dI is at least this
#: fraction of the mean slope (force span / current range) on either branch
BAND_SLOPE = 0.25
#: steps smaller than this fraction of the force span are not timed
TIMED_STEP = 0.05
#: a stair whose settled force still drifts by this fraction of the span is unsettled
DRIFT = 0.02
#: shortest centred moving-average window for the crossing times [s]
SMOOTHING = 0.25
#: the window widens until the averaged noise is this fraction of the step
SMOOTHED_NOISE = 0.01


class StaircaseError(ValueError):
    """The staircase cannot be analysed or found nothing to excite; the message says why."""


@dataclass(frozen=True)
class StaircaseDesign:
    """Stairs of ``max_current / steps`` from 0 up to ``max_current`` and back to 0."""

    max_current: float = 0.4      # A: the top stair
    steps: int = 8                # stairs between 0 and the top (2 * steps + 1 stairs in all)
    hold: float = 30.0            # s per stair
    sample_rate: float = 20.0     # Hz: converts the hold to samples

    def validate(self) -> Optional[str]:
        """Return why this staircase cannot run or be analysed, or None."""
        if not (math.isfinite(self.max_current) and self.max_current > 0.0):
            return f'the staircase needs max_current > 0 A, got {self.max_current!r}'
        if self.steps < 2:
            return f'staircase_steps must be >= 2 to locate a band, got {self.steps}'
        if self.hold_samples < 10:
            return (f'staircase_hold {self.hold:g} s is {self.hold_samples} samples at '
                    f'{self.sample_rate:g} Hz; a stair needs at least 10 to be analysed')
        return None

    @property
    def hold_samples(self) -> int:
        """Return the samples per stair."""
        return int(round(self.hold * self.sample_rate))

    def levels(self) -> np.ndarray:
        """Return the stair currents in order [A]: 0 .. max_current .. 0."""
        up = self.max_current * np.arange(self.steps + 1) / self.steps
        return np.concatenate([up, up[-2::-1]])

    def sequence(self) -> np.ndarray:
        """Return the current commands [A], one per sample."""
        reason = self.validate()
        if reason:
            raise StaircaseError(reason)
        return np.repeat(self.levels(), self.hold_samples)

    @property
    def samples(self) -> int:
        """Return the length of the staircase in samples."""
        return (2 * self.steps + 1) * self.hold_samples


@dataclass(frozen=True)
class Step:
    """One stair: its current, settled force and, if the force moved enough, its times."""

    current: float                 # A
    branch: str                    # 'heating' (going up) or 'cooling' (going down)
    force: float                   # N, settled (median of the hold's tail)
    change: float                  # N, settled force minus the previous stair's
    t63: float = math.nan          # s after the step, 63 % of the change (NaN: not timed)
    t95: float = math.nan          # s after the step, 95 % of the change
    settled: bool = True           # False: still drifting at the end of the hold


@dataclass(frozen=True)
class StaircaseFindings:
    """What the staircase found; every figure the design and the user need."""

    band: Tuple[float, float]                  # A: where dF/dI is significant (either branch)
    band_heating: Optional[Tuple[float, float]]
    band_cooling: Optional[Tuple[float, float]]
    settling_time: float                       # s: 63 % time, |change|-weighted median
    settling_time_95: float                    # s: 95 % time, |change|-weighted median
    settling_range: Tuple[float, float]        # s: fastest and slowest timed 63 % time
    force_span: float                          # N: largest minus smallest settled force
    force_at_rest: float                       # N: settled force of the first stair
    hysteresis: float                          # N: widest cooling-minus-heating gap
    hysteresis_at: float                       # A: current of that gap
    noise: float                               # N: noise of the settled tails (std)
    max_current: float                         # A: the top stair
    hold: float                                # s per stair
    steps: List[Step] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """Return a plain, JSON/YAML-ready dict (no numpy types, NaN as None)."""
        def plain(x):
            if isinstance(x, float):
                return None if math.isnan(x) else round(x, 6)
            if isinstance(x, (tuple, list)):
                return [plain(v) for v in x]
            return x
        out = {k: plain(getattr(self, k)) for k in (
            'band', 'band_heating', 'band_cooling', 'settling_time', 'settling_time_95',
            'settling_range', 'force_span', 'force_at_rest', 'hysteresis', 'hysteresis_at',
            'noise', 'max_current', 'hold')}
        out['steps'] = [{'current': plain(s.current), 'branch': s.branch,
                         'force': plain(s.force), 'change': plain(s.change),
                         't63': plain(s.t63), 't95': plain(s.t95), 'settled': s.settled}
                        for s in self.steps]
        out['notes'] = list(self.notes)
        return out


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    v, w = values[order], weights[order]
    cum = np.cumsum(w)
    return float(v[np.searchsorted(cum, 0.5 * cum[-1])])


def _smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average (window shrinks at the ends): no lag, averages the noise."""
    if window <= 1:
        return x
    half = window // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.clip(np.arange(len(x)) - half, 0, len(x))
    hi = np.clip(np.arange(len(x)) + half + 1, 0, len(x))
    return (c[hi] - c[lo]) / (hi - lo)


def _crossing(r: np.ndarray, level: float, sample_rate: float) -> float:
    """Time [s] after the step at which ``r`` first reaches ``level`` (linear in between)."""
    hit = np.flatnonzero(r >= level)
    if not len(hit):
        return math.nan
    k = int(hit[0])
    before = r[k - 1] if k > 0 else 0.0
    frac = (level - before) / (r[k] - before) if r[k] != before else 1.0
    return float(k + frac) / sample_rate   # forces[k] is (k + 1) periods after the step


def _band(currents: Sequence[float], forces: Sequence[float], slope: float, floor: float
          ) -> Optional[Tuple[float, float]]:
    """Lowest and highest current of the intervals with |dF/dI| >= slope and |dF| >= floor."""
    lo, hi = math.inf, -math.inf
    for k in range(len(currents) - 1):
        d_force = abs(forces[k + 1] - forces[k])
        if d_force >= max(slope * abs(currents[k + 1] - currents[k]), floor):
            a, b = sorted((currents[k], currents[k + 1]))
            lo, hi = min(lo, a), max(hi, b)
    return (float(lo), float(hi)) if lo <= hi else None


def _clean(forces: np.ndarray) -> np.ndarray:
    """Fill the few non-finite forces a sensor may give with the last good one; refuse many."""
    bad = ~np.isfinite(forces)
    if not bad.any():
        return forces
    if bad.mean() > 0.1:
        raise StaircaseError(f'{int(bad.sum())} of {len(forces)} staircase force samples are '
                             f'NaN/inf: the load cell is not reading')
    good = np.flatnonzero(~bad)
    last = np.maximum.accumulate(np.where(bad, 0, np.arange(len(forces))))
    last[:good[0]] = good[0]          # leading gap: the first good sample
    return forces[last]


def analyse_staircase(currents: Sequence[float], forces: Sequence[float],
                      sample_rate: float) -> StaircaseFindings:
    """
    Return the band, settling times and settled forces of a staircase run.

    ``currents`` and ``forces`` follow the module's convention; the stairs are
    the runs of equal current, the first one going up.  Raise StaircaseError
    when the series cannot be a staircase or the force did not move.
    """
    currents = np.asarray(currents, float)
    forces = np.asarray(forces, float)
    if currents.shape != forces.shape or currents.ndim != 1:
        raise StaircaseError(f'currents and forces must be 1-D of equal length, got '
                             f'{currents.shape} and {forces.shape}')
    if not sample_rate > 0.0:
        raise StaircaseError(f'sample_rate must be > 0 Hz, got {sample_rate!r}')
    if not np.all(np.isfinite(currents)):
        raise StaircaseError('the staircase currents contain NaN/inf')
    forces = _clean(forces)
    edges = np.flatnonzero(np.diff(currents) != 0.0) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(currents)]])
    if len(starts) < 3:
        raise StaircaseError(f'a staircase needs at least 3 stairs, got {len(starts)}')
    if np.min(ends - starts) < 10:
        raise StaircaseError(f'a stair has only {int(np.min(ends - starts))} samples; at '
                             f'least 10 are needed (longer staircase_hold)')
    levels = currents[starts]
    top = int(np.argmax(levels))
    if np.any(np.diff(levels[:top + 1]) <= 0) or np.any(np.diff(levels[top:]) >= 0):
        raise StaircaseError('the currents are not a staircase: they must rise stair by '
                             'stair to the top and then fall')
    settled, noise, jumps = [], [], []
    for s, e in zip(starts, ends):
        tail = forces[e - max(5, int(round(SETTLED_TAIL * (e - s)))):e]
        settled.append(float(np.median(tail)))
        t = np.arange(len(tail))
        noise.append(float(np.std(tail - np.polyval(np.polyfit(t, tail, 1), t))))
        jumps.append(np.abs(np.diff(tail)))
    settled = np.array(settled)
    sigma = float(np.median(noise))
    # the sensor's resolution: the smallest change between settled samples
    jumps = np.concatenate(jumps)
    jumps = jumps[jumps > 0.0]
    quantum = float(jumps.min()) if len(jumps) else 0.0
    floor = max(6.0 * sigma, 2.0 * quantum)
    span = float(settled.max() - settled.min())
    i_range = float(levels.max() - levels.min())
    if span <= max(10.0 * sigma, 3.0 * quantum, 1e-9 * max(1.0, abs(float(settled.max())))):
        raise StaircaseError(
            f'the force did not move during the staircase: settled forces span {span:.3g} N '
            f'over {levels.min():g}-{levels.max():g} A (noise {sigma:.2g} N); check the wire, '
            f'the load cell and max_current')
    notes: List[str] = []
    window = max(1, int(round(SMOOTHING * sample_rate)) | 1)
    steps: List[Step] = []
    for j, (s, e) in enumerate(zip(starts, ends)):
        branch = 'heating' if j <= top else 'cooling'
        previous = settled[j - 1] if j else float(forces[0])
        change = float(settled[j] - previous)
        seg = forces[s:e]
        n10 = max(3, (e - s) // 10)
        drift = abs(float(np.median(seg[-n10:]) - np.median(seg[-2 * n10:-n10])))
        ok = drift <= max(DRIFT * span, 4.0 * sigma, 1.5 * quantum)
        t63 = t95 = math.nan
        if j and abs(change) >= max(TIMED_STEP * span, floor):
            # wide enough that the noise is ~1 % of the step: a centred average
            # shifts an exponential's crossings by only tau * ln(sinh(x) / x), x = w / 2 tau
            need = (sigma / (SMOOTHED_NOISE * abs(change))) ** 2
            w = min(max(window, int(math.ceil(need)) | 1), max(1, (e - s) // 4) | 1)
            r = (_smooth(seg, w) - previous) / change
            t63 = _crossing(r, 0.632, sample_rate)
            t95 = _crossing(r, 0.95, sample_rate)
        steps.append(Step(float(levels[j]), branch, float(settled[j]), change, t63, t95, ok))
        if not ok:
            notes.append(f'stair {levels[j]:.3f} A ({branch}) still moved {drift:.3g} N at the '
                         f'end of its hold: its settling time is a lower bound (raise '
                         f'staircase_hold)')
    slope = BAND_SLOPE * span / i_range
    band_up = _band(levels[:top + 1], settled[:top + 1], slope, floor)
    band_down = _band(levels[top:], settled[top:], slope, floor)
    bands = [b for b in (band_up, band_down) if b is not None]
    if not bands:
        raise StaircaseError(f'no stair moves the force by {floor:.3g} N and a slope of '
                             f'{slope:.3g} N/A or more (span {span:.3g} N): the wire barely '
                             f'responds')
    band = (min(b[0] for b in bands), max(b[1] for b in bands))
    timed = [s for s in steps if not math.isnan(s.t63)]
    if not timed:
        raise StaircaseError('no step moved the force enough to time its settling')
    w = np.array([abs(s.change) for s in timed])
    t63 = np.array([s.t63 for s in timed])
    t95 = np.array([s.t95 for s in timed])
    ok95 = ~np.isnan(t95)
    gap, at = _hysteresis(levels, settled, top)
    return StaircaseFindings(
        band=band, band_heating=band_up, band_cooling=band_down,
        settling_time=_weighted_median(t63, w),
        settling_time_95=_weighted_median(t95[ok95], w[ok95]) if ok95.any() else math.nan,
        settling_range=(float(t63.min()), float(t63.max())), force_span=span,
        force_at_rest=float(settled[0]), hysteresis=gap, hysteresis_at=at, noise=sigma,
        max_current=float(levels.max()), hold=float(np.median(ends - starts)) / sample_rate,
        steps=steps, notes=notes)


def _hysteresis(levels: np.ndarray, settled: np.ndarray, top: int) -> Tuple[float, float]:
    """Widest cooling-minus-heating settled force at a current both branches visited."""
    up = dict(zip(levels[:top + 1].tolist(), settled[:top + 1].tolist()))
    best = (0.0, float(levels[top]))
    for i, f in zip(levels[top + 1:].tolist(), settled[top + 1:].tolist()):
        if i in up and abs(f - up[i]) > abs(best[0]):
            best = (float(f - up[i]), float(i))
    return best


def format_findings(f: StaircaseFindings) -> str:
    """Return what the staircase found, as the lines ``excite`` prints."""
    def rng(b: Optional[Tuple[float, float]]) -> str:
        return 'none' if b is None else f'{b[0]:.3f}-{b[1]:.3f} A'
    up = {s.current: s.force for s in f.steps if s.branch == 'heating'}
    down = {s.current: s.force for s in f.steps if s.branch == 'cooling'}
    down[f.max_current] = up.get(f.max_current, math.nan)
    lines = [f'staircase: {len(f.steps)} stairs of {f.hold:g} s over 0-{f.max_current:g} A',
             '  current [A]  heating [N]  cooling [N]']
    for i in sorted(up):
        lines.append(f'  {i:9.3f}  {up[i]:11.3f}  {down.get(i, math.nan):11.3f}')
    lines += [
        f'force moves in {rng(f.band)} (heating {rng(f.band_heating)}, cooling '
        f'{rng(f.band_cooling)}); span {f.force_span:.3f} N from {f.force_at_rest:.3f} N at '
        f'rest; hysteresis up to {f.hysteresis:.3f} N at {f.hysteresis_at:.3f} A',
        f'settling: 63 % time {f.settling_time:.2f} s (steps {f.settling_range[0]:.2f}-'
        f'{f.settling_range[1]:.2f} s), 95 % time {f.settling_time_95:.2f} s; noise '
        f'{f.noise:.3g} N']
    lines += [f'note: {n}' for n in f.notes]
    return '\n'.join(lines)
