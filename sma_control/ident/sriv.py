"""
Linear transfer functions estimated by the simplified refined instrumental variable method.

Model with structure {n, m, delta} (CAPTAIN's [na nb nd]: m counts numerator
parameters)::

    y[k] = B(z^-1)/A(z^-1) u[k - delta] + xi[k]
    A = 1 + a1 z^-1 + ... + an z^-n,   B = b0 + b1 z^-1 + ... + b(m-1) z^-(m-1)

Least squares on the ARX regression is biased when the noise is on the output;
SRIV prefilters by 1/A and uses the noise-free auxiliary model output as
instrument, which removes that bias (with white output noise it equals the
output-error estimate).  Everything is vectorised with ``scipy.signal.lfilter``
and lagged dot products, so one estimate on 4047 samples takes about a
millisecond.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from scipy.signal import lfilter


@dataclass(frozen=True, order=True)
class Structure:
    """A transfer-function structure {n, m, delta}."""

    n: int
    m: int
    delay: int

    def __post_init__(self) -> None:
        if self.n < 1 or self.m < 1 or self.delay < 0:
            raise ValueError(f'structure {self} needs n >= 1, m >= 1, delta >= 0')

    @property
    def n_params(self) -> int:
        """Return the number of estimated parameters, n + m."""
        return self.n + self.m

    @property
    def first_sample(self) -> int:
        """Index of the first sample whose regressor is complete."""
        return max(self.n, self.delay + self.m - 1)

    def __str__(self) -> str:
        return f'{{{self.n},{self.m},{self.delay}}}'


@dataclass(frozen=True)
class TransferFunction:
    """A = [1, a1..an], B = [b0..b(m-1)] applied to u[k - delay]."""

    a: Tuple[float, ...]
    b: Tuple[float, ...]
    delay: int

    def numerator(self) -> np.ndarray:
        """Return the delayed numerator polynomial in z^-1 (for lfilter)."""
        return np.concatenate([np.zeros(self.delay), np.asarray(self.b, float)])

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Return the noise-free output B/A u[k - delay], from rest."""
        return lfilter(self.numerator(), np.asarray(self.a, float), np.asarray(u, float))

    def is_stable(self) -> bool:
        """Return True if every pole is strictly inside the unit circle."""
        return bool(np.all(np.abs(np.roots(self.a)) < 1.0)) if len(self.a) > 1 else True

    def steady_state_gain(self) -> float:
        """Return B(1)/A(1)."""
        return float(np.sum(self.b) / np.sum(self.a))


@dataclass(frozen=True)
class SrivResult:
    """One estimate with the statistics the structure search ranks by."""

    structure: Structure
    model: TransferFunction
    theta: np.ndarray          # [a1..an, b0..b(m-1)]
    covariance: np.ndarray     # P = sigma2 * P*
    p_star: np.ndarray         # [sum phi_hat* phi_hat*^T]^-1
    sigma2: float              # variance of the simulation error y - x_hat
    rt2: float                 # 1 - var(y - x_hat)/var(y), simulated output
    yic: float
    iterations: int
    converged: bool
    method: str                # 'sriv' or 'ls'

    @property
    def std_errors(self) -> np.ndarray:
        """Return the standard errors of theta."""
        return np.sqrt(np.abs(np.diag(self.covariance)))


def rt2(y: np.ndarray, simulated: np.ndarray) -> float:
    """Coefficient of determination on a simulated (not predicted) output, the paper's eq. (4)."""
    vy = float(np.var(y))
    return 1.0 - float(np.var(y - simulated)) / vy if vy > 0 else float('nan')


def yic(sigma2: float, var_y: float, theta: np.ndarray, p_star: np.ndarray) -> float:
    """Young's identification criterion: ln(sigma2/var_y) + ln NEVN (more negative is better)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        nevn = float(np.mean(sigma2 * np.diag(p_star) / theta ** 2))
    if not np.isfinite(nevn) or nevn <= 0 or sigma2 <= 0 or var_y <= 0:
        return float('nan')
    return float(np.log(sigma2 / var_y) + np.log(nevn))


def _lagged_products(rows: Tuple[np.ndarray, ...], cols: Tuple[np.ndarray, ...],
                     rlags: Tuple[int, ...], clags: Tuple[int, ...], start: int,
                     stop: int) -> np.ndarray:
    """Return sum_k r_i[k - rl_i] * c_j[k - cl_j] for k in [start, stop) (one BLAS product)."""
    left = _lag_matrix(rows, rlags, start, stop)
    right = left if rows is cols and rlags is clags else _lag_matrix(cols, clags, start, stop)
    return left.T @ right


def _lag_matrix(signals: Tuple[np.ndarray, ...], lags: Tuple[int, ...], start: int,
                stop: int) -> np.ndarray:
    out = np.empty((stop - start, len(signals)))
    for j, (x, lag) in enumerate(zip(signals, lags)):
        out[:, j] = x[start - lag:stop - lag]
    return out


def _regressors(structure: Structure, y: np.ndarray, u: np.ndarray):
    """Signals and lags of phi[k] = [-y[k-1..k-n], u[k-delta..k-delta-m+1]]."""
    sig = tuple([-y] * structure.n + [u] * structure.m)
    lags = tuple(list(range(1, structure.n + 1))
                 + list(range(structure.delay, structure.delay + structure.m)))
    return sig, lags


def _split(structure: Structure, theta: np.ndarray) -> TransferFunction:
    a = (1.0,) + tuple(float(x) for x in theta[:structure.n])
    b = tuple(float(x) for x in theta[structure.n:])
    return TransferFunction(a=a, b=b, delay=structure.delay)


def stabilise(a: np.ndarray) -> np.ndarray:
    """Reflect roots of A outside the unit circle to 1/conj(root), keeping a0 = 1."""
    a = np.asarray(a, float)
    if len(a) < 2:
        return a
    roots = np.roots(a)
    outside = np.abs(roots) >= 1.0
    if not np.any(outside):
        return a
    roots[outside] = 1.0 / np.conj(roots[outside])
    return np.real(np.poly(roots))


def _solve(lhs: np.ndarray, rhs: np.ndarray) -> Optional[np.ndarray]:
    try:
        theta = np.linalg.solve(lhs, rhs)
    except np.linalg.LinAlgError:
        return None
    return theta if np.all(np.isfinite(theta)) else None


def _finish(structure: Structure, y: np.ndarray, u: np.ndarray, theta: np.ndarray,
            p_star: np.ndarray, iterations: int, converged: bool,
            method: str) -> SrivResult:
    model = _split(structure, theta)
    start = structure.first_sample
    with np.errstate(all='ignore'):  # an unstable estimate overflows: flagged, not raised
        x_hat = model.simulate(u)
        err = y[start:] - x_hat[start:]
        sigma2 = float(np.var(err))
        fit = rt2(y[start:], x_hat[start:])
    if not np.isfinite(sigma2):
        sigma2, fit = float('nan'), float('nan')
    var_y = float(np.var(y[start:]))
    return SrivResult(
        structure=structure, model=model, theta=theta, covariance=sigma2 * p_star,
        p_star=p_star, sigma2=sigma2, rt2=fit,
        yic=yic(sigma2, var_y, theta, p_star), iterations=iterations,
        converged=converged, method=method)


def least_squares(y: np.ndarray, u: np.ndarray, structure: Structure) -> SrivResult:
    """ARX least squares (equation error): SRIV's start, and biased under output noise."""
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    sig, lags = _regressors(structure, y, u)
    start, stop = structure.first_sample, len(y)
    lhs = _lagged_products(sig, sig, lags, lags, start, stop)
    rhs = _lagged_products(sig, (y,), lags, (0,), start, stop)[:, 0]
    theta = _solve(lhs, rhs)
    if theta is None:
        raise np.linalg.LinAlgError(f'least squares for {structure} is singular')
    return _finish(structure, y, u, theta, np.linalg.inv(lhs), 0, True, 'ls')


def sriv(y: np.ndarray, u: np.ndarray, structure: Structure, tol: float = 1e-4,
         max_iterations: int = 20) -> SrivResult:
    """Estimate {n, m, delta} by SRIV; ``converged`` says whether |dtheta| < tol*|theta|."""
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    theta = least_squares(y, u, structure).theta
    start, stop = structure.first_sample, len(y)
    converged = False
    p_star = None
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        a = stabilise(np.concatenate([[1.0], theta[:structure.n]]))
        b_full = np.concatenate([np.zeros(structure.delay), theta[structure.n:]])
        x_hat = lfilter(b_full, a, u)
        ys = lfilter([1.0], a, y)
        us = lfilter([1.0], a, u)
        xs = lfilter([1.0], a, x_hat)
        sig, lags = _regressors(structure, ys, us)
        inst, _ = _regressors(structure, xs, us)
        lhs = _lagged_products(inst, sig, lags, lags, start, stop)
        rhs = _lagged_products(inst, (ys,), lags, (0,), start, stop)[:, 0]
        new = _solve(lhs, rhs)
        if new is None:
            break
        p_star = _lagged_products(inst, inst, lags, lags, start, stop)
        step = float(np.linalg.norm(new - theta))
        theta = new
        if step <= tol * max(float(np.linalg.norm(theta)), 1e-12):
            converged = True
            break
    if p_star is None:
        return least_squares(y, u, structure)
    try:
        p_star = np.linalg.inv(p_star)
    except np.linalg.LinAlgError:
        p_star = np.full_like(p_star, np.nan)
    return _finish(structure, y, u, theta, p_star, iterations, converged, 'sriv')
