"""
Why the hysteresis law hunts: holds of 4 -> 8 -> 5 -> 6.5 N on wires it was not designed on.

    python bench/bench_hunting.py [--steep 1,2,4,6,8] [--wires] [-p NAME:=VALUE ...]

Each run is the in-process loop (``sma_loop.engine``, the nodes' timing), 60 s
per level, and prints per hold (its last 20 s): the step's overshoot, mean
|e|, force ripple p-p, current swing p-p, and what the law computed there
(the local branch slope before the floor, the share of samples where
``slope_floor`` set the gains, kp in A/N at the hold's mean current).

Three kinds of plant:

* ``flexinol_ht``: the preset with its shipped file (the demo's).
* ``steep xM``: the shipped flexinol_ht model as the plant, its branches made
  M times steeper in theta about the middle of the reference range (the power
  fed to it is c + M (p - c), so its thermal state is c + M (theta - c)),
  with a load cell of 1 gf noise and 2 gf steps.  The controller runs the
  unchanged file: an identified model smoother than the wire it controls.
* ``--wires``: the wire of docs/hysteresis-control.md#why-it-hunts
  (flexinol_ht constants, 1 gf noise, series stiffness 5e4, 1e4, 3e3 N/m),
  recorded with ``excite design:=auto``, identified ``model:=auto`` and
  controlled with the untuned file identify writes (sma_loop.wire_trial).

It also prints the loop-gain ratio at which the law's loop turns unstable on
a first-order wire (Jury test of the incremental PI placed with ``poles``).
``-p`` overrides a parameter of the hysteresis controller (a variant to try).
Not a test: it prints.  Pure python, no DDS.
"""
import argparse
from dataclasses import replace
import math
import os
import random
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

import benchlib  # noqa: I100 - the shared bench helpers
from sma_control.core import hysteresis_control
from sma_control.core.hysteresis import HysteresisModel
from sma_control.core.hysteresis_control import peak_branch_slope
from sma_control.core.parameters import load_params_file
from sma_control.core.supervisor import STATE_FIELDS
from sma_control.core.units import GRAM_FORCE
from sma_control.ident.model_fits import compare
from sma_control.metrics import step_metrics
from sma_control.trajectories import Waveform
from sma_loop.engine import LoopController, ModelPlant, run_loop, WirePlant
from sma_loop.wire_trial import force_span, record, trial_parameters, TrialWire

LEVELS = (4.0, 8.0, 5.0, 6.5)       # N
HOLD = 60.0                         # s per level
WINDOW = 20.0                       # s: the last part of each hold that is scored
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLEXINOL_FILE = os.path.join(REPO, 'config', 'flexinol_hysteresis.yaml')
_F = {name: i for i, name in enumerate(STATE_FIELDS)}


class Rows:
    """Collects the controller's ~/state rows (the engine's bag hook)."""

    def __init__(self) -> None:
        self.rows: List[Sequence[float]] = []

    def sample(self, ns: int, force: float, row, current: float) -> None:
        """Keep the row of a sample the law answered."""
        if row is not None:
            self.rows.append(list(row))

    def reference(self, ns: int, value: float) -> None:
        """Ignore the reference ticks (the rows carry the reference used)."""


def reversible_share(model: HysteresisModel, share: float) -> HysteresisModel:
    """
    Return ``model`` with ``share`` of every cell's relay mass moved into the reversible ramp.

    The major heating branch is unchanged (the ramp of interval i gets the
    mass of row i), but a reversal now answers at once with ``share`` of the
    major branch's slope, in both directions: a wire whose minor loops do
    not start flat, as a Preisach branch does.
    """
    n = model.intervals
    weights = list(model.weights)
    rev = list(model.reversible_weights)
    for i in range(n):
        for j in range(i + 1):
            k = i * (i + 1) // 2 + j
            rev[i] += share * weights[k]
            weights[k] *= 1.0 - share
    return replace(model, weights=tuple(weights), reversible_weights=tuple(rev))


class SteepPlant(ModelPlant):
    """A hysteresis model as the wire, its theta stretched M times about ``centre``."""

    def __init__(self, model: HysteresisModel, steepness: float, centre: float,
                 noise: float = GRAM_FORCE, step: float = 2 * GRAM_FORCE, seed: int = 7) -> None:
        super().__init__(model)
        self.steepness, self.centre = float(steepness), float(centre)
        self.noise, self.step, self.seed = noise, step, seed

    def start(self) -> None:
        """Rest state (at the stretched theta of 0 A), 0 A, the noise from its seed."""
        super().start()
        self.state = self.model.initial_state(self._current(0.0))
        self.rng = random.Random(self.seed)

    def _current(self, current: float) -> float:
        model = self.model
        p = self.centre + self.steepness * (model.power(current) - self.centre)
        return model.steady_current(p) if p > 0.0 else 0.0

    def sample(self, t: float) -> float:
        """Advance with the stretched power, read through a noisy, quantised load cell."""
        held = self.current
        self.current = self._current(held)
        force = super().sample(t)
        if not self.fault:
            self.current = held
        noisy = force + self.rng.gauss(0.0, self.noise)
        return round(noisy / self.step) * self.step


def jury_limit(alpha: float, poles: Tuple[float, float]) -> float:
    """
    Return the loop-gain ratio r at which the placed PI on a first-order wire turns unstable.

    The wire's b1 = r times the b1 the gains were placed on: characteristic
    z^2 + c1 z + c0 with c0 = alpha - r (alpha - l1 l2), c1 = -(1 + alpha -
    r (alpha - l1 l2 + (1 - l1)(1 - l2))); stable while |c0| < 1 and
    1 - c1 + c0 > 0.
    """
    l1, l2 = poles
    p_term, i_term = alpha - l1 * l2, (1.0 - l1) * (1.0 - l2)
    return min((1.0 + alpha) / p_term, (2.0 + 2.0 * alpha) / (2.0 * p_term + i_term))


def holds(trace, rows: np.ndarray, floor: float, scale: float,
          offset: float) -> Tuple[List[float], List[Dict[str, float]]]:
    """Return the step overshoots [%] and one dict of figures per hold's last WINDOW s."""
    t = trace.time - trace.time[0]
    steps = step_metrics(trace.time, trace.reference, trace.force, min_step=1.0, min_band=0.05)
    overshoot = [s.overshoot for s in steps]
    rt = rows[:, _F['stamp']] - trace.time[0] if len(rows) else np.zeros(0)
    out = []
    for i, level in enumerate(LEVELS):
        m = (t >= (i + 1) * HOLD - WINDOW) & (t < (i + 1) * HOLD)
        rm = (rt >= (i + 1) * HOLD - WINDOW) & (rt < (i + 1) * HOLD)
        current = trace.current[m]
        slope = rows[rm, _F['slope']] if len(rows) else np.array([math.nan])
        kp = rows[rm, _F['kp']] if len(rows) else np.array([math.nan])
        mean_i = float(np.mean(current))
        dp_di = 2.0 * (mean_i - offset) / (scale * scale)        # p = ((I - off)/scale)^2
        out.append({
            'level': level,
            'mean_abs_e': float(np.mean(np.abs(trace.reference[m] - trace.force[m]))),
            'ripple': float(np.ptp(trace.force[m])),
            'swing': float(np.ptp(current)),
            'i_lo': float(np.min(current)), 'i_hi': float(np.max(current)),
            'slope_hi': float(np.nanmax(slope)) if np.any(np.isfinite(slope)) else math.nan,
            'floored': float(np.mean(slope < floor)) if len(slope) else math.nan,
            'kp_a': float(np.nanmax(kp)) / dp_di if dp_di > 0 else math.nan,
            'period': _period(trace.reference[m] - trace.force[m], trace.time[m]),
        })
    return overshoot, out


def _period(error: np.ndarray, t: np.ndarray) -> float:
    """Return the mean period [s] of the error's sign changes (two per cycle), NaN if < 4."""
    sign = np.sign(error)
    sign = sign[sign != 0]
    idx = np.flatnonzero(np.diff(sign) != 0)
    if len(idx) < 4:
        return math.nan
    return float(2.0 * (t[-1] - t[0]) / len(idx))


def run(name: str, params: Dict[str, object], plant, rows_out: Optional[list] = None) -> None:
    """Run the levels on ``plant`` with controller ``params``; print one row per hold."""
    controller = LoopController.from_parameters(params)
    rows = Rows()
    start = time.perf_counter()
    result = run_loop(controller, plant, Waveform('steps', levels=LEVELS, period=HOLD),
                      HOLD * len(LEVELS), bag=rows)
    config = controller.config
    floor = getattr(config, 'slope_floor', math.nan)
    model = config.model
    overshoot, figures = holds(result.trace, np.asarray(rows.rows), floor,
                               model.current_scale, model.current_offset)
    steps = ['–'] + [f'{o:.1f}' for o in overshoot]
    for step, f in zip(steps, figures):
        print(f"| {name} | {f['level']:.1f} | {step} | {f['mean_abs_e']:.3f} | "
              f"{f['ripple']:.3f} | {f['swing']:.3f} ({f['i_lo']:.2f}–{f['i_hi']:.2f}) | "
              f"{f['period']:.1f} | {f['slope_hi']:.1f} | {100 * f['floored']:.0f} | "
              f"{f['kp_a']:.2f} |")
    if result.failure:
        print(f'| {name} | stopped: {result.failure} |')
    if rows_out is not None:
        rows_out.append((name, time.perf_counter() - start))


def main() -> None:
    """Run the plants and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--steep', default='1,2,4,6,8',
                        help='steepness factors of the stretched-model plant')
    parser.add_argument('--reversible', default='0.5,1',
                        help='shares of relay mass moved to the reversible ramp (with x1, x2, x4)')
    parser.add_argument('--wires', action='store_true',
                        help='also record, identify and control the wires of the issue')
    parser.add_argument('--before', action='store_true',
                        help='the law before the hold bound (gains on the local slope always)')
    parser.add_argument('-p', action='append', default=[], metavar='NAME:=VALUE',
                        help='override a parameter of the hysteresis controller')
    args = parser.parse_args()
    overrides = benchlib.parse_overrides(args.p)
    if args.before:
        hysteresis_control.HOLD_TAUS = 1e12
    shipped = {**load_params_file(FLEXINOL_FILE), **overrides}
    model = LoopController.from_parameters(shipped).config.model
    alpha = model.alpha
    poles = tuple(shipped.get('poles', (0.8, 0.8)))
    print(f'steepest major-branch slope of the model {peak_branch_slope(model):.1f} N/θ, '
          f'slope_floor {shipped.get("slope_floor", 10.0)}')
    print(f'thermal pole {alpha:.4f}, poles {list(poles)}: a first-order wire whose '
          f'slope is r x the slope the gains were placed on is unstable for '
          f'r > {jury_limit(alpha, poles):.2f}')
    print()
    print('| plant | level N | overshoot % | mean abs e N | ripple N p-p | current swing A p-p '
          '| period s | slope max N/θ | slope < slope_floor % | kp max A/N |')
    print('|---|---:|---:|---:|---:|---|---:|---:|---:|---:|')
    run('flexinol_ht', shipped, WirePlant('flexinol_ht', seed=0))
    mid = 0.5 * (min(LEVELS) + max(LEVELS))
    centre = model.theta_for_force(model.initial_state(0.0), mid)
    for steepness in (float(s) for s in args.steep.split(',') if s):
        run(f'steep x{steepness:g}', shipped, SteepPlant(model, steepness, centre))
    for share in (float(s) for s in args.reversible.split(',') if s):
        plant_model = reversible_share(model, share)
        for steepness in (1.0, 2.0, 4.0):
            run(f'reversible {share:g}, x{steepness:g}', shipped,
                SteepPlant(plant_model, steepness, centre))
    if args.wires:
        for stiffness in (5e4, 1e4, 3e3):
            wire = TrialWire(f'k {stiffness:g}', {'series_stiffness': stiffness,
                                                  'noise_std': GRAM_FORCE}, 0)
            span = force_span(wire.params)
            fit, validation = record(wire, 0), record(wire, 1)
            force, current = fit.main_part()
            comparison = compare(force, current, fit.period, 'auto',
                                 validation_bag=(*validation.main_part(), 'seed 1'))
            params = {**trial_parameters(comparison, 'hysteresis', span), **overrides}
            run(f'wire k={stiffness:g} N/m', params,
                WirePlant('flexinol_ht', seed=7, overrides=wire.overrides))


if __name__ == '__main__':
    main()
