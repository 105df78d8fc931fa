"""
The tvp law over the operating range: finite arithmetic, and its gains there.

The operating range is declared by ``reference_limits``: references inside
them, and force samples inside them widened by half their span on each side
(a force overshoots or lags the reference, it is rarely far outside).  Every
quantity of a sample is bounded there by its extremes, computed here from
the ends of the ranges (y is linear in the force, the a1 term sum grows with
chi), so the check covers every operating point, not a grid of them.  The
bounds and why they are what they are: ``bounds.py``.  Also the gains the
law places across ``reference_limits`` (the kp <= 0 warning, the gain range
logged on a model change): the tvp kind's entries in ``controller_kinds``.
"""
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from sma_control.core.bounds import A1_LIMIT, FORCE_LIMIT, MODEL_VALUE_LIMIT
from sma_control.core.gains import kp_warning, pole_placement_gains
from sma_control.core.model import finite_number, TvpModel

#: Operating points (forces across reference_limits) checked for kp <= 0.
KP_CHECK_POINTS = 64


def validate_reference_limits(limits: Sequence[float]) -> Optional[str]:
    """Return why ``limits`` [N] are not a usable reference range, or None."""
    if len(limits) != 2 or not all(finite_number(v) for v in limits) or \
            not limits[0] < limits[1]:
        return f'reference_limits must be two finite numbers [min, max] N with min < max, ' \
               f'got {list(limits)}'
    if not all(abs(v) <= FORCE_LIMIT for v in limits):
        return (f'reference_limits must lie within [-{FORCE_LIMIT:g}, {FORCE_LIMIT:g}] N '
                f'(no wire carries more), got {list(limits)}')
    return None


def operating_forces(limits: Sequence[float]) -> Tuple[float, float]:
    """Return the force range [N] the law is checked over: ``limits`` widened by half its span."""
    lo, hi = float(limits[0]), float(limits[1])
    half = 0.5 * (hi - lo)
    return lo - half, hi + half


def a1_term_sum(a1: Sequence[float], chi: float) -> float:
    """
    Return sum |c_i| max(chi, 1)^i.

    It bounds |a1(chi')| and every partial sum of its Horner evaluation for
    any 0 <= chi' <= chi, and (times the machine epsilon) its rounding error.
    """
    x = max(chi, 1.0)
    total = 0.0
    for c in reversed(a1):
        total = total * x + abs(c)
    return total


def validate_operating_range(config, reference_limits: Sequence[float]) -> Optional[str]:
    """
    Return why ``config`` (a valid ControllerConfig) could overflow, or None.

    ``reference_limits``: the (lowest, highest) reference force [N] accepted.

    Checked, each finite and bounded: the model output y and the error e of
    every force and reference of the range, the a1 term sum (hence a1 and
    kp), kI, the model input at the current limits, and with feedforward on
    its input and current at every reference.
    """
    reason = validate_reference_limits(reference_limits)
    if reason:
        return reason
    model: TvpModel = config.model
    units = model.units
    f_lo, f_hi = operating_forces(reference_limits)
    y_lo, y_hi = units.force_to_y(f_lo), units.force_to_y(f_hi)
    span = float(reference_limits[1]) - float(reference_limits[0])
    e_max = 1.5 * span / units.force_scale
    where = (f'over the operating range {f_lo:g} .. {f_hi:g} N '
             f'(reference_limits widened by half their span)')
    reason = _bounded('model output y', max(abs(y_lo), abs(y_hi)), where, 'model.force_scale') or \
        _bounded('error e', e_max, where, 'model.force_scale')
    if reason:
        return reason
    terms = a1_term_sum(model.a1, model.chi(y_hi))
    if not terms <= A1_LIMIT:
        return (f'model.a1 terms reach {terms:.3g} (sum of |c_i| chi^i, more than '
                f'{A1_LIMIT:g}) {where}: a1 would be large or imprecise')
    l1, l2 = config.poles
    kp_max = (terms + abs(l1 * l2)) / abs(model.b1)
    ki = (1.0 - l1) * (1.0 - l2) / model.b1
    if not (math.isfinite(kp_max) and math.isfinite(ki)):
        return f'the gains overflow {where}: |kp| up to {kp_max:g}, kI = {ki:g}'
    u_ends = [units.current_to_u(c) for c in config.current_limits]
    reason = _bounded('model input u at current_limits', max(abs(u) for u in u_ends), '',
                      'model.current_scale')
    if reason:
        return reason
    if config.feedforward:
        y_ref = max(abs(units.force_to_y(r)) for r in reference_limits)
        terms_ref = a1_term_sum(model.a1, model.chi(units.force_to_y(reference_limits[1])))
        u_ff = y_ref * (1.0 + terms_ref) / abs(model.b1)
        reason = _bounded('feedforward input u', u_ff, 'over reference_limits', 'model.b1')
        if reason:
            return reason
        currents = (units.u_to_current(u_ff), units.u_to_current(-u_ff))
        if not all(math.isfinite(c) for c in currents):
            return f'the feedforward current overflows over reference_limits ({currents})'
    return None


def _gains_over(config, reference_limits: Sequence[float]):
    model: TvpModel = config.model
    forces = np.linspace(reference_limits[0], reference_limits[1], KP_CHECK_POINTS)
    return model.a1_of_y(model.units.force_to_y(forces)), model.b1


def kp_warning_over(config, reference_limits: Sequence[float]) -> Optional[str]:
    """Return a warning if the tvp law's kp <= 0 somewhere over ``reference_limits`` [N]."""
    a1, b1 = _gains_over(config, reference_limits)
    return kp_warning(a1, b1, config.poles)


def gain_range(config, reference_limits: Sequence[float]) -> str:
    """Describe the tvp law's gains over ``reference_limits``: ``kp 1992 .. 2046, kI 243.9``."""
    a1, b1 = _gains_over(config, reference_limits)
    kp, ki = pole_placement_gains(a1, b1, config.poles)
    return f'kp {float(np.min(kp)):.4g} .. {float(np.max(kp)):.4g}, kI {float(ki):.4g}'


def _bounded(what: str, value: float, where: str, suspect: str) -> Optional[str]:
    if value <= MODEL_VALUE_LIMIT:      # False for NaN too
        return None
    return (f'{what} reaches {value:.3g} model units {where}'.rstrip() +
            f' (more than {MODEL_VALUE_LIMIT:g}): the per-sample arithmetic could '
            f'overflow; check {suspect}')
