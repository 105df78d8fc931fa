"""
Identify the hysteresis model (``sma_control.core.hysteresis``) from force and current.

The force is linear in the operator's weights once the thermal state is
known, and the thermal state depends only on the current and tau.  So:

1. For a trial tau, the thermal state theta is computed from the current
   alone (from rest at 0 A), the grid spans the theta the data reach, and
   the relay fractions of every sample are the regressors.  Non-negative
   least squares on them (w0 free) gives the weights; the residual is the
   *simulation* error (no measured force is fed back).
2. tau minimises that error: a log-spaced scan, then a bounded Brent search
   around the best point of the scan.
3. The grid size (``intervals``) is a parameter, or chosen by the data: each
   candidate is fitted on the first 75 % and scored on the last 25 %; the
   smallest within ``GRID_TOLERANCE`` of the best R_T^2 wins, and tau is
   refined at that size.

Scale.  The regressors are never stored: chunks of samples add to the
normal equations Z^T Z of Z = [1, relay fractions, ramps, force] (a few
hundred squared), and NNLS runs on a Cholesky factor of the centred normal
matrix.  Above ``max_fit_samples`` the fit runs on every D-th sample of the
full-rate thermal state (memory followed on that grid), which the result
says (``decimation``); the written model runs at the full rate.
"""
import math
from dataclasses import dataclass, field
from typing import Iterator, List, Optional, Tuple

import numpy as np
from scipy.linalg import cho_factor, solve_triangular
from scipy.optimize import minimize_scalar, nnls

from sma_control.core.hysteresis import (HysteresisModel, MAX_INTERVALS,
                                         cell_count, first_order, heating_power,
                                         ramp_fractions, relay_fractions, reversal_tolerance,
                                         walk)
from sma_control.ident.data import DataError
from sma_control.ident.sriv import rt2

#: grid sizes tried when ``intervals`` is 0
CANDIDATE_INTERVALS = (8, 12, 16, 20, 24)
#: grid size during the tau scan (tau hardly depends on it; a small grid is fast)
SCAN_INTERVALS = 8
#: a larger grid must beat a smaller one by this much held-out R_T^2 to be chosen
GRID_TOLERANCE = 0.002
#: share of the data the grid size is chosen on (the rest scores it)
GRID_FIT_SHARE = 0.75
SCAN_POINTS = 9
#: after the grid is chosen, tau is refined within a factor REFINE_SPAN of the scan's
REFINE_SPAN = 1.3
REFINE_POINTS = 3
#: a first force sample more than this share of the force range above the rest force is noted
REST_TOLERANCE = 0.05
CHUNK = 20_000
RIDGE = 1e-9


@dataclass(frozen=True)
class HysteresisOptions:
    """How to fit; the defaults choose everything from the data."""

    intervals: int = 0                  # grid intervals n; 0: chosen by held-out error
    max_fit_samples: int = 100_000      # decimate above this many samples
    tau_min: float = 0.0                # s; 0: two sample periods
    tau_max: float = 0.0                # s; 0: a third of the record, at most 1000 s

    def validate(self) -> Optional[str]:
        """Return why these options are unusable, or None."""
        if self.intervals != 0 and not 2 <= self.intervals <= MAX_INTERVALS:
            return f'hysteresis intervals must be 0 (auto) or 2..{MAX_INTERVALS}, got ' \
                   f'{self.intervals}'
        if self.max_fit_samples < 1000:
            return 'max_fit_samples must be >= 1000'
        if self.tau_min < 0.0 or self.tau_max < 0.0:
            return 'tau_min and tau_max must be >= 0 s (0: automatic)'
        if self.tau_max and self.tau_min and self.tau_max <= self.tau_min:
            return f'tau_max {self.tau_max:g} s must exceed tau_min {self.tau_min:g} s'
        return None


@dataclass(frozen=True)
class NormalEquations:
    """Z^T Z of Z = [1, regressors, y] over some samples: enough to fit and score."""

    gram: np.ndarray

    @property
    def samples(self) -> int:
        """Return the number of samples summed."""
        return int(round(self.gram[0, 0]))

    def solve(self) -> Tuple[float, np.ndarray]:
        """Return (w0, weights >= 0) minimising the squared error, w0 free."""
        g = self.gram
        n = g[0, 0]
        s, sy = g[0, 1:-1], g[0, -1]
        centred = g[1:-1, 1:-1] - np.outer(s, s) / n
        rhs = g[1:-1, -1] - s * sy / n
        diag = np.diag(centred)
        scale = float(np.mean(diag)) if np.any(diag > 0.0) else 1.0
        centred = centred + np.eye(len(s)) * (RIDGE * scale + 1e-300)
        try:
            factor, _ = cho_factor(centred, lower=True, check_finite=False)
            lower = np.tril(factor)
            d = solve_triangular(lower, rhs, lower=True, check_finite=False)
            w, _ = nnls(lower.T, d, maxiter=50 * len(s))
        except (np.linalg.LinAlgError, RuntimeError, ValueError) as exc:
            raise DataError(f'hysteresis fit: the least-squares problem failed ({exc}); '
                            f'are force and current finite and varying?') from exc
        return float((sy - s @ w) / n), w

    def squared_error(self, w0: float, weights: np.ndarray) -> float:
        """Return the sum of squared errors of w0 + regressors . weights."""
        v = np.concatenate([[w0], weights, [-1.0]])
        return max(float(v @ self.gram @ v), 0.0)

    def rt2(self, w0: float, weights: np.ndarray) -> float:
        """Return R_T^2 = 1 - var(error)/var(y) (the error's mean removed, as rt2 does)."""
        g = self.gram
        n = g[0, 0]
        v = np.concatenate([[w0], weights, [-1.0]])
        mean_err = float(g[0] @ v) / n
        var_err = self.squared_error(w0, weights) / n - mean_err ** 2
        var_y = g[-1, -1] / n - (g[0, -1] / n) ** 2
        return 1.0 - var_err / var_y if var_y > 0.0 else math.nan


@dataclass(frozen=True)
class TrialFit:
    """One fit at a given tau and grid."""

    tau: float
    thresholds: Tuple[float, ...]
    w0: float
    weights: np.ndarray          # cells then ramps
    fit: NormalEquations
    test: Optional[NormalEquations]

    @property
    def rt2_fit(self) -> float:
        """Return R_T^2 on the samples fitted."""
        return self.fit.rt2(self.w0, self.weights)

    @property
    def rt2_test(self) -> float:
        """Return R_T^2 on the held-out samples (NaN without)."""
        return self.test.rt2(self.w0, self.weights) if self.test is not None else math.nan


@dataclass
class HysteresisFit:
    """The identified model and how it was found."""

    model: HysteresisModel
    simulated: np.ndarray            # N, the model simulated on the data from rest
    rt2: float                       # simulation R_T^2 on all samples
    decimation: int                  # fit on every decimation-th sample
    tau_scan: List[Tuple[float, float]]          # (tau [s], R_T^2 on the fitted samples)
    grid_scan: List[Tuple[int, float]]           # (intervals, held-out R_T^2)
    notes: List[str] = field(default_factory=list)


class Problem:
    """The data and the fixed choices (scaling, decimation) shared by every trial fit."""

    def __init__(self, force: np.ndarray, current: np.ndarray, period: float,
                 options: HysteresisOptions) -> None:
        self.force = np.asarray(force, float)
        self.current = np.asarray(current, float)
        self.period = float(period)
        self.options = options
        scale = float(np.max(self.current))
        if not scale > 0.0:
            raise DataError('the current never rises above 0 A: nothing heats the wire')
        self.current_scale = scale
        self.power = heating_power(self.current, 0.0, scale)
        n = len(self.force)
        self.decimation = max(1, int(math.ceil(n / options.max_fit_samples)))
        self.index = np.arange(0, n, self.decimation)
        duration = n * self.period
        self.tau_min = options.tau_min or 2.0 * self.period
        self.tau_max = options.tau_max or min(duration / 3.0, 1000.0)
        if not self.tau_max > self.tau_min:
            raise DataError(f'the record ({duration:.3g} s) is too short to find a thermal '
                            f'time constant above {self.tau_min:.3g} s')

    def grid(self, intervals: int, split: Optional[int] = None) -> np.ndarray:
        """
        Return evenly spaced thresholds over the heating power the fitted samples reach.

        theta is a running average of p from 0, so it stays inside [0, max p]
        whatever tau: a grid that does not move with tau keeps the search's
        error a smooth function of it.
        """
        end = len(self.power) if split is None else split
        hi = float(np.max(self.power[:end]))
        return np.linspace(0.0, hi if hi > 0.0 else 1.0, intervals + 1)

    def theta(self, tau: float) -> np.ndarray:
        """Return the thermal state (model units) for time constant ``tau`` [s], from rest."""
        out = np.empty(len(self.power))
        out[0] = 0.0
        out[1:] = first_order(self.power[:-1], math.exp(-self.period / tau), 0.0)
        return out

    def trial(self, tau: float, intervals: int,
              split: Optional[int] = None) -> TrialFit:
        """Fit the weights at ``tau`` [s] on a grid of ``intervals``; score samples >= split."""
        theta = self.theta(tau)
        q = self.grid(intervals, split)
        lo, hi = q[0], q[-1]
        sub = self.index
        x = np.clip(theta[sub], lo, hi)
        y = self.force[sub]
        cut = len(sub) if split is None else int(np.searchsorted(sub, split))
        fit, test = normal_equations(q, x, y, cut)
        w0, w = fit.solve()
        return TrialFit(float(tau), tuple(float(v) for v in q), w0, w, fit,
                        test if split is not None else None)

    def model(self, trial: TrialFit) -> HysteresisModel:
        """Return the controller model of a trial fit (full-rate sample time)."""
        n = len(trial.thresholds) - 1
        cells = cell_count(n)
        return HysteresisModel(
            thresholds=trial.thresholds, weights=tuple(trial.weights[:cells]),
            reversible_weights=tuple(trial.weights[cells:]), force_offset=trial.w0,
            tau=trial.tau, sample_time=self.period, current_offset=0.0,
            current_scale=self.current_scale)


class _VectorMemory:
    """A HysteresisState whose values are relay-fraction vectors (``walk``'s contract)."""

    def __init__(self, q: np.ndarray, x0: float) -> None:
        self.q = q
        cells = cell_count(len(q) - 1)
        self.points: List[float] = [float(q[0])]
        self.values: List[np.ndarray] = [np.zeros(cells)]
        self.x = float(x0)
        self.h = relay_fractions(q, x0, q[0])[0]

    def point_value(self, base: np.ndarray, rising: bool, ref: float, x: float) -> np.ndarray:
        """Return the fractions at one point of a branch."""
        if rising:
            return base + relay_fractions(self.q, x, ref)[0]
        return base - relay_fractions(self.q, ref, x)[0]


def regressor_chunks(q: np.ndarray, x: np.ndarray, chunk: int = CHUNK,
                     lead: int = 0, trail: int = 0) -> Iterator[np.ndarray]:
    """
    Yield the rows [relay fractions, ramps] of successive chunks of samples.

    x[0] is the first sample (the wire from rest: every relay below it
    switched on while heating from q_0); the memory is carried from chunk to
    chunk, so only one chunk of rows exists at a time.  ``lead`` and
    ``trail`` leave that many free columns before and after the regressors.
    """
    mem = _VectorMemory(q, float(x[0]))
    tolerance = reversal_tolerance(q)
    cells = cell_count(len(q) - 1)
    width = lead + cells + len(q) - 1 + trail
    for start in range(0, len(x), chunk):
        seg = x[start:start + chunk]
        out = np.empty((len(seg), width))
        rows = out[:, lead:lead + cells]
        offset = 0
        if start == 0:
            rows[0] = mem.h
            offset = 1
        body = seg[offset:]
        pieces, body = walk(body, mem, mem.point_value, tolerance)
        for piece in pieces:
            part = body[piece.start:piece.stop]
            k0, k1 = offset + piece.start, offset + piece.stop
            if piece.rising:
                rows[k0:k1] = relay_fractions(q, part, piece.ref)
                rows[k0:k1] += piece.base
            else:
                rows[k0:k1] = relay_fractions(q, piece.ref, part)
                np.subtract(piece.base, rows[k0:k1], out=rows[k0:k1])
        registered = np.concatenate([seg[:offset], body])
        out[:, lead + cells:width - trail] = ramp_fractions(q, registered)
        yield out


def normal_equations(q: np.ndarray, x: np.ndarray, y: np.ndarray,
                     split: int) -> Tuple[NormalEquations, NormalEquations]:
    """Return the normal equations of samples [0, split) and [split, end)."""
    k = cell_count(len(q) - 1) + len(q) - 1
    grams = [np.zeros((k + 2, k + 2)), np.zeros((k + 2, k + 2))]
    start = 0
    for z in regressor_chunks(q, x, lead=1, trail=1):
        stop = start + len(z)
        z[:, 0] = 1.0
        z[:, -1] = y[start:stop]
        cut = min(max(split - start, 0), len(z))
        if cut:
            grams[0] += z[:cut].T @ z[:cut]
        if cut < len(z):
            grams[1] += z[cut:].T @ z[cut:]
        start = stop
    return NormalEquations(grams[0]), NormalEquations(grams[1])


def _search_tau(problem: Problem, intervals: int, lo: float, hi: float, points: int,
                scan: List[Tuple[float, float]]) -> Tuple[float, TrialFit]:
    """Minimise the fit error over log tau in [lo, hi]: scan, then Brent near the best."""
    cache = {}

    def error(log_tau: float) -> float:
        if log_tau not in cache:
            trial = problem.trial(math.exp(log_tau), intervals)
            cache[log_tau] = trial
            scan.append((math.exp(log_tau), trial.rt2_fit))
        t = cache[log_tau]
        return t.fit.squared_error(t.w0, t.weights)

    grid = np.linspace(math.log(lo), math.log(hi), points)
    errors = [error(float(g)) for g in grid]
    best = int(np.argmin(errors))
    a = float(grid[max(best - 1, 0)])
    b = float(grid[min(best + 1, points - 1)])
    if b > a:
        res = minimize_scalar(error, bounds=(a, b), method='bounded',
                              options={'xatol': 0.03})
        candidates = [res.x, float(grid[best])]
    else:
        candidates = [float(grid[best])]
    chosen = min(candidates, key=error)
    return math.exp(chosen), cache[chosen]


def fit_hysteresis(force: np.ndarray, current: np.ndarray, period: float,
                   options: HysteresisOptions = HysteresisOptions(),
                   start: Optional[HysteresisModel] = None) -> HysteresisFit:
    """
    Identify the hysteresis model; raise DataError when the data or options cannot.

    ``start``: a model fitted on part of the same record (the held-out
    validation's): its grid size is kept and tau is only refined near its
    own, so the model written after validation is the validated design.
    """
    reason = options.validate()
    if reason:
        raise DataError(reason)
    problem = Problem(force, current, period, options)
    notes = []
    n = len(problem.force)
    if problem.decimation > 1:
        notes.append(f'hysteresis fit on every {problem.decimation}th of {n} samples '
                     f'({len(problem.index)} samples; thermal state at the full rate)')
    rest = float(np.percentile(problem.force, 1.0))
    span = float(np.ptp(problem.force))
    if problem.force[0] - rest > REST_TOLERANCE * span:
        notes.append(f'the first force sample ({problem.force[0]:.4g} N) is well above the '
                     f'rest force ({rest:.4g} N): the wire was not at rest at the start, which '
                     f'the hysteresis model assumes (its first seconds are misfit)')
    tau_scan: List[Tuple[float, float]] = []
    grid_scan: List[Tuple[int, float]] = []
    if start is not None:
        intervals = start.intervals
        lo = max(start.tau / REFINE_SPAN, problem.tau_min)
        hi = min(start.tau * REFINE_SPAN, problem.tau_max)
        tau, best = _search_tau(problem, intervals, lo, hi, REFINE_POINTS, tau_scan)
    else:
        scan_n = options.intervals or SCAN_INTERVALS
        tau, best = _search_tau(problem, scan_n, problem.tau_min, problem.tau_max,
                                SCAN_POINTS, tau_scan)
        intervals = options.intervals or _choose_grid(problem, tau, grid_scan)
        if intervals != scan_n:
            tau, best = _search_tau(problem, intervals, max(tau / REFINE_SPAN, problem.tau_min),
                                    min(tau * REFINE_SPAN, problem.tau_max), REFINE_POINTS,
                                    tau_scan)
    if tau <= problem.tau_min * 1.01 or tau >= problem.tau_max * 0.99:
        notes.append(f'the thermal time constant {tau:.4g} s is at the edge of the range '
                     f'searched ({problem.tau_min:.4g}..{problem.tau_max:.4g} s): the data do '
                     f'not pin it down')
    model = problem.model(best)
    simulated = model.simulate(problem.current)
    return HysteresisFit(model=model, simulated=simulated, rt2=rt2(problem.force, simulated),
                         decimation=problem.decimation, tau_scan=sorted(tau_scan),
                         grid_scan=grid_scan, notes=notes)


def _choose_grid(problem: Problem, tau: float, grid_scan: List[Tuple[int, float]]) -> int:
    """Return the smallest candidate grid within GRID_TOLERANCE of the best held-out R_T^2."""
    split = int(GRID_FIT_SHARE * len(problem.force))
    for cand in CANDIDATE_INTERVALS:
        grid_scan.append((cand, problem.trial(tau, cand, split).rt2_test))
    finite = [s for _, s in grid_scan if math.isfinite(s)]
    if not finite:
        return SCAN_INTERVALS
    return next(c for c, s in grid_scan if math.isfinite(s) and s >= max(finite) - GRID_TOLERANCE)
