"""
State-dependent parameter (SDP) estimation of the paper's TVP model, eq. (8).

    y[k] = -a1(chi[k]) y[k-1] + b1 u[k-1] + e[k],   chi[k] = sqrt(max(y[k-1], 0))

Non-parametric stage: a1 is a random walk *along the sorted state*, so a
Kalman filter and fixed-interval smoother run over the samples sorted by chi
estimate a1 as a smooth function of chi; the noise variance ratio (NVR) is
chosen by maximising the concentrated likelihood of the one-step prediction
errors.  b1 (constant) and a1(chi) are estimated in turn (back-fitting) on each
other's partial residual until R^2 settles.

Large data sets: the filter works on blocks of consecutive sorted samples
(``max_points`` blocks of equal count) through their sufficient statistics, so
a block's likelihood and update are exact for a1 constant inside the block.
With no more samples than ``max_points`` every block is one sample and the
method is the plain per-sample SDP.

Parametric stage: a1(chi) = c0 + c1 chi (+ ...) by weighted least squares on
the SDP estimates (weights 1/se^2), then b1 re-estimated with that shape.

The fits work in model units and return the core's ``TvpModel`` in the units
of the model they start from.
"""
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
from scipy.optimize import minimize_scalar

from sma_control.core.model import TvpModel

#: blocks of sorted samples the Kalman filter runs over at most
DEFAULT_MAX_POINTS = 4096
LOG10_NVR_RANGE = (-10.0, 2.0)


@dataclass(frozen=True)
class SdpResult:
    """Non-parametric a1(chi): estimates at the sorted state, and b1."""

    chi: np.ndarray          # state of each point (block mean when binned), ascending
    a1: np.ndarray           # smoothed a1 at chi
    se: np.ndarray           # its standard error
    counts: np.ndarray       # samples in each point
    a1_time: np.ndarray      # a1 for each regression sample k = 1..N-1, time order
    b1: float
    nvr: float
    sigma2: float
    r2: float                # one-step R^2 of the non-parametric model
    iterations: int
    converged: bool

    @property
    def binned(self) -> bool:
        """Return True when points are blocks of several samples."""
        return bool(np.any(self.counts > 1))


@dataclass(frozen=True)
class PolynomialFit:
    """Weighted least squares a1(chi) = sum c_i chi^i on the SDP estimates."""

    coefficients: Tuple[float, ...]
    std_errors: Tuple[float, ...]


class _Blocks:
    """Sufficient statistics of consecutive sorted samples for r = h*a1 + e."""

    def __init__(self, chi: np.ndarray, max_points: int) -> None:
        self.order = np.argsort(chi, kind='stable')
        n = len(chi)
        count = max(1, math.ceil(n / max_points))
        self.starts = np.arange(0, n, count)
        self.counts = np.diff(np.append(self.starts, n))
        self.label = np.empty(n, dtype=np.int64)
        self.label[self.order] = np.repeat(np.arange(len(self.starts)), self.counts)
        self.chi = np.add.reduceat(chi[self.order], self.starts) / self.counts

    def stats(self, h: np.ndarray, r: np.ndarray) -> Tuple[List[float], ...]:
        hs, rs = h[self.order], r[self.order]
        return (np.add.reduceat(hs * hs, self.starts).tolist(),
                np.add.reduceat(hs * rs, self.starts).tolist(),
                np.add.reduceat(rs * rs, self.starts).tolist())


def _filter(stats, nvr: float, a0: float, p0: float):
    """Kalman filter over the blocks (P normalised by sigma^2); return its pieces."""
    shh, shr, srr = stats
    a_f, p_f = [0.0] * len(shh), [0.0] * len(shh)
    quad = 0.0
    logdet = 0.0
    a, p = a0, p0
    log = math.log
    for j in range(len(shh)):
        if j:
            p = p + nvr
        hh, hr = shh[j], shr[j]
        hv = hr - a * hh
        s = 1.0 + p * hh
        quad += srr[j] - 2.0 * a * hr + a * a * hh - p * hv * hv / s
        logdet += log(s)
        p = p / s
        a = a + p * hv
        a_f[j], p_f[j] = a, p
    return a_f, p_f, quad, logdet


def _neg_loglik(stats, nvr: float, a0: float, p0: float, n: int) -> float:
    _, _, quad, logdet = _filter(stats, nvr, a0, p0)
    sigma2 = max(quad / n, 1e-300)
    return 0.5 * (logdet + n * math.log(sigma2))


def _smooth(a_f: List[float], p_f: List[float], nvr: float):
    """Fixed-interval (RTS) smoother for a random walk."""
    a_s, p_s = list(a_f), list(p_f)
    for j in range(len(a_f) - 2, -1, -1):
        p_pred = p_f[j] + nvr
        gain = p_f[j] / p_pred
        a_s[j] = a_f[j] + gain * (a_s[j + 1] - a_f[j])
        p_s[j] = p_f[j] + gain * gain * (p_s[j + 1] - p_pred)
    return np.asarray(a_s), np.asarray(p_s)


def _best_nvr(stats, a0: float, p0: float, n: int,
              around: Optional[float] = None) -> float:
    """Maximum-likelihood NVR: coarse grid in log10, then a bounded Brent search."""
    lo, hi = LOG10_NVR_RANGE
    if around is not None:
        lo, hi = max(lo, around - 1.5), min(hi, around + 1.5)
    grid = np.linspace(lo, hi, 7 if around is not None else 13)
    costs = [_neg_loglik(stats, 10.0 ** g, a0, p0, n) for g in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(lambda g: _neg_loglik(stats, 10.0 ** g, a0, p0, n),
                          bounds=(a, b), method='bounded', options={'xatol': 0.02})
    return float(res.x) if res.fun <= costs[i] else float(grid[i])


def sdp_a1(y: np.ndarray, u: np.ndarray, max_points: int = DEFAULT_MAX_POINTS,
           tol: float = 1e-3, max_iterations: int = 20) -> SdpResult:
    """
    Estimate a1(chi) non-parametrically and b1 by back-fitting (see the module doc).

    Plain back-fitting converges slowly here because -y[k-1] and u[k-1] are
    strongly correlated (tens of sweeps); a back-fitting sweep is a map
    b1 -> g(b1), so its fixed point is found by secant steps on g(b1) - b1,
    which needs a handful of sweeps.  It stops when b1 moves by less than
    1e-6 of itself and R^2 by less than ``tol``.
    """
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    target, prev, inp = y[1:], y[:-1], u[:-1]
    chi = np.sqrt(np.maximum(prev, 0.0))
    h = -prev
    n = len(target)
    blocks = _Blocks(chi, max_points)
    a1_c, b1 = np.linalg.lstsq(np.column_stack([h, inp]), target, rcond=None)[0]
    p0 = 1e4 / max(float(np.mean(h * h)), 1e-12)
    var_y = float(np.var(target))
    uu = float(np.dot(inp, inp))
    state = {'log_nvr': None}

    def sweep(b: float):
        """One back-fitting sweep: a1(chi) on the partial residual, then b1 on its own."""
        stats = blocks.stats(h, target - b * inp)
        state['log_nvr'] = _best_nvr(stats, float(a1_c), p0, n, around=state['log_nvr'])
        nvr = 10.0 ** state['log_nvr']
        a_f, p_f, quad, _ = _filter(stats, nvr, float(a1_c), p0)
        a_s, p_s = _smooth(a_f, p_f, nvr)
        a1_time = a_s[blocks.label]
        b_new = float(np.dot(inp, target + a1_time * prev) / uu)
        resid = target + a1_time * prev - b_new * inp
        r2 = 1.0 - float(np.var(resid)) / var_y
        return b_new, (a_s, p_s, a1_time, nvr, quad / n, r2)

    b_old, b1 = float(b1), None
    b1, out = sweep(b_old)
    g_old = b1
    r2_old = out[-1]
    converged = False
    iterations = 1
    while iterations < max_iterations:
        # secant on f(b) = g(b) - b through (b_old, g_old - b_old) and (b1, g(b1) - b1)
        g_new, out_new = sweep(b1)
        iterations += 1
        f_old, f_new = g_old - b_old, g_new - b1
        if f_new != f_old:
            b_next = b1 - f_new * (b1 - b_old) / (f_new - f_old)
        else:
            b_next = g_new
        step = abs(g_new - b1)
        b_old, g_old = b1, g_new
        b1, out = b_next, out_new
        if step <= 1e-6 * max(abs(b1), 1e-300) and abs(out[-1] - r2_old) < tol:
            b1 = g_new
            converged = True
            break
        r2_old = out[-1]
    a_s, p_s, a1_time, nvr, sigma2, r2 = out
    if not converged:
        b1 = g_old
    return SdpResult(chi=blocks.chi, a1=a_s, se=np.sqrt(np.maximum(p_s, 0.0) * sigma2),
                     counts=blocks.counts, a1_time=a1_time, b1=float(b1), nvr=nvr,
                     sigma2=float(sigma2), r2=r2, iterations=iterations,
                     converged=converged)


def fit_polynomial(sdp: SdpResult, order: int = 1) -> PolynomialFit:
    """Weighted least squares of a1(chi) = sum_{i<=order} c_i chi^i on the SDP estimates."""
    if order < 0:
        raise ValueError('a1 polynomial order must be >= 0')
    w = 1.0 / np.maximum(sdp.se, 1e-12 * max(float(np.max(sdp.se)), 1e-300)) ** 2
    basis = np.vander(sdp.chi, order + 1, increasing=True)
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(basis * sw[:, None], sdp.a1 * sw, rcond=None)
    info = (basis * w[:, None]).T @ basis
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        cov = np.full_like(info, np.nan)
    return PolynomialFit(tuple(float(c) for c in coef),
                         tuple(float(s) for s in np.sqrt(np.abs(np.diag(cov)))))


def refit_b1(y: np.ndarray, u: np.ndarray, shape: TvpModel) -> TvpModel:
    """Re-estimate b1 by least squares with the a1(chi) shape of ``shape`` held fixed."""
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    prev, inp = y[:-1], u[:-1]
    partial = y[1:] + shape.a1_of_y(prev) * prev
    b1 = float(np.dot(inp, partial) / np.dot(inp, inp))
    return shape.with_coefficients(b1, shape.a1)


def _shape_regressors(y: np.ndarray, u: np.ndarray, order: int) -> np.ndarray:
    prev = y[:-1]
    chi = np.sqrt(np.maximum(prev, 0.0))
    cols = [-prev * chi ** i for i in range(order + 1)] + [u[:-1]]
    return np.column_stack(cols)


def refine(y: np.ndarray, u: np.ndarray, start: TvpModel,
           iterations: int = 1) -> Tuple[TvpModel, np.ndarray]:
    """
    Re-estimate c_i and b1 of the fixed-shape model by instrumental variables (units kept).

    The model is linear in its parameters; least squares on it would be biased
    by noise on the measured output (as ARX is), so the instruments are built
    from the model's own simulated output, as SRIV does for the linear model.
    Returns the model and its simulation (from y[0]); if an update makes the
    simulation diverge, the previous model is kept.  Each iteration costs a
    simulation (a Python loop), so the default is one step from the SDP shape.
    """
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    order = len(start.a1) - 1
    reg = _shape_regressors(y, u, order)
    model = start
    x_hat = model.simulate_output(u, y0=float(y[0]))
    for _ in range(iterations):
        if not np.all(np.isfinite(x_hat)):
            break
        inst = _shape_regressors(x_hat, u, order)
        try:
            theta = np.linalg.solve(inst.T @ reg, inst.T @ y[1:])
        except np.linalg.LinAlgError:
            break
        candidate = start.with_coefficients(float(theta[-1]),
                                            tuple(float(c) for c in theta[:-1]))
        sim = candidate.simulate_output(u, y0=float(y[0]))
        if not np.all(np.isfinite(sim)) and np.all(np.isfinite(x_hat)):
            break
        model, x_hat = candidate, sim
    return model, x_hat
