"""
Cross-check the shipped simulator models with an independent fit.

    python bench/fit_sim_models.py [--preset paper_rig] [--seed 1] [--out DIR] [--check]

``config/sim_tvp.yaml`` and ``config/sim_linear.yaml`` are written by
``identify`` (``tools/regenerate_sim_models.sh``: SRIV and the SDP/TVP
estimate on an ``excite`` bag of ``sim_plant``).  This script fits the same
model forms another way, so that a fault in ``identify`` would show as a
disagreement: the paper's identification experiment (a pseudo-random
multi-level current through 0-0.4 A, 20 Hz, 4047 samples, its own seed) on
the preset, plain least squares refined on the simulation (output) error,
and then the steady-state force of its TVP model against the shipped one's.

- linear: the paper's eq. (6), y[k+1] = -a1 y[k] + b1 u[k], on data normalised
  as its eqs. (1)-(2) (u = normalised current);
- TVP: the paper's eq. (8), a1(chi) = c0 + c1 chi, chi = sqrt(y), with y in gf
  above the lowest force and u = I [mA] or I^2 [mA^2], whichever fits better.

``--out DIR`` writes its two fits as controller parameter files there;
``--check`` also runs identify's pipeline on excite's sequence and a
4 -> 8 N closed-loop step with the shipped files (or those of ``--out``).
"""
import argparse
from dataclasses import dataclass
import os
import sys
import textwrap
from typing import List, Sequence

import numpy as np
from scipy.optimize import least_squares

from sma_control.core.gains import pole_placement_gains
from sma_control.core.model import TvpModel
from sma_control.core.units import GRAM_FORCE
from sma_control.ident.sriv import rt2
from sma_hw.plant.characterize import (fit_first_order, prs_current, run_open_loop, settle,
                                       SAMPLE_TIME)
from sma_hw.plant.presets import preset
from sma_hw.plant.wire import SmaWire

POLES = (0.8, 0.8)
CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config')


@dataclass(frozen=True)
class TvpFit:
    """y[k+1] = -(c0 + c1 sqrt(y[k])) y[k] + b1 u[k] and its simulation R_T^2."""

    c0: float
    c1: float
    b1: float
    r2: float
    r2_one_step: float


def simulate_tvp(theta: Sequence[float], y0: float, u: np.ndarray) -> np.ndarray:
    """Run the TVP model (c0, c1, b1) from y0 on the input u; a diverged run gives 1e9."""
    c0, c1, b1 = (float(t) for t in theta)
    return np.nan_to_num(TvpModel(b1, (c0, c1)).simulate_output(u, y0=y0), nan=1e9)


def fit_tvp(y: np.ndarray, u: np.ndarray) -> TvpFit:
    """Least squares on the one-step regression, then refined on simulation error."""
    chi = np.sqrt(np.maximum(y[:-1], 0.0))
    phi = np.column_stack([-y[:-1], -chi * y[:-1], u[:-1]])
    theta0, *_ = np.linalg.lstsq(phi, y[1:], rcond=None)
    result = least_squares(lambda th: simulate_tvp(th, y[0], u) - y, theta0,
                           x_scale=np.abs(theta0) + 1e-12)
    c0, c1, b1 = result.x
    one_step = TvpModel(b1, (c0, c1)).one_step_output(y, u)[1:]
    return TvpFit(float(c0), float(c1), float(b1),
                  rt2(y, simulate_tvp(result.x, y[0], u)),
                  rt2(y[1:], one_step))


def yaml_float(value: float) -> str:
    """Format a double so that every YAML parser (PyYAML's 1.1 too) reads a float."""
    text = f'{float(value):.9g}'
    mantissa, _, exponent = text.partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return mantissa + ('e' + exponent if exponent else '')


def yaml_file(header: List[str], model: dict) -> str:
    """Build a controller --params-file: commented header, then controller/ros__parameters."""
    lines = []
    for h in header:
        lines += ['# ' + w for w in textwrap.wrap(h, 95, subsequent_indent='  ')]
    lines += ['/**/controller:', '  ros__parameters:', '    model:']
    for key in ('b1', 'a1', 'force_offset', 'force_scale', 'current_offset',
                'current_scale', 'input'):
        value = model[key]
        if isinstance(value, (list, tuple)):
            text = '[' + ', '.join(yaml_float(v) for v in value) + ']'
        elif isinstance(value, str):
            text = value
        else:
            text = yaml_float(value)
        lines.append(f'      {key}: {text}')
    lines.append(f'    poles: [{POLES[0]}, {POLES[1]}]')
    lines.append('    current_limits: [0.0, 0.4]')
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    """Run the experiment, fit both models, print them and write the two files."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--preset', default='paper_rig')
    parser.add_argument('--seed', type=int, default=1, help='PRS and noise seed of the fit data')
    parser.add_argument('--out', default=None,
                        help='folder to write the two fits into (default: write nothing)')
    parser.add_argument('--check', action='store_true',
                        help="also run identify's SRIV/TVP pipeline on excite's default sequence "
                        'and a 4 -> 8 N closed-loop step with the written files')
    args = parser.parse_args(argv)

    params = preset(args.preset)
    current = np.array(prs_current(seed=args.seed, max_current=params.max_current))
    force = run_open_loop(params, current, seed=args.seed)
    check_current = np.array(prs_current(seed=args.seed + 100, max_current=params.max_current))
    check_force = run_open_loop(params, check_current, seed=args.seed + 100)
    f_min, f_max = float(force.min()), float(force.max())
    i_min, i_max = float(current.min()), float(current.max())
    source = (f'{args.preset} preset, PRS seed {args.seed}: {len(force)} samples at '
              f'{1 / SAMPLE_TIME:g} Hz, {i_min:g}-{i_max:g} A, {f_min:.3f}-{f_max:.3f} N')
    print('data:', source)

    # --- linear, normalised (paper eqs. 1, 2 and 6) -------------------------------------
    def norm(f, i):
        return (f - f_min) / (f_max - f_min), (i - i_min) / (i_max - i_min)

    y_n, u_n = norm(force, current)
    lin = fit_first_order(y_n, u_n)
    lin_sq = fit_first_order(y_n, u_n ** 2)
    cy, cu = norm(check_force, check_current)
    sim_check = TvpModel(lin.b1, (lin.a1,)).simulate_output(cu, y0=cy[0])
    kp_lin, ki_lin = pole_placement_gains(np.array([lin.a1]), lin.b1, POLES)
    print(f'linear (u = I normalised): a1 = {lin.a1:.5f}, b1 = {lin.b1:.5f}, R_T^2 = {lin.r2:.3f}'
          f' (fresh data: {rt2(cy, sim_check):.3f}); with u = I^2: R_T^2 = '
          f'{lin_sq.r2:.3f}; kp = {kp_lin[0]:.3f}, kI = {ki_lin:.3f}')

    # --- TVP, y in gf above the lowest force --------------------------------------------
    y_gf = (force - f_min) / GRAM_FORCE
    check_gf = (check_force - f_min) / GRAM_FORCE
    candidates = {}
    for name, u, u_check in (('current', current / 1e-3, check_current / 1e-3),
                             ('current_squared', (current / 1e-3) ** 2,
                              (check_current / 1e-3) ** 2)):
        fit = fit_tvp(y_gf, u)
        fresh = rt2(check_gf, simulate_tvp((fit.c0, fit.c1, fit.b1), check_gf[0], u_check))
        candidates[name] = (fit, fresh)
        print(f'TVP u = {name}: c0 = {fit.c0:.6g}, c1 = {fit.c1:.4g}, b1 = {fit.b1:.4g}, '
              f'R_T^2 simulation {fit.r2:.3f} (fresh data {fresh:.3f}), one-step '
              f'{fit.r2_one_step:.4f}')
    chosen = max(candidates, key=lambda k: candidates[k][0].r2)
    tvp, tvp_fresh = candidates[chosen]
    other = 'current' if chosen == 'current_squared' else 'current_squared'
    y_range = np.linspace(0.0, y_gf.max(), 200)
    kp, ki = pole_placement_gains(tvp.c0 + tvp.c1 * np.sqrt(y_range), tvp.b1, POLES)
    print(f'chosen TVP input: {chosen}; over y = 0-{y_gf.max():.0f} gf: kp = {kp.min():.5g}'
          f'-{kp.max():.5g}, kI = {ki:.5g}')
    if not (kp.min() > 0 and ki > 0 and kp_lin[0] > 0 and ki_lin > 0):
        print('error: a fitted model gives non-positive PI gains; files not written',
              file=sys.stderr)
        return 1

    regenerate = ('Written by python bench/fit_sim_models.py --out (a cross-check); the '
                  'shipped files come from identify: tools/regenerate_sim_models.sh.')
    lin_header = [
        'Fixed-gain (linear) PI model of the SIMULATED rig (sim_plant, ' + args.preset + ').',
        'Fitted to the simulator\'s own data: ' + source + '.',
        'Form: the paper\'s eq. (6), y[k+1] = -a1 y[k] + b1 u[k], data normalised as its',
        'eqs. (1)-(2): y = (F - F_min)/(F_max - F_min), u = (I - I_min)/(I_max - I_min),',
        'u = current (not squared), as the paper\'s linear model.',
        'Fit: least squares, refined on simulation error (output error).',
        f'R_T^2 (simulation, eq. 4) = {lin.r2:.3f} on the fit data, '
        f'{rt2(cy, sim_check):.3f} on a fresh PRS (seed {args.seed + 100});',
        f'  with u = I^2 it would be {lin_sq.r2:.3f}.',
        f'Gains at poles {POLES}: kp = {kp_lin[0]:.4g}, kI = {ki_lin:.4g} (normalised units), '
        'both > 0.',
        regenerate,
    ]
    lin_model = dict(b1=lin.b1, a1=[lin.a1], force_offset=f_min, force_scale=f_max - f_min,
                     current_offset=i_min, current_scale=i_max - i_min, input='current')
    unit = 'mA^2' if chosen == 'current_squared' else 'mA'
    tvp_header = [
        'Gain-scheduled PI model (TVP) of the SIMULATED rig (sim_plant, ' + args.preset + ').',
        'Fitted to the simulator\'s own data: ' + source + '.',
        'Form: the paper\'s eq. (8), y[k+1] = -a1(chi) y[k] + b1 u[k], a1 = c0 + c1 chi,',
        f'chi = sqrt(y), y = (F - F_min) / {GRAM_FORCE:g} N (gf above the lowest force),',
        f'u = {"(I / 1 mA)^2" if chosen == "current_squared" else "I / 1 mA"} [{unit}].',
        f'Input {chosen} chosen: it fits better (simulation R_T^2 {tvp.r2:.3f} against '
        f'{candidates[other][0].r2:.3f} with {other}).',
        'Fit: least squares on the one-step regression, refined on simulation error.',
        f'R_T^2 (simulation) = {tvp.r2:.3f} on the fit data, {tvp_fresh:.3f} on a fresh PRS '
        f'(seed {args.seed + 100}); one-step-ahead {tvp.r2_one_step:.4f}.',
        f'Gains at poles {POLES} over y = 0-{y_gf.max():.0f} gf: kp = {kp.min():.5g}-'
        f'{kp.max():.5g}, kI = {ki:.5g}, all > 0.',
        regenerate,
    ]
    tvp_model = dict(b1=tvp.b1, a1=[tvp.c0, tvp.c1], force_offset=f_min, force_scale=GRAM_FORCE,
                     current_offset=0.0, current_scale=1e-3, input=chosen)
    outputs = {'sim_linear.yaml': yaml_file(lin_header, lin_model),
               'sim_tvp.yaml': yaml_file(tvp_header, tvp_model)}
    for name, text in outputs.items():
        if args.out is None:
            continue
        os.makedirs(args.out, exist_ok=True)
        path = os.path.join(args.out, name)
        with open(path, 'w') as f:
            f.write(text)
        print('wrote', os.path.normpath(path))
    report_shipped(tvp, chosen, f_min, check_current, check_force)
    if args.check:
        cross_check(args.preset)
        step_check(args.out)
    return 0


def steady_force_tvp(fit: TvpFit, input_name: str, f_min: float, current: float) -> float:
    """Steady force [N] of this script's TVP fit at a constant current."""
    u = (current / 1e-3) ** (2 if input_name == 'current_squared' else 1)
    y = simulate_tvp((fit.c0, fit.c1, fit.b1), 0.0, np.full(3000, u))[-1]
    return f_min + y * GRAM_FORCE


def report_shipped(fit: TvpFit, input_name: str, f_min: float, check_current: np.ndarray,
                   check_force: np.ndarray) -> None:
    """Print the shipped (identify) files' fresh-data fit, gains and steady forces."""
    from sma_control.core.parameters import config_from_parameters, load_params_file

    forces = np.linspace(f_min, float(check_force.max()), 200)
    models = {}
    for name in ('sim_tvp', 'sim_linear'):
        cfg = config_from_parameters(load_params_file(os.path.join(CONFIG, name + '.yaml')))
        m = models[name] = cfg.model
        y, u = m.units.force_to_y(check_force), m.units.current_to_u(check_current)
        fresh = rt2(y, m.simulate_output(u, y0=float(y[0])))
        kp, ki = pole_placement_gains(m.a1_of_y(m.units.force_to_y(forces)), m.b1, cfg.poles)
        print(f'shipped {name}.yaml: R_T^2 (simulation) on the fresh PRS {fresh:.3f}; over '
              f'{forces[0]:.2f}-{forces[-1]:.2f} N kp = {np.min(kp):.4g}-{np.max(kp):.4g}, '
              f'kI = {float(ki):.4g} (model units)')
    model = models['sim_tvp']
    print('steady force [N] at constant current: plant | shipped sim_tvp.yaml (identify) | '
          'this least-squares fit')
    for current in (0.1, 0.2, 0.3, 0.35, 0.4):
        plant = settle(SmaWire(preset('paper_rig')), current)
        y = model.simulate_output(np.full(3000, float(model.units.current_to_u(current))))[-1]
        print(f'  {current:.2f} A: {plant:6.3f} | {model.units.y_to_force(y):6.3f} | '
              f'{steady_force_tvp(fit, input_name, f_min, current):6.3f}')


def cross_check(name: str) -> None:
    """Identify the preset with the project's own pipeline on excite's default PRS."""
    from sma_control.ident.excitation import PrsDesign
    from sma_control.ident.pipeline import identify, Options

    current = PrsDesign().sequence()          # excite's defaults
    force = run_open_loop(preset(name), current, seed=0)
    for order in (1, 2):
        result = identify(force, current, SAMPLE_TIME, Options(a1_order=order))
        for input_name, fit in result.fits.items():
            a1, b1 = fit.linear.model.a[1], fit.linear.model.b[0]
            print(f'identify, a1 order {order}, u = {input_name}: SRIV {{1,1,1}} a1 = {a1:.4f}, '
                  f'b1 = {b1:.4g}, R_T^2 = {fit.linear.rt2:.3f}; TVP simulation R_T^2 = '
                  f'{fit.tvp_rt2_sim:.3f}, steady state up to u = '
                  f'{fit.tvp_steady_input_limit:.3g} (data: {float(np.max(fit.u)):.3g})')
        print(f'identify, a1 order {order}, chooses u = {result.chosen}')


def step_check(directory) -> None:
    """Run core + plant (no ROS) on a 4 -> 8 N step with each params file, on both presets."""
    from sma_control.core.controller import GainScheduledPI
    from sma_control.core.parameters import config_from_parameters, load_params_file
    from sma_hw.plant.presets import PRESETS

    directory = directory or CONFIG
    for file in ('sim_tvp', 'sim_linear'):
        cfg = config_from_parameters(load_params_file(os.path.join(directory, file + '.yaml')))
        for name in PRESETS:
            pi = GainScheduledPI(cfg)
            wire = SmaWire(preset(name), seed=1)
            forces, commands = [], []
            for k in range(int(80 / SAMPLE_TIME)):
                force = wire.measure()
                command = pi.step(force, 4.0 if k < 400 else 8.0).command
                wire.step(command, SAMPLE_TIME)
                forces.append(force)
                commands.append(command)
            after = np.array(forces[400:])
            limit = np.array(commands[400:])
            outside = np.nonzero(np.abs(after - 8.0) > 0.16)[0]
            settle = (outside[-1] + 1) * SAMPLE_TIME if len(outside) else 0.0
            print(f'step 4 -> 8 N, {file} on {name}: overshoot '
                  f'{(after.max() - 8.0) / 4.0 * 100:.1f} %, 2 % settling {settle:.2f} s, '
                  f'last 10 s mean error {np.mean(8.0 - after[-200:]):.3f} N, at a current '
                  f'limit {np.mean((limit <= 0.0) | (limit >= 0.4)) * 100:.0f} % of samples')


if __name__ == '__main__':
    sys.exit(main())
