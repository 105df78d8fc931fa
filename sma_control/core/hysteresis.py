"""
A wire with memory: heating power -> thermal state -> Preisach hysteresis -> force.

The paper's model makes the force its only state, which a hysteretic wire
contradicts (heating and cooling pass the same force at different
temperatures).  This model follows the physics instead (``docs/hysteresis.md``)::

    v = clip((I - current_offset) / current_scale, 0, V_MAX)    (NaN current: 0)
    p = v^2                                                    Joule heating
    theta[k+1] = alpha theta[k] + (1 - alpha) p[k]            alpha = exp(-Ts / tau)
    F[k] = force_offset + H[x](k) + R(x[k]),   x = clip(theta, q_0, q_n)

``H`` is a Preisach operator on the grid ``thresholds`` q_0 < ... < q_n: the
half-plane of relays (up threshold a >= down threshold b) is cut into
cells, cell (i, j), j <= i, covering a in [q_i, q_i+1], b in [q_j, q_j+1]
(triangles on the diagonal), each with a relay density that is uniform over
the cell and carries ``weights[i (i + 1) / 2 + j]`` newtons when all its relays are
on.  Relays are 0/1, so a wire cooled below q_0 has H = 0.  Uniform density
inside a cell makes H continuous and piecewise quadratic along a branch
(point relays would make it a staircase, with no slope to schedule a
controller on and a jumping inverse).  ``R`` is a memoryless ramp
(``reversible_weights[i]`` newtons over [q_i, q_i+1]): the reversible part of
the force, the only part with a non-zero slope just after a reversal.

Memory.  A Preisach operator's state is exactly its staircase of dominant
extrema (the wiping-out property): ``HysteresisState.points`` holds the
turning points of x, ``points[0] = q_0`` (the wire came from below), and
``values`` the output H at each.  Ascending from a minimum m, H = H(m) +
E(x, m); descending from a maximum M, H = H(M) - E(M, x), with E(a, b) the
relay mass of the triangle b <= b' <= a' <= a (the Everett function), O(1)
from cumulative tables.  Passing a stored extremum pops it with its partner.
A step costs a few microseconds whatever the grid size.

Pure numpy and the standard library (no scipy, no rclpy): the controller
calls ``step`` every sample and identification calls ``simulate``.
"""
import bisect
import math
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from sma_control.core.kind_schema import ParamRow
from sma_control.core.model import MODEL_ROWS as TVP_ROWS
from sma_control.core.wire_model import ModelError, parameter_number

KIND = 'hysteresis'
#: largest scaled current v the model heats with: more is treated as V_MAX (p <= V_MAX^2)
V_MAX = 2.0
#: most turning points the memory keeps; beyond, the smallest nested loop is forgotten
MAX_POINTS = 64
#: a move back by less than this share of the grid is no reversal (module docstring)
REVERSAL_TOLERANCE = 1e-5
#: most grid intervals (cells grow as n^2)
MAX_INTERVALS = 100
#: largest |weight|, |force_offset| [N] a model may have: anything above is not a wire
MAX_FORCE = 1.0e5
#: longest thermal time constant and sample time [s]
MAX_TIME = 1.0e6

Value = Union[float, str, List[float]]

#: the tvp model's rows whose names this kind shares (same entry, this kind's meaning)
_SHARED = {row.name: row for row in TVP_ROWS}

#: the controller parameters of this model kind, ``model.kind`` first: the one table the
#: node's declarations, the docs and ``from_parameters`` read; the placeholder defaults
#: (0, empty) are not set: a file written by ``identify -p model:=hysteresis`` sets them
MODEL_ROWS: Tuple[ParamRow, ...] = (
    ParamRow('model.kind', KIND, "'hysteresis': inverse feedforward at the model's memory "
             'plus a PI placed on its local linearisation (docs/hysteresis-control.md)'),
    ParamRow('model.sample_time', 0.0,
             'sampling time the model was identified at (the force samples must come at '
             'this rate: sample_period_tolerance, sample_period_limit; 0: not set)',
             unit='s', value_range=(0.0, MAX_TIME), required=True),
    ParamRow('model.tau', 0.0, 'thermal time constant (0: not set)', unit='s',
             value_range=(0.0, MAX_TIME), required=True),
    ParamRow('model.thresholds', [], 'grid q_0 < ... < q_n of the thermal state (normalised '
             'heating power); empty: not set', element_type=float, required=True),
    ParamRow('model.weights', [], 'relay mass of each grid cell, n(n+1)/2 values row by row, '
             '>= 0; empty: not set', element_type=float, unit='N', required=True),
    ParamRow('model.reversible_weights', [], 'reversible ramp of each grid interval, n values '
             '>= 0; empty: not set', element_type=float, unit='N', required=True),
    replace(_SHARED['model.force_offset'], meaning='force with every relay off (w0)',
            constraints=''),
    replace(_SHARED['model.current_offset'], meaning='the current that heats nothing',
            constraints=''),
    replace(_SHARED['model.current_scale'], meaning='the current of unit heating power '
            '(I_max)', constraints=''),
)
#: name -> row
PARAMETERS: Dict[str, ParamRow] = {row.name: row for row in MODEL_ROWS}


def cell_index(i: int, j: int) -> int:
    """Return the position of cell (row i, column j <= i) in ``weights``."""
    return i * (i + 1) // 2 + j


def cell_count(intervals: int) -> int:
    """Return the number of cells of a grid with ``intervals`` intervals: n(n+1)/2."""
    return intervals * (intervals + 1) // 2


@dataclass
class HysteresisState:
    """
    Everything the model remembers: the thermal state and the operator's turning points.

    Mutable (``step`` advances it in place); ``copy`` saves it and a saved
    copy restores it.  ``points``/``values`` alternate minimum, maximum, ...
    starting with the baseline ``points[0] = q_0``: an odd count means x is
    rising from ``points[-1]``, an even count that it is falling.
    """

    theta: float
    points: List[float]
    values: List[float]
    x: float
    h: float

    def copy(self) -> 'HysteresisState':
        """Return an independent duplicate: saving and restoring the memory."""
        return HysteresisState(self.theta, list(self.points), list(self.values),
                               self.x, self.h)

    @property
    def rising(self) -> bool:
        """Tell whether the operator input last moved up (or never moved)."""
        return len(self.points) % 2 == 1


@dataclass(frozen=True)
class _Tables:
    """Cumulative sums of the cell masses, so that E(a, b) is O(1)."""

    q: List[float]
    h: List[float]
    w: List[List[float]]          # w[i][j], j <= i
    node: List[List[float]]       # node[I][J] = E(q_I, q_J)
    row: List[List[float]]        # row[i][j] = sum of w[i][0..j-1]
    col: List[List[float]]        # col[j][i] = sum of w[j..i-1][j]
    rev: List[float]              # reversible ramp masses
    rev_node: List[float]         # R(q_I)


@dataclass(frozen=True)
class HysteresisModel:
    """
    Heating power, thermal pole, discretised Preisach operator, offset (module docstring).

    Build it from identification or with ``from_parameters``; check it with
    ``validate`` before use (the stepping methods refuse an invalid model
    with the same reason).
    """

    thresholds: Tuple[float, ...]
    weights: Tuple[float, ...]
    reversible_weights: Tuple[float, ...]
    force_offset: float
    tau: float
    sample_time: float
    current_offset: float = 0.0
    current_scale: float = 0.4

    kind = KIND

    def __post_init__(self) -> None:
        for name in ('thresholds', 'weights', 'reversible_weights'):
            object.__setattr__(self, name, tuple(parameter_number(v) for v in getattr(self, name)))
        for name in ('force_offset', 'tau', 'sample_time', 'current_offset', 'current_scale'):
            object.__setattr__(self, name, parameter_number(getattr(self, name)))

    # -- parameters ----------------------------------------------------------------
    @property
    def intervals(self) -> int:
        """Return n, the number of grid intervals."""
        return len(self.thresholds) - 1

    @cached_property
    def alpha(self) -> float:
        """Return the thermal pole exp(-Ts/tau)."""
        if not (self.tau > 0.0 and math.isfinite(self.sample_time)):
            return math.nan
        return math.exp(-self.sample_time / self.tau)

    def validate(self) -> Optional[str]:
        """Return why this model cannot be used, or None."""
        q = self.thresholds
        n = len(q) - 1
        if n < 1:
            return f'model.thresholds needs at least 2 entries, got {len(q)}'
        if n > MAX_INTERVALS:
            return f'model.thresholds has {len(q)} entries; at most {MAX_INTERVALS + 1}'
        if not all(0.0 <= v <= V_MAX * V_MAX for v in q):     # also NaN
            return (f'model.thresholds must lie in [0, {V_MAX * V_MAX:g}], the range of the '
                    f'thermal state (normalised heating power), got {min(q):g}..{max(q):g}')
        if any(b <= a for a, b in zip(q, q[1:])):
            return 'model.thresholds must increase strictly'
        for name, values, size in (('weights', self.weights, cell_count(n)),
                                   ('reversible_weights', self.reversible_weights, n)):
            if len(values) != size:
                return (f'model.{name} needs {size} entries for {len(q)} thresholds, '
                        f'got {len(values)}')
            if not all(math.isfinite(v) for v in values):
                return f'model.{name} must be finite numbers'
            if any(v < 0.0 for v in values):
                return (f'model.{name} must be >= 0 (a negative relay makes a branch '
                        f'fall while heating), got {min(values):g}')
            if sum(values) > MAX_FORCE:
                return f'model.{name} sum to {sum(values):g} N, more than {MAX_FORCE:g} N'
        if not (math.isfinite(self.force_offset) and abs(self.force_offset) <= MAX_FORCE):
            return f'model.force_offset must be a finite force within +/-{MAX_FORCE:g} N'
        if not (math.isfinite(self.tau) and 0.0 < self.tau <= MAX_TIME):
            return f'model.tau must be in (0, {MAX_TIME:g}] s, got {self.tau}'
        if not (math.isfinite(self.sample_time) and 0.0 < self.sample_time <= MAX_TIME):
            return f'model.sample_time must be in (0, {MAX_TIME:g}] s, got {self.sample_time}'
        if not 0.0 < self.alpha < 1.0:
            return (f'model.tau {self.tau:g} s at sample_time {self.sample_time:g} s gives '
                    f'a thermal pole of {self.alpha:g} (the time constant is far too short or '
                    f'too long for the sampling)')
        if not (math.isfinite(self.current_offset) and abs(self.current_offset) <= 100.0):
            return 'model.current_offset must be a finite current within +/-100 A'
        if not (math.isfinite(self.current_scale) and 0.0 < self.current_scale <= 100.0):
            return 'model.current_scale must be in (0, 100] A'
        return None

    def to_parameters(self) -> Dict[str, Value]:
        """Return the flat ``model.*`` controller parameters (doubles, double arrays, strings)."""
        return {
            'model.kind': KIND,
            'model.sample_time': self.sample_time,
            'model.tau': self.tau,
            'model.thresholds': list(self.thresholds),
            'model.weights': list(self.weights),
            'model.reversible_weights': list(self.reversible_weights),
            'model.force_offset': self.force_offset,
            'model.current_offset': self.current_offset,
            'model.current_scale': self.current_scale,
        }

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'HysteresisModel':
        """
        Build the model from ``model.*`` parameters (other names are ignored).

        Raises ModelError naming a missing entry, a wrong kind or a value of
        the wrong type; the numbers themselves are checked by ``validate``.
        """
        missing = [k for k in PARAMETERS if k not in values]
        if missing:
            raise ModelError(f'hysteresis model: missing {", ".join(missing)}')
        if values['model.kind'] != KIND:
            raise ModelError(f"model.kind must be '{KIND}', got {values['model.kind']!r}")
        arrays = {}
        for name in ('model.thresholds', 'model.weights', 'model.reversible_weights'):
            value = values[name]
            if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
                raise ModelError(f'{name} must be an array of numbers, got {value!r}')
            arrays[name] = tuple(parameter_number(v) for v in value)
        return cls(thresholds=arrays['model.thresholds'], weights=arrays['model.weights'],
                   reversible_weights=arrays['model.reversible_weights'],
                   force_offset=parameter_number(values['model.force_offset']),
                   tau=parameter_number(values['model.tau']),
                   sample_time=parameter_number(values['model.sample_time']),
                   current_offset=parameter_number(values['model.current_offset']),
                   current_scale=parameter_number(values['model.current_scale']))

    def _checked(self) -> None:
        reason = self.validate()
        if reason:
            raise ModelError(f'invalid hysteresis model: {reason}')

    @cached_property
    def _tolerance(self) -> float:
        return reversal_tolerance(self.thresholds)

    @cached_property
    def _t(self) -> _Tables:
        self._checked()
        q = list(self.thresholds)
        n = len(q) - 1
        h = [q[i + 1] - q[i] for i in range(n)]
        w = [[self.weights[cell_index(i, j)] for j in range(i + 1)] for i in range(n)]
        row = [[0.0] * (i + 2) for i in range(n)]
        for i in range(n):
            for j in range(i + 1):
                row[i][j + 1] = row[i][j] + w[i][j]
        col = [[0.0] * (n + 1) for _ in range(n)]
        for j in range(n):
            for i in range(j, n):
                col[j][i + 1] = col[j][i] + w[i][j]
        # node[I][J] = sum over J <= j <= i < I of w[i][j]
        node = [[0.0] * (n + 1) for _ in range(n + 1)]
        for big in range(1, n + 1):
            for small in range(big + 1):
                node[big][small] = node[big - 1][small] + (
                    row[big - 1][big] - row[big - 1][small] if small <= big - 1 else 0.0)
        rev = list(self.reversible_weights)
        rev_node = [0.0] * (n + 1)
        for i in range(n):
            rev_node[i + 1] = rev_node[i] + rev[i]
        return _Tables(q, h, w, node, row, col, rev, rev_node)

    # -- the static pieces ---------------------------------------------------------
    def power(self, current: float) -> float:
        """Return the normalised heating power p of a current [A] (NaN heats nothing)."""
        v = (current - self.current_offset) / self.current_scale
        if not v > 0.0:     # also NaN
            return 0.0
        v = v if v < V_MAX else V_MAX
        return v * v

    def power_array(self, current) -> np.ndarray:
        """Return the heating power p (model units) for an array of currents [A]."""
        return heating_power(current, self.current_offset, self.current_scale)

    def steady_current(self, theta: float) -> float:
        """Return the current [A] whose steady thermal state is ``theta`` (theta = p there)."""
        if not theta > 0.0:
            return self.current_offset
        v = math.sqrt(min(theta, V_MAX * V_MAX))
        return self.current_offset + self.current_scale * v

    def _clip(self, theta: float) -> float:
        q = self.thresholds
        if not theta > q[0]:        # also NaN
            return q[0]
        return theta if theta < q[-1] else q[-1]

    def _locate(self, a: float) -> Tuple[int, float]:
        """Return the interval i holding a and the fraction (a - q_i)/h_i in [0, 1]."""
        t = self._t
        i = bisect.bisect_right(t.q, a) - 1
        n = len(t.h)
        if i >= n:
            i = n - 1
        elif i < 0:
            i = 0
        f = (a - t.q[i]) / t.h[i]
        return i, (0.0 if f < 0.0 else 1.0 if f > 1.0 else f)

    def everett(self, a: float, b: float) -> float:
        """Return E(a, b): the relay mass [N] with b <= down <= up <= a (0 if a <= b)."""
        if not a > b:
            return 0.0
        t = self._t
        big, fa = self._locate(a)
        small, fb = self._locate(b)
        w = t.w
        if big == small:
            s = fa - fb
            return w[big][big] * s * s
        gb = 1.0 - fb
        return (t.node[big][small + 1]
                + fa * (t.row[big][big] - t.row[big][small + 1])
                + fa * fa * w[big][big]
                + fa * gb * w[big][small]
                + gb * (t.col[small][big] - t.col[small][small + 1])
                + gb * gb * w[small][small])

    def reversible(self, x: float) -> float:
        """Return the reversible force R(x) [N]."""
        t = self._t
        i, f = self._locate(x)
        return t.rev_node[i] + f * t.rev[i]

    # -- state ---------------------------------------------------------------------
    def initial_state(self, current: float = 0.0, heating: bool = True) -> HysteresisState:
        """
        Return the wire settled at ``current`` [A].

        ``heating``: reached from cold (the heating branch, e.g. a wire at
        rest); else cooled from hot (every relay on, then down).
        """
        self._checked()
        p = self.power(current)
        x = self._clip(p)
        q = self.thresholds
        if heating:
            points, values = [q[0]], [0.0]
            h = self.everett(x, q[0])
        else:
            top = self.everett(q[-1], q[0])
            points, values = [q[0], q[-1]], [0.0, top]
            h = top - self.everett(q[-1], x)
        return HysteresisState(p, points, values, x, h)

    def relay_on_fractions(self, state: HysteresisState) -> np.ndarray:
        """
        Return the share of each cell's relays that is on, in ``weights`` order.

        Rebuilt from the turning points (rising from a minimum to a maximum
        switches the triangle between them on, falling switches it off), so
        ``relay_on_fractions(state) @ weights == state.h`` checks a state.
        """
        q = self.thresholds
        path = list(state.points) + [state.x]
        on = np.zeros(cell_count(self.intervals))
        for k in range(1, len(path)):
            if k % 2:
                on += relay_fractions(q, path[k], path[k - 1])[0]
            else:
                on -= relay_fractions(q, path[k - 1], path[k])[0]
        return on

    def force(self, state: HysteresisState) -> float:
        """Return the model's force [N] in ``state``."""
        return self.force_offset + state.h + self.reversible(state.x)

    def move_to(self, state: HysteresisState, theta: float) -> float:
        """Set the thermal state to ``theta`` (as if heated or cooled there); return the force."""
        state.theta = theta if math.isfinite(theta) else state.theta
        self._advance(state, self._clip(state.theta))
        return self.force(state)

    def _advance(self, state: HysteresisState, x: float) -> None:
        """Move the operator input to x: reversal (past the tolerance), wiping-out, output."""
        pts, vals = state.points, state.values
        if x == state.x:
            return
        rising = len(pts) % 2 == 1
        if (x > state.x) != rising:        # back: a reversal, or too small to be one
            if abs(x - state.x) < self._tolerance:
                return
            pts.append(state.x)
            vals.append(state.h)
            rising = not rising
            if len(pts) > MAX_POINTS:
                _forget_smallest_loop(pts, vals)
        if rising:
            while len(pts) >= 3 and x >= pts[-2]:
                del pts[-2:], vals[-2:]
            state.h = vals[-1] + self.everett(x, pts[-1])
        else:
            while len(pts) >= 3 and x <= pts[-2]:
                del pts[-2:], vals[-2:]
            state.h = vals[-1] - self.everett(pts[-1], x)
        state.x = x

    def step(self, state: HysteresisState, current: float) -> float:
        """Apply ``current`` [A] for one sample; return the force [N] at the next sample."""
        a = self.alpha
        state.theta = a * state.theta + (1.0 - a) * self.power(float(current))
        self._advance(state, self._clip(state.theta))
        return self.force(state)

    def simulate(self, current: Sequence[float],
                 state: Optional[HysteresisState] = None) -> np.ndarray:
        """
        Return the force [N] at each sample; current[k] acts from sample k to k+1.

        out[0] is the force of ``state`` (default: at rest at 0 A, from cold),
        as the other models' ``simulate``; ``state`` is advanced in place to
        the last sample, exactly as ``step`` would.  The thermal state is
        computed for the whole array at once, then the operator runs one
        branch piece at a time (vectorised inside a piece).
        """
        self._checked()
        state = self.initial_state() if state is None else state
        current = np.asarray(current, float)
        n = len(current)
        out = np.empty(n)
        if n == 0:
            return out
        out[0] = self.force(state)
        if n == 1:
            return out
        theta = first_order(self.power_array(current[:-1]), self.alpha, state.theta)
        x = np.clip(theta, self.thresholds[0], self.thresholds[-1])
        h = np.empty(n - 1)
        pieces, x = walk(x, state, self._point_value, self._tolerance)
        for piece in pieces:
            seg = x[piece.start:piece.stop]
            if piece.rising:
                h[piece.start:piece.stop] = piece.base + self.everett_array(seg, piece.ref)
            else:
                h[piece.start:piece.stop] = piece.base - self.everett_array(piece.ref, seg)
        state.theta = float(theta[-1])
        out[1:] = self.force_offset + h + self.reversible_array(x)
        return out

    def _point_value(self, base: float, rising: bool, ref: float, x: float) -> float:
        return base + self.everett(x, ref) if rising else base - self.everett(ref, x)

    # -- vectorised pieces -----------------------------------------------------------
    @cached_property
    def _arrays(self) -> Dict[str, np.ndarray]:
        t = self._t
        n = len(t.h)
        w = np.zeros((n, n))
        row = np.zeros((n, n + 1))
        col = np.zeros((n, n + 1))
        for i in range(n):
            w[i, :i + 1] = t.w[i]
            row[i, :i + 2] = t.row[i]
            col[i] = t.col[i]
        return {'q': np.asarray(t.q), 'h': np.asarray(t.h), 'w': w, 'diag': np.diag(w).copy(),
                'row': row, 'col': col, 'node': np.asarray(t.node),
                'rev': np.asarray(t.rev), 'rev_node': np.asarray(t.rev_node)}

    def locate_array(self, a) -> Tuple[np.ndarray, np.ndarray]:
        """Vectorised ``_locate``: interval index and fraction of each value."""
        arr = self._arrays
        q, h = arr['q'], arr['h']
        a = np.asarray(a, float)
        i = np.clip(np.searchsorted(q, a, side='right') - 1, 0, len(h) - 1)
        return i, np.clip((a - q[i]) / h[i], 0.0, 1.0)

    def everett_array(self, a, b) -> np.ndarray:
        """Vectorised ``everett`` (a and b broadcast against each other)."""
        arr = self._arrays
        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        big, fa = self.locate_array(a)
        small, fb = self.locate_array(b)
        gb = 1.0 - fb
        diag, row, col = arr['diag'], arr['row'], arr['col']
        nxt = small + 1
        e = (arr['node'][big, nxt]
             + fa * (row[big, big] - row[big, nxt])
             + fa * fa * diag[big]
             + fa * gb * arr['w'][big, small]
             + gb * (col[small, big] - col[small, nxt])
             + gb * gb * diag[small])
        same = (fa - fb) ** 2 * diag[big]
        e = np.where(big == small, same, e)
        return np.where(a > b, e, 0.0)

    def reversible_array(self, x) -> np.ndarray:
        """Vectorised ``reversible``."""
        arr = self._arrays
        i, f = self.locate_array(x)
        return arr['rev_node'][i] + f * arr['rev'][i]

    # -- what a controller asks --------------------------------------------------------
    def branch_force(self, state: HysteresisState, theta: float) -> float:
        """
        Return the force [N] if the thermal state moved monotonically from now to ``theta``.

        The state is not changed.  The move follows the branch the memory
        gives (a reversal if it goes against the last direction, wiping-out
        of every extremum it passes).
        """
        trial = state.copy()
        self._advance(trial, self._clip(theta))
        return self.force(trial)

    def slope(self, state: HysteresisState, direction: int = 0) -> float:
        """
        Return dF/dtheta [N per unit of theta] of the branch at the memory's current point.

        ``direction`` +1: the branch a rise would follow, -1: a fall, 0: the
        way the input last moved.  Turning back starts a branch whose
        hysteretic slope is zero (Preisach), so only the reversible part
        remains there; 0 outside the grid (saturated).  Always finite, >= 0.
        """
        t = self._t
        x = state.x
        q = t.q
        rising = state.rising if direction == 0 else direction > 0
        if (rising and x >= q[-1]) or (not rising and x <= q[0]):
            return 0.0
        i, f = self._locate(x)
        if rising and f >= 1.0 and i + 1 < len(t.h):   # on a node: the cell above
            i, f = i + 1, 0.0
        if not rising and f <= 0.0 and i > 0:          # on a node: the cell below
            i, f = i - 1, 1.0
        value = t.rev[i] / t.h[i]
        if rising == state.rising:
            ref = state.points[-1]
            value += (self._d_everett_da(x, ref) if rising else
                      self._d_everett_db(ref, x))
        return value if math.isfinite(value) and value > 0.0 else 0.0

    def _d_everett_da(self, a: float, b: float) -> float:
        """Return dE(a, b)/da (>= 0) for a > b, a just above its cell's lower edge."""
        if not a > b:
            return 0.0
        t = self._t
        big, fa = self._locate(a)
        if fa >= 1.0 and big + 1 < len(t.h):
            big, fa = big + 1, 0.0
        small, fb = self._locate(b)
        w = t.w
        if big == small:
            return 2.0 * w[big][big] * (fa - fb) / t.h[big]
        gb = 1.0 - fb
        return ((t.row[big][big] - t.row[big][small + 1]) + 2.0 * fa * w[big][big]
                + gb * w[big][small]) / t.h[big]

    def _d_everett_db(self, a: float, b: float) -> float:
        """Return -dE(a, b)/db (>= 0) for a > b, b just below its cell's upper edge."""
        if not a > b:
            return 0.0
        t = self._t
        big, fa = self._locate(a)
        small, fb = self._locate(b)
        if fb <= 0.0 and small > 0:
            small, fb = small - 1, 1.0
        w = t.w
        if big == small:
            return 2.0 * w[small][small] * (fa - fb) / t.h[small]
        gb = 1.0 - fb
        return (fa * w[big][small] + (t.col[small][big] - t.col[small][small + 1])
                + 2.0 * gb * w[small][small]) / t.h[small]

    def theta_for_force(self, state: HysteresisState, force: float) -> float:
        """
        Return the thermal state that gives ``force`` [N] on the branch from the memory.

        A force above the present one is sought on the rising branch, below
        on the falling one; the answer is the nearest theta that reaches it
        (a flat stretch is not crossed needlessly), clipped to the grid
        [q_0, q_n] when the force is out of reach; a NaN force gives the
        present theta.  Finite for every valid model and state: the branch
        is walked piece by piece (between stored extrema it is one Everett
        term), the grid cell found by bisection on the nodes and the
        quadratic inside it solved in closed form.
        """
        now = self.force(state)
        if not math.isfinite(force) or force == now:
            return state.x
        rising = force > now
        q = self.thresholds
        pts, vals = state.points, state.values
        # The branch from here, piece by piece: between stored extrema it is one
        # Everett term; at a stored extremum the output is the one stored there
        # (wiping-out), so the pieces' ends cost nothing.
        if state.rising == rising:
            lo, ref, base, j = state.x, pts[-1], vals[-1], len(pts) - 2
        else:                               # turning back here: a new branch from x
            lo, ref, base, j = state.x, state.x, state.h, len(pts) - 1
        while True:
            if j >= 0:
                stop, f_stop = pts[j], self.force_offset + vals[j] + self.reversible(pts[j])
            else:                           # rising past every stored maximum
                stop = q[-1]
                f_stop = self._piece_force(base, ref, rising, stop)
            if (f_stop >= force) if rising else (f_stop <= force):
                a, b = (lo, stop) if rising else (stop, lo)
                return self._solve_piece(base, ref, rising, a, b, force)
            if j <= 0:
                return q[-1] if rising else q[0]
            lo, ref, base, j = stop, pts[j - 1], vals[j - 1], j - 2

    def _piece_force(self, base: float, ref: float, rising: bool, x: float) -> float:
        e = self.everett(x, ref) if rising else -self.everett(ref, x)
        return self.force_offset + base + e + self.reversible(x)

    def _solve_piece(self, base: float, ref: float, rising: bool, lo: float, hi: float,
                     force: float) -> float:
        """Solve F(x) = force on [lo, hi], where F = base +- E + R rises with x."""
        q = self.thresholds
        k_lo = bisect.bisect_right(q, lo)       # first node above lo
        k_hi = bisect.bisect_left(q, hi)        # nodes q[k_lo:k_hi] lie inside (lo, hi)
        # bisection over the inner nodes for the cell holding the crossing
        a, b = lo, hi
        left, right = k_lo, k_hi
        while left < right:
            mid = (left + right) // 2
            f_mid = self._piece_force(base, ref, rising, q[mid])
            if (f_mid >= force) if rising else (f_mid > force):
                right = mid
                b = q[mid]
            else:
                left = mid + 1
                a = q[mid]
        f0 = self._piece_force(base, ref, rising, a)
        f2 = self._piece_force(base, ref, rising, b)
        if rising and f0 >= force:
            return a
        if not rising and f2 <= force:
            return b
        f1 = self._piece_force(base, ref, rising, 0.5 * (a + b))
        t = _increasing_quadratic_root(f0, f1, f2, force)
        return a + t * (b - a)

    def current_for_force(self, state: HysteresisState, force: float) -> float:
        """Return the steady current [A] that holds ``force`` on the branch from the memory."""
        return self.steady_current(self.theta_for_force(state, force))


def _increasing_quadratic_root(f0: float, f1: float, f2: float, target: float) -> float:
    """
    Return t in [0, 1] with f(t) = target, f the quadratic through f(0), f(1/2), f(1).

    f rises on [0, 1] and f0 <= target <= f2 (the caller checked): the root
    is the one on the rising side, in the form without cancellation.
    """
    a = 2.0 * (f0 + f2 - 2.0 * f1)
    b = f2 - f0 - a
    c = f0 - target
    scale = abs(f2 - f0)
    if not scale > 0.0:
        return 0.0
    if abs(a) <= 1e-12 * scale:
        t = -c / b if b > 0.0 else 0.0
    else:
        root = math.sqrt(max(b * b - 4.0 * a * c, 0.0))
        if b >= 0.0:
            t = -2.0 * c / (b + root) if b + root > 0.0 else 0.0
        else:
            t = (-b + root) / (2.0 * a) if a > 0.0 else -2.0 * c / (b + root) \
                if b + root != 0.0 else 0.0
    if not t > 0.0:      # also NaN
        return 0.0
    return t if t < 1.0 else 1.0


def heating_power(current, offset: float, scale: float) -> np.ndarray:
    """Return p = clip((I - offset)/scale, 0, V_MAX)^2 of currents [A]; NaN heats nothing."""
    v = (np.asarray(current, float) - offset) / scale
    v = np.clip(np.nan_to_num(v, nan=0.0, posinf=V_MAX, neginf=0.0), 0.0, V_MAX)
    return v * v


def relay_fractions(thresholds: Sequence[float], a, b) -> np.ndarray:
    """
    Return the fraction of each cell's relays inside the triangle b <= down <= up <= a.

    Rows follow a and b broadcast together, columns the ``weights`` order,
    so ``relay_fractions(q, a, b) @ weights == everett(a, b)``: the form
    identification regresses on (the force is linear in the weights).
    Off the diagonal a cell's share is separable, (part of its up interval
    below a) x (part of its down interval above b); a diagonal cell's is the
    square of the overlap of [b, a] with its interval.
    """
    q = np.asarray(thresholds, float)
    lo, h = q[:-1], np.diff(q)
    rows, cols, diagonal = _cells(len(h))
    a, b = np.broadcast_arrays(np.atleast_1d(np.asarray(a, float)),
                               np.atleast_1d(np.asarray(b, float)))
    up = np.clip((a[:, None] - lo) / h, 0.0, 1.0)
    down = np.clip((q[1:] - b[:, None]) / h, 0.0, 1.0)
    out = up[:, rows] * down[:, cols]
    overlap = np.clip((np.minimum(a[:, None], q[1:]) - np.maximum(b[:, None], lo)) / h,
                      0.0, None)
    out[:, diagonal] = overlap * overlap
    out[~(a > b)] = 0.0
    return out


@lru_cache(maxsize=16)
def _cells(n: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, column and weights position of the diagonal cells, in ``weights`` order."""
    rows, cols = np.tril_indices(n)
    return rows, cols, np.flatnonzero(rows == cols)


def ramp_fractions(thresholds: Sequence[float], x) -> np.ndarray:
    """Return each interval's share below x (``fractions @ reversible_weights`` is R(x))."""
    q = np.asarray(thresholds, float)
    x = np.atleast_1d(np.asarray(x, float))
    return np.clip((x[:, None] - q[:-1]) / np.diff(q), 0.0, 1.0)


def _forget_smallest_loop(points: List, values: List) -> None:
    """Drop the stored extremum pair (never the first or last point) of smallest span."""
    best, span = 1, math.inf
    for j in range(1, len(points) - 2):
        d = abs(points[j] - points[j + 1])
        if d < span:
            best, span = j, d
    del points[best:best + 2], values[best:best + 2]


@dataclass
class Piece:
    """Samples start..stop-1 on one branch: H = base + E(x, ref) rising, base - E(ref, x) else."""

    start: int
    stop: int
    rising: bool
    ref: float
    base: Any


def reversal_tolerance(thresholds: Sequence[float]) -> float:
    """Return the smallest move back of theta (model units) that counts as a reversal."""
    return REVERSAL_TOLERANCE * (thresholds[-1] - thresholds[0])


def walk(x: np.ndarray, memory, point_value,
         tolerance: float) -> Tuple[List[Piece], np.ndarray]:
    """
    Split the operator inputs ``x`` into pieces on one branch each, updating ``memory``.

    ``memory`` has ``points``, ``values``, ``x`` and ``h`` as a
    HysteresisState; its values may be numbers (the force) or vectors (the
    relay fractions identification regresses on): ``point_value(base,
    rising, ref, xi)`` evaluates one.  Returns the pieces and the input the
    operator registers at each sample (a move back by less than
    ``tolerance`` is none: the input stays at its extreme).  The rules are
    ``_advance``'s exactly (reversal, wiping-out, the MAX_POINTS bound), so
    ``simulate`` equals a loop of ``step``.  Each run between reversals is
    found with running extremes over growing windows: vectorised, with
    Python work per reversal, not per sample.
    """
    n = len(x)
    pieces: List[Piece] = []
    registered = np.empty(n)
    pts, vals = memory.points, memory.values
    k = 0
    while k < n:
        rising = len(pts) % 2 == 1
        accumulate = np.maximum.accumulate if rising else np.minimum.accumulate
        width = 256
        while True:
            seg = x[k:k + width]
            before = accumulate(np.concatenate([[memory.x], seg]))[:-1]
            back = (seg <= before - tolerance) if rising else (seg >= before + tolerance)
            turn = np.flatnonzero(back)
            if len(turn) or k + width >= n:
                break
            width *= 4
        end = k + (int(turn[0]) if len(turn) else len(seg))
        if end > k:
            run = (np.maximum if rising else np.minimum)(before[:end - k], seg[:end - k])
            registered[k:end] = run
            start = k
            while len(pts) >= 3:
                limit = pts[-2]
                if rising:
                    j = k + int(np.searchsorted(run, limit, side='left'))
                else:
                    j = k + int(np.searchsorted(-run, -limit, side='left'))
                if j >= end:
                    break
                if j > start:
                    pieces.append(Piece(start, j, rising, pts[-1], vals[-1]))
                del pts[-2:], vals[-2:]
                start = j
            pieces.append(Piece(start, end, rising, pts[-1], vals[-1]))
            memory.x = float(run[-1])
            memory.h = point_value(vals[-1], rising, pts[-1], memory.x)
        if end < n:                          # x[end] turns back: memory.x is an extremum
            pts.append(memory.x)
            vals.append(memory.h)
            if len(pts) > MAX_POINTS:
                _forget_smallest_loop(pts, vals)
        k = end
    return pieces, registered


def first_order(u: np.ndarray, alpha: float, y0: float) -> np.ndarray:
    """
    Return y[1..n] of y[k+1] = alpha y[k] + (1 - alpha) u[k] from y[0] = y0.

    Closed form in chunks short enough that alpha^-k stays below e^30, so
    numpy does it without a Python loop per sample.
    """
    u = np.asarray(u, float)
    n = len(u)
    out = np.empty(n)
    chunk = min(max(1, int(30.0 / -math.log(alpha))), max(n, 1))
    powers = np.exp(np.arange(1, chunk + 1) * math.log(alpha))
    gain = (1.0 - alpha) / powers
    y = float(y0)
    for s in range(0, n, chunk):
        m = min(chunk, n - s)
        out[s:s + m] = powers[:m] * (y + np.cumsum(u[s:s + m] * gain[:m]))
        y = float(out[s + m - 1])
    return out
