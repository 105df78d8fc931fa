"""
The wire model in its own units, and the map between them and newtons/amperes.

Identification fits the model in whatever units the data were in (the paper:
normalised 0..1 for the linear model, grams-force and mA^2 for the TVP model),
so the controller works in model units and this module is the only place that
converts.  The conventions (``docs/control-law.md``)::

    y = (F - force_offset) / force_scale
    v = (I - current_offset) / current_scale
    u = v            (input == 'current')
    u = v^2          (input == 'current_squared': Joule heating, P = I^2 R)

    y[k+1] = -a1(chi_k) * y[k] + b1 * u[k],   chi_k = sqrt(max(y[k], 0))
    a1(chi) = c0 + c1*chi + c2*chi^2 + ...

Functions take plain floats (the controller's per-sample path) and numpy
arrays alike.
"""
import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from sma_control.core.bounds import (A1_LIMIT, B1_RANGE, CURRENT_OFFSET_LIMIT,
                                     CURRENT_SCALE_RANGE, FORCE_LIMIT, FORCE_SCALE_RANGE)

INPUT_CURRENT = 'current'
INPUT_CURRENT_SQUARED = 'current_squared'
INPUTS = (INPUT_CURRENT, INPUT_CURRENT_SQUARED)


@dataclass(frozen=True)
class ModelConfig:
    """
    First-order (TVP) wire model and its unit scaling.

    ``a1`` holds the coefficients c0, c1, ... of a1 as a polynomial in
    chi = sqrt(max(y, 0)); a single coefficient is the paper's linear model.
    """

    b1: float
    a1: Tuple[float, ...]
    force_offset: float = 0.0      # N
    force_scale: float = 1.0       # N per model unit
    current_offset: float = 0.0    # A
    current_scale: float = 1.0     # A per model unit
    input: str = INPUT_CURRENT     # or INPUT_CURRENT_SQUARED

    def __post_init__(self) -> None:
        # Parameters arrive as lists or array.array: store an immutable tuple
        # of floats so the config is hashable and cannot change under us.
        object.__setattr__(self, 'a1', tuple(float(c) for c in self.a1))

    @property
    def squared(self) -> bool:
        """Tell whether the model input is the square of the scaled current."""
        return self.input == INPUT_CURRENT_SQUARED

    def force_to_y(self, force):
        """Convert a tension [N] to the model output y."""
        return (force - self.force_offset) / self.force_scale

    def y_to_force(self, y):
        """Convert the model output y to a tension [N]."""
        return self.force_offset + self.force_scale * y

    def current_to_u(self, current):
        """
        Convert a current [A] to the model input u.

        With ``current_squared`` a current below ``current_offset`` heats no
        less than the offset itself, so v is clamped at 0 before squaring
        (otherwise less current would mean more heating).
        """
        v = (current - self.current_offset) / self.current_scale
        if not self.squared:
            return v
        v = np.maximum(v, 0.0) if isinstance(v, np.ndarray) else max(v, 0.0)
        return v * v

    def u_to_current(self, u):
        """Convert the model input u to a current [A]; with current_squared u < 0 gives v = 0."""
        if self.squared:
            if isinstance(u, np.ndarray):
                v = np.sqrt(np.maximum(u, 0.0))
            else:
                v = math.sqrt(u) if u > 0.0 else 0.0
        else:
            v = u
        return self.current_offset + self.current_scale * v

    def chi(self, y):
        """Return the scheduling variable sqrt(max(y, 0)): noise makes y slightly negative."""
        if isinstance(y, np.ndarray):
            return np.sqrt(np.maximum(y, 0.0))
        return math.sqrt(y) if y > 0.0 else 0.0

    def a1_of_chi(self, chi):
        """Evaluate the a1 polynomial at chi (Horner)."""
        return polyval(self.a1, chi)

    def a1_of_y(self, y):
        """Return a1 at model output y."""
        return polyval(self.a1, self.chi(y))

    def next_output(self, y: float, u: float) -> float:
        """Return y[k+1] = -a1(chi_k) y[k] + b1 u[k]: one sample of the model itself."""
        return -self.a1_of_y(y) * y + self.b1 * u

    def simulate(self, u, y0: float = 0.0) -> np.ndarray:
        """Return the model output y at each sample from y0 on the input u (model units)."""
        return simulate_output(self.b1, self.a1, u, y0)

    def steady_state_u(self, y):
        """Return the input that holds the model at output y: u = y (1 + a1(y)) / b1."""
        return y * (1.0 + self.a1_of_y(y)) / self.b1

    def steady_state_current(self, force):
        """Return the current [A] whose model equilibrium is ``force`` [N] (feedforward)."""
        return self.u_to_current(self.steady_state_u(self.force_to_y(force)))


def one_step_output(b1: float, a1: Sequence[float], y, u) -> np.ndarray:
    """
    Predict y[k] from the measured y[k-1] and u[k-1] (k >= 1; element 0 is y[0]).

    The model equation on arrays of model units, for identification's fits.
    """
    y = np.asarray(y, float)
    pred = np.empty_like(y)
    pred[0] = y[0]
    prev = y[:-1]
    pred[1:] = -polyval(a1, np.sqrt(np.maximum(prev, 0.0))) * prev + b1 * np.asarray(u, float)[:-1]
    return pred


def simulate_output(b1: float, a1: Sequence[float], u, y0: float = 0.0) -> np.ndarray:
    """
    Simulate the model from y0 on the input u, scheduled on its own output (model units).

    The recursion is nonlinear, so it is a Python loop over plain floats
    (about 0.3 us a sample for the paper's first-order a1); a diverging
    simulation stops and the rest is NaN.
    """
    u_list = np.asarray(u, float).tolist()
    n = len(u_list)
    out = [0.0] * n
    coeffs = [float(c) for c in a1]
    b1 = float(b1)
    sqrt = math.sqrt
    x = float(y0)
    k = 0
    if len(coeffs) <= 2:
        c0 = coeffs[0]
        c1 = coeffs[1] if len(coeffs) == 2 else 0.0
        for k in range(n):
            out[k] = x
            x = -(c0 + c1 * (sqrt(x) if x > 0.0 else 0.0)) * x + b1 * u_list[k]
            if not -1e12 < x < 1e12:
                break
    else:
        for k in range(n):
            out[k] = x
            chi = sqrt(x) if x > 0.0 else 0.0
            a = 0.0
            for c in reversed(coeffs):
                a = a * chi + c
            x = -a * x + b1 * u_list[k]
            if not -1e12 < x < 1e12:
                break
    result = np.asarray(out)
    if n and not -1e12 < x < 1e12:   # diverged: the rest is meaningless
        result[k + 1:] = np.nan
    return result


def polyval(coefficients: Sequence[float], x):
    """Return c0 + c1 x + c2 x^2 + ... (coefficients in increasing order)."""
    acc = 0.0
    for c in reversed(coefficients):
        acc = acc * x + c
    return acc


def validate_model(model: ModelConfig) -> Optional[str]:
    """Return why ``model`` cannot be used, or None (bounds: ``bounds.py``)."""
    if not finite_number(model.b1):
        return f'model.b1 must be a finite number, got {model.b1}'
    if model.b1 == 0.0:
        return 'model.b1 must not be 0 (the current would have no effect on the force)'
    lo, hi = B1_RANGE
    if not lo <= abs(model.b1) <= hi:
        return (f'model.b1 = {model.b1:g} is outside {lo:g} <= |b1| <= {hi:g}: '
                f'the gains would overflow or lose their precision')
    if len(model.a1) == 0:
        return 'model.a1 needs at least one coefficient (c0)'
    if not all(finite_number(c) for c in model.a1):
        return f'model.a1 coefficients must be finite, got {list(model.a1)}'
    if not all(abs(c) <= A1_LIMIT for c in model.a1):
        return (f'model.a1 coefficients must each be at most {A1_LIMIT:g} in magnitude '
                f'(a1 is the frozen model\'s pole, about -1), got {list(model.a1)}')
    for name, limit, unit in (('force_offset', FORCE_LIMIT, 'N'),
                              ('current_offset', CURRENT_OFFSET_LIMIT, 'A')):
        value = getattr(model, name)
        if not finite_number(value):
            return f'model.{name} must be a finite number, got {value}'
        if not abs(value) <= limit:
            return f'model.{name} must be within [-{limit:g}, {limit:g}] {unit}, got {value:g}'
    for name, (lo, hi), unit in (('force_scale', FORCE_SCALE_RANGE, 'N'),
                                 ('current_scale', CURRENT_SCALE_RANGE, 'A')):
        value = getattr(model, name)
        if not finite_number(value) or value <= 0.0:
            return f'model.{name} must be a finite number > 0, got {value}'
        if not lo <= value <= hi:
            return (f'model.{name} must be within [{lo:g}, {hi:g}] {unit} per model unit, '
                    f'got {value:g}')
    if model.input not in INPUTS:
        return f"model.input must be one of {', '.join(INPUTS)}, got '{model.input}'"
    return None


def finite_number(value) -> bool:
    """Tell whether ``value`` is a finite number (False for NaN, inf, None, text)."""
    try:
        return math.isfinite(value)
    except TypeError:
        return False
