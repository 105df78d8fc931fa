"""
What ``excite design:=auto`` finds on the simulated wires; how well models fit on it predict.

    python bench/excite_auto.py [--presets paper_rig flexinol_ht] [--seeds 0 1]
                                [--identify hysteresis tvp linear] [-p NAME:=VALUE ...]

For each preset and seed, ``tools/record_auto_bag.sh`` records a bag
(sim_plant in lockstep on simulated time, excite's staircase then the PRS
designed from it); this prints what the staircase found (band, settling
times), the main sequence it chose and the length of the whole experiment,
read back from the bag's ``metadata.yaml`` (``sma_control.ident.excite_record``).
``--identify`` fits each model kind with ``identify`` on the first seed's bag
and validates it on the second's (``validation_bag``), printing the
validation R_T^2 from ``summary.json``.  ``-p`` passes excite parameters
(e.g. ``-p samples:=12000``; ``-p design:=prs`` records excite's default
experiment instead, for comparison) to every recording.  Not a test: it prints.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from benchlib import print_machine, REPO, table
from sma_control.ident.excite_record import ExciteRecord, read_record
from sma_control.rosutil.node_process import executable_path

RECORD = os.path.join(REPO, 'tools', 'record_auto_bag.sh')


def record(preset: str, seed: int, out: str, params: List[str]) -> float:
    """Record one bag with tools/record_auto_bag.sh; return the wall time [s]."""
    args = [RECORD, preset, str(seed), out]
    for p in params:
        args += ['-p', p]
    start = time.monotonic()
    res = subprocess.run(args, capture_output=True, text=True, timeout=3600)
    if res.returncode != 0:
        sys.exit(f'{" ".join(args)} failed ({res.returncode}):\n{res.stdout}{res.stderr}')
    return time.monotonic() - start


def describe(preset: str, seed: int, rec: ExciteRecord, wall: float) -> List[object]:
    """One row of the findings table."""
    f = rec.findings
    rate = rec.sample_rate
    total = rec.staircase_samples + rec.samples
    if not f:   # -p design:=prs: no staircase, nothing found
        found = [rec.design] + ['-'] * 5
    else:
        found = [f'{f["band"][0]:.3f}-{f["band"][1]:.3f}',
                 f'{f["band_heating"][0]:.3f}' if f['band_heating'] else '-',
                 f'{f["band_cooling"][0]:.3f}' if f['band_cooling'] else '-',
                 f['settling_time'], f['settling_time_95'], f['hysteresis']]
    return [preset, seed, *found,
            ' '.join(f'{x:g}' for x in rec.levels), f'{rec.hold_min:g}-{rec.hold_max:g}',
            f'{rec.staircase_samples} ({rec.staircase_samples / rate:.0f} s)',
            f'{rec.samples} ({rec.samples / rate:.0f} s)',
            f'{total} ({total / rate / 60:.1f} min)', wall]


def validation_rt2(model: str, bag: str, validation: str, folder: str) -> Optional[float]:
    """Fit ``model`` on ``bag`` with identify, validate on ``validation``; R_T^2 or None."""
    report = os.path.join(folder, f'report_{model}')
    res = subprocess.run([executable_path('identify'), '--ros-args', '-p', f'bag:={bag}',
                          '-p', f'model:={model}', '-p', f'validation_bag:={validation}',
                          '-p', f'report:={report}', '-p', 'overwrite:=true'],
                         capture_output=True, text=True, timeout=3600)
    if res.returncode != 0:
        print(f'identify model:={model} failed ({res.returncode}): '
              f'{res.stderr.strip()[-500:]}')
        return None
    with open(os.path.join(report, 'summary.json')) as f:
        summary = json.load(f)
    rt2 = (summary.get('validation') or {}).get('rt2')
    if rt2 is None:
        print(f'identify model:={model}: summary.json has no validation.rt2 (this identify '
              f'has no validation_bag)')
    return rt2


def main() -> int:
    """Record, print the findings, optionally identify and validate."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--presets', nargs='+', default=['paper_rig', 'flexinol_ht'])
    ap.add_argument('--seeds', nargs='+', type=int, default=[0, 1],
                    help='one bag per seed; --identify fits on the first, validates on the '
                         'second')
    ap.add_argument('--identify', nargs='*', default=[], metavar='MODEL',
                    help='identify model kinds to fit and validate (e.g. hysteresis tvp linear)')
    ap.add_argument('-p', dest='params', action='append', default=[], metavar='NAME:=VALUE',
                    help='an excite parameter for every recording (repeatable)')
    ap.add_argument('--keep', default='', help='folder to keep the bags in (default: temporary)')
    args = ap.parse_args()
    if args.identify and len(args.seeds) < 2:
        ap.error('--identify needs two --seeds (fit and validation bags)')
    print_machine()
    folder = args.keep or tempfile.mkdtemp(prefix='excite_auto_')
    os.makedirs(folder, exist_ok=True)
    rows, fits = [], []
    for preset in args.presets:
        bags: Dict[int, str] = {}
        for seed in args.seeds:
            bag = os.path.join(folder, f'{preset}_seed{seed}')
            wall = record(preset, seed, bag, args.params)
            bags[seed] = bag
            rows.append(describe(preset, seed, read_record(bag), wall))
        for model in args.identify:
            fit, val = bags[args.seeds[0]], bags[args.seeds[1]]
            fits.append([preset, model, args.seeds[0], args.seeds[1],
                         validation_rt2(model, fit, val, os.path.join(folder, preset))])
    print(f'\ntools/record_auto_bag.sh{"".join(" -p " + p for p in args.params)} '
          f'(bags in {folder})\n')
    print(table(['preset', 'seed', 'band A', 'heating from A', 'cooling from A',
                 '63 % time s', '95 % time s', 'hysteresis N', 'main levels A', 'holds s',
                 'staircase samples', 'main samples', 'total', 'wall s'], rows))
    if fits:
        print('\nvalidation R_T^2 (identify on the first seed, simulated on the second):\n')
        print(table(['preset', 'model', 'fit seed', 'validation seed', 'validation R_T^2'],
                    [[*r[:4], 'n/a' if r[4] is None else f'{r[4]:.4f}'] for r in fits]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
