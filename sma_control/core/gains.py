"""
PI gains by pole placement on the model frozen at the current sample.

With the frozen plant b1/(z + a1) and C(z) = ((kp + kI) z - kp)/(z - 1) the
closed-loop polynomial is (paper, eq. 12)::

    z^2 + (a1 - 1 + b1 kp + b1 kI) z - (a1 + b1 kp)

Matching it to (z - lambda1)(z - lambda2), with lambda the closed-loop pole
locations in the z-plane (the paper's p = -lambda, see ``docs/control-law.md``)::

    kp = -(a1 + lambda1 lambda2) / b1
    kI = (1 - lambda1)(1 - lambda2) / b1
"""
import math
from typing import Optional, Sequence, Tuple

import numpy as np

#: the paper's closed-loop poles (section IV), every law's and identify's default
PAPER_POLES: Tuple[float, float] = (0.8, 0.8)


def pole_placement_gains(a1, b1: float, poles: Sequence[float]) -> Tuple[object, float]:
    """
    Return (kp, kI) that put the frozen closed loop's poles at ``poles``.

    ``a1`` may be a float or an array (gains over a range of operating points).
    """
    l1, l2 = poles
    return -(a1 + l1 * l2) / b1, (1.0 - l1) * (1.0 - l2) / b1


def closed_loop_matrix(a1: float, b1: float, kp: float, ki: float) -> np.ndarray:
    """
    State matrix of the frozen plant under the incremental PI (reference 0).

    State [y[k], q[k]] with q[k] = u[k-1] + kp y[k-1], so that
    u[k] = q[k] - (kp + kI) y[k]; its eigenvalues are the closed-loop poles.
    """
    return np.array([[-a1 - b1 * (kp + ki), b1],
                     [-ki, 1.0]])


def validate_poles(poles: Sequence[float]) -> Optional[str]:
    """Return why ``poles`` are not a stable, non-oscillating pair, or None."""
    if len(poles) != 2:
        return f'poles needs exactly two values (lambda1, lambda2), got {len(poles)}'
    for p in poles:
        if not math.isfinite(p) or not 0.0 < p < 1.0:
            return (f'poles must each lie in (0, 1) (closed-loop pole locations in the '
                    f'z-plane), got {list(poles)}')
    return None


def validate_design(b1: float, poles: Sequence[float]) -> Optional[str]:
    """
    Check the parts of the design that do not depend on the operating point.

    kI does not depend on a1, so kI <= 0 (b1 < 0) is refused here for every y.
    """
    reason = validate_poles(poles)
    if reason:
        return reason
    if b1 == 0.0:
        return 'model.b1 must not be 0 (the current would have no effect on the force)'
    _, ki = pole_placement_gains(0.0, b1, poles)
    if not ki > 0.0:
        return (f'kI = {ki:.6g} <= 0 with model.b1 = {b1:.6g} and poles {list(poles)}: '
                f'the integral action would push the force away from the reference '
                f'(b1 must be > 0: more current, more force)')
    return None


def kp_warning(a1_values, b1: float, poles: Sequence[float]) -> Optional[str]:
    """
    Return a warning if kp <= 0 at any of the given a1 values, else None.

    kp <= 0 still gives the requested poles, but the proportional action then
    opposes the error; the paper expects kp > 0, so say so without refusing.
    """
    kp, _ = pole_placement_gains(np.asarray(a1_values, dtype=float), b1, poles)
    bad = np.flatnonzero(kp <= 0.0)
    if bad.size == 0:
        return None
    worst = float(np.min(kp))
    return (f'kp <= 0 (down to {worst:.6g}) at {bad.size} of {kp.size} operating points: '
            f'the poles {list(poles)} are faster than the model (lambda1*lambda2 >= -a1)')
