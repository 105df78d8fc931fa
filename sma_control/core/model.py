"""
The TVP wire model (the paper's, eq. (8)) in its own units, and its units.

Identification fits the model in whatever units the data were in (the paper:
normalised 0..1 for the linear model, grams-force and mA^2 for the TVP model),
so the model carries its :class:`ModelUnits`, the only place that converts
between them and newtons/amperes.  The conventions (``docs/control-law.md``)::

    y = (F - force_offset) / force_scale
    v = (I - current_offset) / current_scale
    u = v            (input == 'current')
    u = v^2          (input == 'current_squared': Joule heating, P = I^2 R)

    y[k+1] = -a1(chi_k) * y[k] + b1 * u[k],   chi_k = sqrt(max(y[k], 0))
    a1(chi) = c0 + c1*chi + c2*chi^2 + ...

A single a1 coefficient is the linear first-order model: the same type.
:class:`TvpModel` is a ``WireModel`` (``wire_model.py``): in newtons and
amperes through ``step``/``simulate``, in model units through the methods
the controller's per-sample path and identification use, which take plain
floats and numpy arrays alike.
"""
import math
from dataclasses import dataclass, field, replace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from sma_control.core.bounds import (A1_LIMIT, B1_RANGE, CURRENT_OFFSET_LIMIT,
                                     CURRENT_SCALE_RANGE, FORCE_LIMIT, FORCE_SCALE_RANGE)
from sma_control.core.kind_schema import ParamRow
from sma_control.core.units import GRAM_FORCE
from sma_control.core.wire_model import ModelError, parameter_number

KIND = 'tvp'
INPUT_CURRENT = 'current'
INPUT_CURRENT_SQUARED = 'current_squared'
INPUTS = (INPUT_CURRENT, INPUT_CURRENT_SQUARED)

Value = Union[float, str, List[float]]

#: the controller parameters of this model kind, ``model.kind`` first: the one table the
#: node's declarations, the docs and ``from_parameters`` read (defaults: the paper's TVP
#: model with y in gf above the 295 gf preload and u = I^2 in mA^2, config/paper_tvp.yaml)
MODEL_ROWS: Tuple[ParamRow, ...] = (
    ParamRow('model.kind', KIND, "'tvp': the paper's gain-scheduled PI (linear = one "
             'model.a1 coefficient)'),
    ParamRow('model.b1', 1.64e-4,
             'model input gain b1 of y[k+1] = -a1(chi) y[k] + b1 u[k] (model units)',
             constraints=f'> 0 for kI > 0; {B1_RANGE[0]:g} <= |b1| <= {B1_RANGE[1]:g}'),
    ParamRow('model.a1', [-0.9665, -3.0e-4],
             'coefficients [c0, c1, ...] of a1(chi) = sum c_i chi^i, chi = sqrt(max(y, 0)); '
             'one coefficient = the linear (fixed-gain) PI', element_type=float,
             constraints=f'each |c_i| <= {A1_LIMIT:g}'),
    ParamRow('model.force_offset', 295.0 * GRAM_FORCE,
             'force at model output y = 0 (y = (F - force_offset) / force_scale)', unit='N',
             constraints=f'within [-{FORCE_LIMIT:g}, {FORCE_LIMIT:g}]'),
    ParamRow('model.force_scale', GRAM_FORCE, 'force per model output unit', unit='N',
             constraints=f'in [{FORCE_SCALE_RANGE[0]:g}, {FORCE_SCALE_RANGE[1]:g}]'),
    ParamRow('model.current_offset', 0.0,
             'current at model input v = 0 (v = (I - current_offset) / current_scale)',
             unit='A', constraints=f'within [-{CURRENT_OFFSET_LIMIT:g}, '
             f'{CURRENT_OFFSET_LIMIT:g}]'),
    ParamRow('model.current_scale', 1.0e-3, 'current per model input unit', unit='A',
             constraints=f'in [{CURRENT_SCALE_RANGE[0]:g}, {CURRENT_SCALE_RANGE[1]:g}]'),
    ParamRow('model.input', INPUT_CURRENT_SQUARED,
             'model input u: current (u = v) or current_squared (u = v^2, Joule heating)',
             constraints=' | '.join(INPUTS)),
)
#: name -> row
PARAMETERS: Dict[str, ParamRow] = {row.name: row for row in MODEL_ROWS}


@dataclass(frozen=True)
class ModelUnits:
    """How newtons and amperes become a model's output y and input u (module docstring)."""

    force_offset: float = 0.0      # N
    force_scale: float = 1.0       # N per model unit
    current_offset: float = 0.0    # A
    current_scale: float = 1.0     # A per model unit
    input: str = INPUT_CURRENT     # or INPUT_CURRENT_SQUARED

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

    def validate(self) -> Optional[str]:
        """Return why these units cannot be used, or None (bounds: ``bounds.py``)."""
        for name, limit, unit in (('force_offset', FORCE_LIMIT, 'N'),
                                  ('current_offset', CURRENT_OFFSET_LIMIT, 'A')):
            value = getattr(self, name)
            if not finite_number(value):
                return f'model.{name} must be a finite number, got {value}'
            if not abs(value) <= limit:
                return f'model.{name} must be within [-{limit:g}, {limit:g}] {unit}, got {value:g}'
        for name, (lo, hi), unit in (('force_scale', FORCE_SCALE_RANGE, 'N'),
                                     ('current_scale', CURRENT_SCALE_RANGE, 'A')):
            value = getattr(self, name)
            if not finite_number(value) or value <= 0.0:
                return f'model.{name} must be a finite number > 0, got {value}'
            if not lo <= value <= hi:
                return (f'model.{name} must be within [{lo:g}, {hi:g}] {unit} per model unit, '
                        f'got {value:g}')
        if self.input not in INPUTS:
            return f"model.input must be one of {', '.join(INPUTS)}, got '{self.input}'"
        return None


@dataclass
class TvpState:
    """What a TVP model remembers: its output y (model units); mutable as every model state."""

    y: float

    def copy(self) -> 'TvpState':
        """Return an independent duplicate."""
        return TvpState(self.y)


@dataclass(frozen=True)
class TvpModel:
    """
    First-order TVP wire model with its units (module docstring); a ``WireModel``.

    ``a1`` holds the coefficients c0, c1, ... of a1 as a polynomial in
    chi = sqrt(max(y, 0)); a single coefficient is the paper's linear model.
    """

    b1: float
    a1: Tuple[float, ...]
    units: ModelUnits = field(default_factory=ModelUnits)

    kind = KIND

    def __post_init__(self) -> None:
        # Parameters arrive as lists or array.array: store an immutable tuple
        # of floats so the model is hashable and cannot change under us.
        object.__setattr__(self, 'a1', tuple(float(c) for c in self.a1))

    # -- the WireModel interface ---------------------------------------------------
    def validate(self) -> Optional[str]:
        """Return why this model cannot be used, or None (bounds: ``bounds.py``)."""
        if not finite_number(self.b1):
            return f'model.b1 must be a finite number, got {self.b1}'
        if self.b1 == 0.0:
            return 'model.b1 must not be 0 (the current would have no effect on the force)'
        lo, hi = B1_RANGE
        if not lo <= abs(self.b1) <= hi:
            return (f'model.b1 = {self.b1:g} is outside {lo:g} <= |b1| <= {hi:g}: '
                    f'the gains would overflow or lose their precision')
        if len(self.a1) == 0:
            return 'model.a1 needs at least one coefficient (c0)'
        if not all(finite_number(c) for c in self.a1):
            return f'model.a1 coefficients must be finite, got {list(self.a1)}'
        if not all(abs(c) <= A1_LIMIT for c in self.a1):
            return (f'model.a1 coefficients must each be at most {A1_LIMIT:g} in magnitude '
                    f'(a1 is the frozen model\'s pole, about -1), got {list(self.a1)}')
        return self.units.validate()

    def to_parameters(self) -> Dict[str, Value]:
        """Return the flat ``model.*`` controller parameters (doubles, double arrays, strings)."""
        u = self.units
        return {
            'model.kind': KIND,
            'model.b1': float(self.b1),
            'model.a1': [float(c) for c in self.a1],
            'model.force_offset': float(u.force_offset),
            'model.force_scale': float(u.force_scale),
            'model.current_offset': float(u.current_offset),
            'model.current_scale': float(u.current_scale),
            'model.input': u.input,
        }

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'TvpModel':
        """
        Build the model from ``model.*`` parameters (other names are ignored).

        ``model.kind`` may be absent (tvp is the controller's default kind).
        Raises ModelError naming a missing entry, a wrong kind or a value of
        the wrong type; the numbers themselves are checked by ``validate``.
        """
        missing = [k for k in PARAMETERS if k != 'model.kind' and k not in values]
        if missing:
            raise ModelError(f'tvp model: missing {", ".join(missing)}')
        if values.get('model.kind', KIND) != KIND:
            raise ModelError(f"model.kind must be '{KIND}', got {values['model.kind']!r}")
        a1 = values['model.a1']
        if isinstance(a1, (str, bytes)) or not hasattr(a1, '__len__'):
            raise ModelError(f'model.a1 must be an array of numbers, got {a1!r}')
        number = parameter_number
        units = ModelUnits(force_offset=number(values['model.force_offset']),
                           force_scale=number(values['model.force_scale']),
                           current_offset=number(values['model.current_offset']),
                           current_scale=number(values['model.current_scale']),
                           input=str(values['model.input']))
        return cls(b1=number(values['model.b1']), a1=tuple(number(c) for c in a1),
                   units=units)

    def initial_state(self, current: float = 0.0) -> TvpState:
        """Return the state of a wire settled at ``current`` [A] (0 A: y = 0 for offset 0)."""
        return TvpState(self.steady_state_output(self.units.current_to_u(float(current))))

    def state_at(self, force: float) -> TvpState:
        """Return the state whose force is ``force`` [N] (the output is the whole state)."""
        return TvpState(float(self.units.force_to_y(force)))

    def force(self, state: TvpState) -> float:
        """Return the model's force [N] in ``state``."""
        return self.units.y_to_force(state.y)

    def step(self, state: TvpState, current: float) -> float:
        """Apply ``current`` [A] for one sample; return the force [N] at the next sample."""
        state.y = self.next_output(state.y, self.units.current_to_u(float(current)))
        return self.force(state)

    def simulate(self, current: Sequence[float], state: Optional[TvpState] = None) -> np.ndarray:
        """
        Return the force [N] at each sample; current[k] acts from sample k to k+1.

        out[0] is the force of ``state`` (default: settled at 0 A); ``state``
        is advanced in place to the last sample, as ``step`` would.  A
        diverging simulation is NaN from where it diverges.
        """
        state = self.initial_state() if state is None else state
        u = self.units.current_to_u(np.asarray(current, float))
        y = self.simulate_output(u, state.y)
        if len(y):
            state.y = float(y[-1])
        return self.units.y_to_force(y)

    # -- model units ---------------------------------------------------------------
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

    def one_step_output(self, y, u) -> np.ndarray:
        """
        Predict y[k] from the measured y[k-1] and u[k-1] (k >= 1; element 0 is y[0]).

        The model equation on arrays of model units, for identification's fits.
        """
        y = np.asarray(y, float)
        pred = np.empty_like(y)
        pred[0] = y[0]
        prev = y[:-1]
        pred[1:] = -polyval(self.a1, np.sqrt(np.maximum(prev, 0.0))) * prev + \
            self.b1 * np.asarray(u, float)[:-1]
        return pred

    def simulate_output(self, u, y0: float = 0.0) -> np.ndarray:
        """
        Return the output y at each sample from y0 on the input u, scheduled on itself.

        The recursion is nonlinear, so it is a Python loop over plain floats
        (about 0.3 us a sample for the paper's first-order a1); a diverging
        simulation stops and the rest is NaN.
        """
        u_list = np.asarray(u, float).tolist()
        n = len(u_list)
        out = [0.0] * n
        coeffs = [float(c) for c in self.a1]
        b1 = float(self.b1)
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

    def steady_state_u(self, y):
        """Return the input that holds the model at output y: u = y (1 + a1(y)) / b1."""
        return y * (1.0 + self.a1_of_y(y)) / self.b1

    def steady_state_current(self, force):
        """Return the current [A] whose model equilibrium is ``force`` [N] (feedforward)."""
        units = self.units
        return units.u_to_current(self.steady_state_u(units.force_to_y(force)))

    def steady_state_output(self, u: float) -> float:
        """
        Return the output y the model settles at under a constant input u.

        y solves g(y) = y (1 + a1(chi)) = b1 u; below y = 0 a1 is c0, above
        it the first root going up from 0 (the stable one, on the rising
        branch of g) is bracketed by doubling and found by bisection.  Raises
        ValueError when there is none (an unstable model, or u above
        ``steady_input_limit``).
        """
        target = self.b1 * u
        if target == 0.0:
            return 0.0
        gain = 1.0 + self.a1[0]
        if target < 0.0:
            if gain > 0.0:
                return target / gain
            raise ValueError(f'the model has no steady state at u = {u:g} (1 + c0 <= 0)')
        lo, hi = 0.0, 1e-12 * max(1.0, target)
        for _ in range(300):
            g = self.steady_state_u(hi) * self.b1
            if g >= target:
                break
            if not math.isfinite(g):
                break
            lo, hi = hi, 2.0 * hi
        else:
            g = math.nan
        if not g >= target:
            raise ValueError(f'the model has no steady state at u = {u:g}')
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            if self.steady_state_u(mid) * self.b1 < target:
                lo = mid
            else:
                hi = mid
        return hi

    def steady_input_limit(self, y_limit: float, points: int = 4001) -> float:
        """
        Return the largest input u with a stable steady state y in [0, y_limit].

        The steady state solves g(y) = y (1 + a1(chi)) = b1 u.  Where a1 grows
        towards -1 with y (c1 < 0, as on a wire whose gain rises with force),
        g peaks and then falls: above that peak the model has no steady state
        and its open-loop output runs away.  A model used for feedforward or
        simulation is only sound for inputs below this limit; ``inf`` when g
        keeps rising up to ``y_limit``.
        """
        if not (math.isfinite(y_limit) and y_limit > 0.0):
            raise ValueError(f'y_limit must be a positive number, got {y_limit}')
        if not all(math.isfinite(c) for c in (self.b1,) + tuple(self.a1)) or self.b1 == 0.0:
            raise ValueError(f'the model must be finite with b1 != 0, got b1 = {self.b1}, '
                             f'a1 = {list(self.a1)}')
        y = np.linspace(0.0, float(y_limit), points)
        g = y * (1.0 + self.a1_of_chi(np.sqrt(y)))
        falling = np.nonzero(np.diff(g) <= 0.0)[0]
        if len(falling) == 0:
            return math.inf
        return float(g[falling[0]] / self.b1)

    def with_coefficients(self, b1: float, a1: Sequence[float]) -> 'TvpModel':
        """Return the model in the same units with other coefficients (a fit's next step)."""
        return replace(self, b1=float(b1), a1=tuple(a1))


def polyval(coefficients: Sequence[float], x):
    """Return c0 + c1 x + c2 x^2 + ... (coefficients in increasing order)."""
    acc = 0.0
    for c in reversed(coefficients):
        acc = acc * x + c
    return acc


def finite_number(value) -> bool:
    """Tell whether ``value`` is a finite number (False for NaN, inf, None, text)."""
    try:
        return math.isfinite(value)
    except TypeError:
        return False
