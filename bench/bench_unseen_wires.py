"""
Wires the package was never tuned on: record, identify and control each, in one process.

    python bench/bench_unseen_wires.py [--wires 8] [--first-seed 1] [--csv FILE]
        [--physics cosine,sublayer] [--load-path any|load_cell] [--presets NAME,...]
        [-p NAME:=VALUE ...]

Each wire is ``sma_loop.wire_trial.random_wire(seed, physics)`` for each
physics family of ``--physics`` (the family's datasheet wire with its
transformation temperatures, heat loss, preload, length and load-path
stiffness, 1e3-4e5 N/m, drawn at random; rated ``wire_rating``: 0.4 A,
or the least more at which the rig's heating watch answers); each trial
records ``excite -p design:=auto`` twice (seeds 0 and 1), identifies
``model:=auto`` on the first validated on the second, and runs the
linear, TVP and hysteresis controllers identify would write on the demo's
shapes scaled to the wire's range, and on
``holds`` (the issue-19 reference 4 -> 8 -> 5 -> 6.5 N mapped onto the
wire's range, 60 s a level).  Prints one row per wire (family,
stiffness, range, hysteresis gap, validation R_T^2 of each kind, the kind
``auto`` writes), one row per controller pooled over the wires
(``--presets sublayer_ht,bias_spring``: those presets as they are, after
the drawn wires; ``--wires 0`` for the presets only), per-wire
RMS errors, and per wire and controller the holds (``sma_loop.holds``):
worst overshoot into a hold, and over the last 20 s of each hold the worst
mean |e|, force ripple p-p and current swing p-p; then the same pooled per
family and controller.  ``-p`` overrides a parameter of the hysteresis
controller (e.g. ``-p tracking_poles:=[0.4,0.5]``), to try a variant.  Not
a test: it prints.  Pure python, no DDS.
"""
import argparse
import csv
import math
import time
from typing import Dict, List, Optional

import numpy as np

import benchlib  # noqa: I100 - the shared bench helpers
from sma_hw.plant.characterize import branch_sweep
from sma_loop.holds import Hold
from sma_loop.wire_trial import (CONTROLLERS, LOAD_PATHS, random_wire, run_trial, TrialError,
                                 TrialResult, TrialWire)


def _gap(result: TrialResult) -> float:
    rating = result.wire.max_current        # 16 stairs of 0.025 A for a 0.4 A wire
    heating, cooling = branch_sweep(result.wire.params,
                                    tuple(round(rating * k / 16, 4) for k in range(17)),
                                    seconds=40.0, physics=result.wire.physics)
    return max(abs(h - c) for h, c in zip(heating, cooling))


def _f(value: float, fmt: str = '{:.3f}') -> str:
    return '–' if value is None or (isinstance(value, float) and math.isnan(value)) \
        else fmt.format(value)


def _worst(hold_list: List[Hold], attr: str) -> float:
    values = [getattr(h, attr) for h in hold_list if not math.isnan(getattr(h, attr))]
    return max(values) if values else float('nan')


def _holds_cell(hold_list: Optional[List[Hold]]) -> str:
    if not hold_list:
        return 'refused'
    return ' / '.join(_f(_worst(hold_list, a), fmt) for a, fmt in (
        ('overshoot', '{:.1f}%'), ('mean_abs_error', '{:.3f}'), ('ripple', '{:.3f}'),
        ('current_swing', '{:.3f} A')))


def main() -> None:
    """Run the trials and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--wires', type=int, default=8)
    parser.add_argument('--first-seed', type=int, default=1)
    parser.add_argument('--csv', default='', help='also write every score row to this file')
    parser.add_argument('--physics', default='cosine,sublayer',
                        help='physics families to draw wires from, comma-separated')
    parser.add_argument('--presets', default='',
                        help='also run these presets as they are, comma-separated')
    parser.add_argument('--load-path', default='any', choices=LOAD_PATHS,
                        help="any: 1e3-4e5 N/m log-uniform; load_cell: 1.2e5-4e5 N/m, "
                        'the draw before soft load paths')
    parser.add_argument('-p', action='append', default=[], metavar='NAME:=VALUE',
                        help='override a parameter of the hysteresis controller')
    args = parser.parse_args()
    overrides = {'hysteresis': benchlib.parse_overrides(args.p)}
    families = [f for f in args.physics.split(',') if f]
    results: List[TrialResult] = []
    stopped: List[str] = []
    print('| wire | physics | k N/m | rated A | range N | gap N | R_T^2 linear | R_T^2 tvp | '
          'R_T^2 hysteresis | auto writes | refused | s |')
    print('|---|---|---:|---:|---|---:|---:|---:|---:|---|---|---:|')
    drawn = [(f, s) for f in families
             for s in range(args.first_seed, args.first_seed + args.wires)]
    named = [(None, name) for name in args.presets.split(',') if name]
    for physics, seed in drawn + named:
        start = time.perf_counter()
        if physics is None:
            wire = TrialWire.of_preset(seed)
            physics = wire.physics
        else:
            wire = random_wire(seed, physics, args.load_path)
        try:
            result = run_trial(wire, overrides=overrides)
        except TrialError as exc:          # e.g. excite stopped by the rig's heating watch
            stopped.append(f'{wire.name} ({physics}, k {wire.params.series_stiffness:.3g}'
                           f' N/m): {exc}')
            print(f'| {wire.name} | {physics} | {wire.params.series_stiffness:.3g} | '
                  f'{wire.max_current:.2f} | stopped: {exc} |', flush=True)
            continue
        elapsed = time.perf_counter() - start
        results.append(result)
        comp = result.comparison
        refused = sorted({kind for (kind, _), why in result.failures.items()
                          if why.startswith('refused')})
        print(f'| {result.wire.name} | {physics} | '
              f'{result.wire.params.series_stiffness:.3g} | '
              f'{result.wire.max_current:.2f} | '
              f'{result.span[0]:.2f}–{result.span[1]:.2f} | '
              f'{_gap(result):.2f} | '
              + ' | '.join(_f(comp.results[k].validation_rt2, '{:.4f}')
                           for k in ('linear', 'tvp', 'hysteresis'))
              + f' | {comp.chosen} | {", ".join(refused) or "none"} | {elapsed:.1f} |',
              flush=True)
    print()
    print(f'Trials stopped before control: {len(stopped)} of {len(results) + len(stopped)}')
    for line in stopped:
        print(f'- {line}')
    print()
    print('Pooled over the wires (a refused controller counts no runs):')
    print()
    print('| controller | wires run | steps settled | worst overshoot % | mean settle s | '
          'RMS steps N | RMS random N | RMS sine N | RMS triangle N | peak A | faults |')
    print('|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|')
    for kind in CONTROLLERS:
        scores = [s for r in results for (k, _), s in r.scores.items() if k == kind]
        wires = sum(1 for r in results if any(k == kind for (k, _) in r.scores))
        if not scores:
            print(f'| {kind} | 0 | – | – | – | – | – | – | – | – | – |')
            continue
        steps = [s for s in scores if s.settled != '-' and s.trajectory != 'holds']
        settled = sum(int(s.settled.split('/')[0]) for s in steps)
        total = sum(int(s.settled.split('/')[1]) for s in steps)
        rms: Dict[str, float] = {}
        for name in ('steps', 'random_steps', 'sine_0.05Hz', 'triangle'):
            rms[name] = float(np.mean([s.rms_error for s in scores if s.trajectory == name]))
        faults = sum(r.control_faults for r in results)
        print(f'| {kind} | {wires} | {settled}/{total} | '
              f'{max(s.overshoot for s in steps):.1f} | '
              f'{np.nanmean([s.settling_time for s in steps]):.2f} | '
              + ' | '.join(f'{rms[n]:.3f}' for n in rms)
              + f' | {max(s.peak_current for s in scores):.3f} | {faults} |')
    print()
    print('RMS error [N] per wire (sine 0.05 Hz / triangle):')
    print()
    print('| wire | ' + ' | '.join(CONTROLLERS) + ' |')
    print('|---|' + '---:|' * len(CONTROLLERS))
    for r in results:
        cells = []
        for kind in CONTROLLERS:
            sine, tri = r.scores.get((kind, 'sine_0.05Hz')), r.scores.get((kind, 'triangle'))
            cells.append(f'{sine.rms_error:.3f} / {tri.rms_error:.3f}' if sine and tri
                         else 'refused')
        print(f'| {r.wire.name} | ' + ' | '.join(cells) + ' |')
    print()
    print('Holds (4 -> 8 -> 5 -> 6.5 N mapped onto each wire, 60 s a level): worst '
          'overshoot %; over the last 20 s of each hold, worst mean |e| N, ripple N p-p, '
          'current swing A p-p:')
    print()
    print('| wire | physics | ' + ' | '.join(CONTROLLERS) + ' |')
    print('|---|---|' + '---|' * len(CONTROLLERS))
    for r in results:
        print(f'| {r.wire.name} | {r.wire.physics} | '
              + ' | '.join(_holds_cell(r.holds.get(k)) for k in CONTROLLERS) + ' |')
    print()
    print('Holds pooled per family: worst over the wires (median in brackets):')
    print()
    print('| physics | controller | wires | overshoot % | mean abs e N | ripple N | '
          'current swing A |')
    print('|---|---|---:|---:|---:|---:|---:|')
    for physics in dict.fromkeys(families + [r.wire.physics for r in results]):
        for kind in CONTROLLERS:
            per_wire = [r.holds[kind] for r in results
                        if r.wire.physics == physics and r.holds.get(kind)]
            if not per_wire:
                print(f'| {physics} | {kind} | 0 | – | – | – | – |')
                continue
            cells = []
            for attr in ('overshoot', 'mean_abs_error', 'ripple', 'current_swing'):
                worst = [_worst(h, attr) for h in per_wire]
                cells.append(f'{max(worst):.3g} ({float(np.median(worst)):.3g})')
            print(f'| {physics} | {kind} | {len(per_wire)} | ' + ' | '.join(cells) + ' |')
    if args.csv:
        with open(args.csv, 'w', newline='') as f:
            writer = csv.writer(f)
            writer.writerow(['wire', 'controller', 'trajectory', 'overshoot', 'settling_time',
                             'settled', 'rms_error', 'max_error', 'peak_current'])
            for r in results:
                for (kind, name), s in r.scores.items():
                    writer.writerow([r.wire.name, kind, name, s.overshoot, s.settling_time,
                                     s.settled, s.rms_error, s.max_error, s.peak_current])


if __name__ == '__main__':
    main()
