"""
Measure a plant preset the way one would measure a rig, and print the figures.

    python -m sma_hw.plant.characterize [preset ...]

Prints the preload, the steady force on the heating and the cooling branch
at 0..0.4 A, 63 % rise times of mid-range steps, the hysteresis width, how
well first-order models fit a PRS identification experiment (R_T^2, the
paper's eq. 4, in simulation) and how many 20 Hz samples per second the
simulator runs.  The same functions calibrate the presets and feed
bench/fit_sim_models.py, so the figures of docs/simulated-wire.md and the fitted controller
models come from one code path.
"""
from dataclasses import dataclass
import sys
import time
from typing import List, Optional, Sequence, Tuple

import numpy as np
from scipy.optimize import least_squares

from sma_control.core.units import GRAM_FORCE
from sma_control.ident.excitation import prs_levels
from sma_control.core.model import TvpModel
from sma_control.ident.sriv import rt2
from sma_hw.plant.families import DEFAULT_FAMILY, family_of, make_wire
from sma_hw.plant.params import WireParams
from sma_hw.plant.presets import preset, PRESETS
from sma_hw.plant.wire import SmaWire

SAMPLE_TIME = 0.05            # s, the paper's 20 Hz
PRS_SAMPLES = 4047            # the paper's data set length
SWEEP_CURRENTS = tuple(round(0.025 * k, 3) for k in range(17))   # 0 .. 0.4 A


def settle(wire: SmaWire, current: float, seconds: float = 60.0) -> float:
    """Hold ``current`` until the wire is steady; return the true tension [N]."""
    for _ in range(int(round(seconds / SAMPLE_TIME))):
        wire.step(current, SAMPLE_TIME)
    return wire.tension


def branch_sweep(params: WireParams, currents: Sequence[float] = SWEEP_CURRENTS,
                 seconds: float = 60.0,
                 physics: str = DEFAULT_FAMILY) -> Tuple[List[float], List[float]]:
    """Steady tension at each current going up from cold, then coming back down."""
    wire = make_wire(physics, params)
    heating = [settle(wire, i, seconds) for i in currents]
    cooling = [settle(wire, i, seconds) for i in reversed(currents)]
    return heating, cooling[::-1]


def rise_time(params: WireParams, i_from: float, i_to: float, settle_s: float = 60.0,
              limit_s: float = 120.0, physics: str = DEFAULT_FAMILY) -> float:
    """
    Return the 63 % time [s] of the tension after a current step from steady ``i_from``.

    The start is approached from cold (the heating branch), as a rig is used;
    NaN if the step moves the tension by less than 0.05 N.
    """
    wire = make_wire(physics, params)
    start = settle(wire, i_from, settle_s)
    trace = []
    for _ in range(int(round(limit_s / SAMPLE_TIME))):
        wire.step(i_to, SAMPLE_TIME)
        trace.append(wire.tension)
    end = trace[-1]
    if abs(end - start) < 0.05:
        return float('nan')   # the step does not move the tension: no time constant
    target = start + 0.632 * (end - start)
    previous = start
    for k, value in enumerate(trace):
        if (value - target) * (end - start) >= 0.0:
            frac = (target - previous) / (value - previous) if value != previous else 1.0
            return (k + frac) * SAMPLE_TIME
        previous = value
    return float('inf')


def fastest_step(params: WireParams, low: float = 4.0, high: float = 8.0,
                 physics: str = DEFAULT_FAMILY) -> float:
    """
    Return the time [s] the tension takes from ``low`` to ``high`` N at full current.

    Heating from cold passes through the same states as a steady hold at
    ``low`` on the heating branch (the tension is a function of temperature
    there), so this is the fastest possible step of any controller.
    """
    wire = make_wire(physics, params)
    crossed = None
    for k in range(int(120 / SAMPLE_TIME)):
        wire.step(params.max_current, SAMPLE_TIME)
        if crossed is None and wire.tension >= low:
            crossed = k
        if wire.tension >= high:
            return (k - crossed) * SAMPLE_TIME
    return float('inf')


def prs_current(n: int = PRS_SAMPLES, seed: int = 1, max_current: float = 0.4,
                levels: int = 9, hold: Tuple[float, float] = (1.0, 6.0)) -> List[float]:
    """
    Return a pseudo-random multi-level current [A] through the whole range (paper, Fig. 3).

    ``excite``'s PRS (``sma_control.ident.excitation``) over ``levels``
    evenly spaced in [0, max_current], each held for a random ``hold`` s
    (1-6 s: long enough to reach the wire's steady states, short enough to
    excite the dynamics), at the 20 Hz of ``SAMPLE_TIME``.
    """
    values = [max_current * k / (levels - 1) for k in range(levels)]
    hold_min, hold_max = (int(round(h / SAMPLE_TIME)) for h in hold)
    return prs_levels(n, values, hold_min, hold_max, seed).tolist()


def run_open_loop(params: WireParams, currents: Sequence[float], seed: int = 0,
                  warmup_s: float = 10.0, period: float = SAMPLE_TIME,
                  physics: str = DEFAULT_FAMILY) -> np.ndarray:
    """Measured force [N] at each sample; current[k] acts between samples k and k+1."""
    wire = make_wire(physics, params, seed=seed)
    settle(wire, 0.0, warmup_s)
    forces = np.empty(len(currents))
    for k, current in enumerate(currents):
        forces[k] = wire.measure()
        wire.step(current, period)
    return forces


@dataclass(frozen=True)
class FirstOrderFit:
    """y[k+1] = -a1 y[k] + b1 u[k], fitted on simulation error (output error)."""

    a1: float
    b1: float
    r2: float


def fit_first_order(y: np.ndarray, u: np.ndarray) -> FirstOrderFit:
    """Output-error fit of the paper's model {1, 1, 1}, started from least squares."""
    phi = np.column_stack([-y[:-1], u[:-1]])
    theta0, *_ = np.linalg.lstsq(phi, y[1:], rcond=None)

    def simulate(theta: np.ndarray) -> np.ndarray:
        a1, b1 = theta
        return TvpModel(b1, (a1,)).simulate_output(u, y0=y[0])

    a1_start = float(np.clip(theta0[0], -0.9999, 0.0))
    result = least_squares(lambda th: simulate(th) - y, [a1_start, theta0[1]],
                           bounds=([-0.99999, -np.inf], [0.99999, np.inf]))
    a1, b1 = result.x
    return FirstOrderFit(float(a1), float(b1), rt2(y, simulate(result.x)))


PrsFit = Tuple[FirstOrderFit, np.ndarray, np.ndarray]


def normalised_prs_fit(params: WireParams, seed: int = 1,
                       physics: str = DEFAULT_FAMILY) -> PrsFit:
    """Run the PRS experiment, normalise it as the paper's eqs. (1)-(2), fit {1, 1, 1}."""
    current = np.array(prs_current(seed=seed, max_current=params.max_current))
    force = run_open_loop(params, current, seed=seed, physics=physics)
    y = (force - force.min()) / (force.max() - force.min())
    u = (current - current.min()) / (current.max() - current.min())
    return fit_first_order(y, u), force, current


def samples_per_second(params: WireParams, n: int = 20000,
                       physics: str = DEFAULT_FAMILY) -> float:
    """Count simulated 20 Hz samples (step + measure) per wall-clock second, on this core."""
    wire = make_wire(physics, params)
    currents = prs_current(n=n, seed=7, max_current=params.max_current)
    start = time.perf_counter()
    for current in currents:
        wire.step(current, SAMPLE_TIME)
        wire.measure()
    return n / (time.perf_counter() - start)


def hysteresis(heating: Sequence[float], cooling: Sequence[float],
               currents: Sequence[float] = SWEEP_CURRENTS) -> Tuple[float, float]:
    """Largest cooling-minus-heating tension [N], and the current [A] where it occurs."""
    gaps = [c - h for h, c in zip(heating, cooling)]
    k = int(np.argmax(gaps))
    return gaps[k], currents[k]


def onset_current(forces: Sequence[float], base: float, currents: Sequence[float],
                  threshold: float = 0.1) -> Optional[float]:
    """Lowest swept current whose steady tension is ``threshold`` N above ``base``."""
    for current, force in zip(currents, forces):
        if force - base > threshold:
            return current
    return None


def report(name: str) -> None:
    """Print every figure of one preset."""
    params = preset(name)
    physics = family_of(name)
    family = '' if physics == DEFAULT_FAMILY else f' ({physics} physics)'
    print(f'== preset {name}{family} ==')
    print(f'thermal time constant rho*c*d/(4h): {params.thermal_time_constant:.2f} s '
          f'(h = {params.heat_transfer:g} W/m^2K), wire resistance '
          f'{params.resistance(1.0):.2f}-{params.resistance(0.0):.2f} ohm')
    heating, cooling = branch_sweep(params, physics=physics)
    base = heating[0]
    hot = make_wire(physics, params)
    settle(hot, params.max_current)
    print(f'at {params.max_current:g} A steady: {hot.temperature:.1f} degC, martensite '
          f'{hot.martensite:.3f}, stress {hot.stress / 1e6:.0f} MPa, {hot.resistance:.2f} ohm')
    print(f'transformation (zero stress): A_s {params.austenite_start:g}, A_f '
          f'{params.austenite_finish:g}, M_s {params.martensite_start:g}, M_f '
          f'{params.martensite_finish:g} degC; hysteresis A_f - M_s = '
          f'{params.austenite_finish - params.martensite_start:g} K at the top, '
          f'{params.austenite_start - params.martensite_finish:g} K at the bottom')
    print(f'preload at 0 A: {base:.3f} N ({base / GRAM_FORCE:.0f} gf)')
    print('current [A]  heating [N] (gf)   cooling [N] (gf)   cooling-heating [N]')
    for i, h, c in zip(SWEEP_CURRENTS, heating, cooling):
        print(f'  {i:5.3f}    {h:7.3f} ({h / GRAM_FORCE:5.0f})  {c:7.3f} ({c / GRAM_FORCE:5.0f})'
              f'   {c - h:7.3f}')
    gap, at = hysteresis(heating, cooling)
    on = onset_current(heating, base, SWEEP_CURRENTS)
    held = onset_current(cooling, base, SWEEP_CURRENTS)
    print(f'hysteresis: widest {gap:.3f} N at {at:.3f} A; heating from cold, the tension '
          f'leaves the preload (+0.1 N) at {on} A; cooling from {params.max_current:g} A, '
          f'it stays 0.1 N above the preload down to {held} A')
    for i_from, i_to in ((0.2, 0.3), (0.25, 0.35), (0.3, 0.4), (0.3, 0.2)):
        print(f'63% rise time {i_from:.2f} -> {i_to:.2f} A: '
              f'{rise_time(params, i_from, i_to, physics=physics):.2f} s')
    print(f'fastest 4 -> 8 N step (0.4 A throughout): '
          f'{fastest_step(params, physics=physics):.2f} s')
    fit, force, _ = normalised_prs_fit(params, physics=physics)
    print(f'PRS experiment ({PRS_SAMPLES} samples at 20 Hz, {force.min():.2f}..'
          f'{force.max():.2f} N): first-order fit a1 = {fit.a1:.4f}, b1 = {fit.b1:.4f} '
          f'(normalised), R_T^2 = {fit.r2:.3f}, time constant '
          f'{-SAMPLE_TIME / np.log(-fit.a1):.2f} s')
    print(f'speed: {samples_per_second(params, physics=physics):.0f} simulated 20 Hz '
          'samples/s')


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Characterise the presets named on the command line (default: the cosine family's)."""
    names = list(argv if argv is not None else sys.argv[1:]) or list(PRESETS)
    for name in names:
        report(name)
    return 0


if __name__ == '__main__':
    sys.exit(main())
