"""
The whole identification: data checks, scaling, structure search, SDP/TVP, comparison.

For each input transform (``current`` and ``current_squared``, u = I^2 as
Joule heating suggests) the same steps run on the same data, and the one
whose TVP model simulates the output better is chosen unless the user fixes
it.  On long records the 27-structure search runs on the first
``search_samples`` samples (the ranking needs dynamics, not an hour of them);
the first-order model the controller uses, the best-ranked structure and the
TVP model are then estimated on all samples.
"""
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from sma_control.core.model import ModelUnits, TvpModel
from sma_control.ident.data import INPUTS, DataError, check_series, units_for
from sma_control.ident.sdp import (DEFAULT_MAX_POINTS, PolynomialFit, SdpResult,
                                   fit_polynomial, refine, sdp_a1)
from sma_control.ident.sriv import SrivResult, Structure, rt2, sriv
from sma_control.ident.structure_search import SearchRow, search

FIRST_ORDER = Structure(1, 1, 1)
CHOICES = ('auto',) + INPUTS
#: input:=auto: two inputs whose TVP simulation errors (1 - R_T^2) are within this
#: fraction of each other are indistinguishable on the data (the pick is arbitrary)
SAME_FIT = 0.05


@dataclass(frozen=True)
class Options:
    """What to fit; the defaults are the paper's."""

    structure_min: Tuple[int, int, int] = (1, 1, 1)
    structure_max: Tuple[int, int, int] = (3, 3, 3)
    normalize: bool = True
    input: str = 'auto'
    a1_order: int = 1
    search_samples: int = 100_000
    max_points: int = DEFAULT_MAX_POINTS

    def validate(self) -> Optional[str]:
        """Return why these options are unusable, or None."""
        if self.input not in CHOICES:
            return f'input must be one of {list(CHOICES)}, got {self.input!r}'
        if len(self.structure_min) != 3 or len(self.structure_max) != 3:
            return 'structure_min and structure_max are [n, m, delta]'
        if min(self.structure_min[:2]) < 1 or self.structure_min[2] < 0:
            return 'structure_min needs n >= 1, m >= 1, delta >= 0'
        if any(lo > hi for lo, hi in zip(self.structure_min, self.structure_max)):
            return (f'structure_min {list(self.structure_min)} exceeds '
                    f'structure_max {list(self.structure_max)}')
        if not 0 <= self.a1_order <= 5:
            return f'a1_order must be 0..5, got {self.a1_order}'
        if self.search_samples < 100:
            return 'search_samples must be >= 100'
        if self.max_points < 10:
            return 'max_points must be >= 10'
        return None

    def min_samples(self) -> int:
        """Fewest samples the searched structures can be estimated from."""
        n, m, d = self.structure_max
        return max(50, 10 * (n + m) + d)


@dataclass
class InputFit:
    """Every result for one input transform: core models, and the series in their units."""

    input: str
    y: np.ndarray
    u: np.ndarray
    search: List[SearchRow]
    search_samples: int
    linear: SrivResult          # {1,1,1}, all samples: the controller's linear model
    linear_model: TvpModel      # ``linear`` as a core model (one a1 coefficient)
    best: SrivResult            # best-ranked structure, all samples
    sdp: SdpResult
    sdp_fit: PolynomialFit      # WLS on the SDP estimates
    tvp: TvpModel               # fixed shape, constants re-estimated
    linear_sim: np.ndarray
    tvp_sim: np.ndarray
    linear_rt2_one_step: float
    tvp_rt2_sim: float
    tvp_rt2_one_step: float
    tvp_steady_input_limit: float   # largest u with a steady state (TvpModel.steady_input_limit)

    @property
    def units(self) -> ModelUnits:
        """Return the units of y and u (those of both models)."""
        return self.tvp.units

    @property
    def tvp_statically_sound(self) -> bool:
        """Return True when the TVP model has a steady state for every input in the data."""
        return self.tvp_steady_input_limit >= float(np.max(self.u))


@dataclass
class Identification:
    """Fits for each input transform and which one was chosen."""

    fits: Dict[str, InputFit]
    chosen: str
    period: float
    samples: int
    options: Options
    notes: List[str] = field(default_factory=list)

    @property
    def fit(self) -> InputFit:
        """Return the chosen input's fit."""
        return self.fits[self.chosen]

    def input_choice(self) -> Optional[str]:
        """Say which input ``input:=auto`` picked, by how much, and if the data can tell."""
        if self.options.input != 'auto' or len(self.fits) < 2:
            return None
        best = self.chosen
        other = next(k for k in self.fits if k != best)
        r_best, r_other = self.fits[best].tvp_rt2_sim, self.fits[other].tvp_rt2_sim
        if not math.isfinite(r_best):
            return (f'input:=auto: the TVP model diverges in simulation with either input; '
                    f'{best} is written, neither is usable open loop')
        if not math.isfinite(r_other):
            return (f'input:=auto picked {best}: TVP R_T^2 {r_best:.6f} (simulation); with '
                    f'{other} the TVP model diverges')
        text = (f'input:=auto picked {best}: TVP R_T^2 {r_best:.6f} against {r_other:.6f} '
                f'for {other} (simulation), better by {r_best - r_other:.2g}')
        if 1.0 - r_other <= (1.0 - r_best) * (1.0 + SAME_FIT):
            text += (f'; the two inputs are indistinguishable on this data (simulation '
                     f'errors within {SAME_FIT:.0%} of each other): the pick is arbitrary, '
                     f'set input:=current or input:=current_squared to choose')
        return text

    def static_warning(self) -> Optional[str]:
        """Say why the chosen TVP model is unsound open loop at the top of the data, or None."""
        fit = self.fit
        if fit.tvp_statically_sound:
            return None
        order = len(fit.tvp.a1) - 1
        if fit.tvp_steady_input_limit == -math.inf:
            return (f'the TVP model (u = {fit.input}, a1 of order {order}) is not finite: '
                    f'b1 = {fit.tvp.b1}, a1 = {list(fit.tvp.a1)}; do not use it')
        hint = (f'; a1_order:={order + 1} may capture the saturation' if order < 5 else '')
        return (f'the TVP model (u = {fit.input}, a1 of order {order}) has no steady state for '
                f'inputs above u = {fit.tvp_steady_input_limit:.4g} (the data reach '
                f'{float(np.max(fit.u)):.4g}): held there, its output runs away. Its gains '
                f'stay usable; its feedforward and open-loop predictions there are not{hint}')


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def fit_input(force: np.ndarray, current: np.ndarray, input_name: str,
              options: Options) -> InputFit:
    """Run search, first-order SRIV, SDP and the parametric TVP fit for one input."""
    units = units_for(force, current, options.normalize, input_name)
    y, u = units.force_to_y(force), units.current_to_u(current)
    n_search = min(len(y), options.search_samples)
    rows = search(y[:n_search], u[:n_search], options.structure_min, options.structure_max)
    linear = sriv(y, u, FIRST_ORDER)
    usable = [r for r in rows if r.usable]
    best = linear
    if usable and usable[0].structure != FIRST_ORDER:
        best = sriv(y, u, usable[0].structure)
    sdp = sdp_a1(y, u, max_points=options.max_points)
    shape = fit_polynomial(sdp, options.a1_order)
    tvp, tvp_sim = refine(y, u, TvpModel(sdp.b1, shape.coefficients, units))
    linear_model = TvpModel(float(linear.model.b[0]), (float(linear.model.a[1]),), units)
    return InputFit(
        input=input_name, y=y, u=u, search=rows, search_samples=n_search,
        linear=linear, linear_model=linear_model, best=best, sdp=sdp, sdp_fit=shape, tvp=tvp,
        linear_sim=linear.model.simulate(u), tvp_sim=tvp_sim,
        linear_rt2_one_step=rt2(y[1:], linear_model.one_step_output(y, u)[1:]),
        tvp_rt2_sim=rt2(y, tvp_sim),
        tvp_rt2_one_step=rt2(y[1:], tvp.one_step_output(y, u)[1:]),
        tvp_steady_input_limit=_steady_limit(tvp, y))


def _steady_limit(tvp: TvpModel, y: np.ndarray) -> float:
    """Steady-state input limit of ``tvp`` over twice the data's output range; -inf if unusable."""
    span = 2.0 * float(np.max(np.abs(y)))
    try:
        return tvp.steady_input_limit(span if span > 0.0 else 1.0)
    except ValueError:
        return -math.inf


def identify(force: np.ndarray, current: np.ndarray, period: float,
             options: Options = Options(),
             inputs: Sequence[str] = INPUTS) -> Identification:
    """Fit every input transform in ``inputs``; raise DataError on unusable data or options."""
    reason = options.validate()
    if reason:
        raise DataError(reason)
    force = np.asarray(force, float)
    current = np.asarray(current, float)
    check_series(force, current, options.min_samples())
    notes = []
    if len(force) > options.search_samples:
        notes.append(f'structure search on the first {options.search_samples} of '
                     f'{len(force)} samples; the chosen models use all of them')
    fits = {name: fit_input(force, current, name, options) for name in inputs}
    if options.input != 'auto':
        chosen = options.input
    else:
        chosen = max(fits, key=lambda k: _finite_or(fits[k].tvp_rt2_sim, -np.inf))
    return Identification(fits=fits, chosen=chosen, period=period, samples=len(force),
                          options=options, notes=notes)
