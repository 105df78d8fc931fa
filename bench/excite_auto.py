"""
What ``excite design:=auto`` finds on the simulated wires; how well models fit on it predict.

    python bench/excite_auto.py [--presets paper_rig flexinol_ht] [--seeds 0 1]
                                [--identify] [--parts] [-p NAME:=VALUE ...]

For each preset and seed, ``tools/record_auto_bag.sh`` records a bag
(sim_plant in lockstep on simulated time, excite's staircase then the PRS
designed from it); this prints what the staircase found (band, settling
times), the main sequence it chose and the length of the whole experiment,
read back from the bag's ``metadata.yaml`` (``sma_control.ident.excite_record``).
``--identify`` runs ``identify -p model:=auto`` on the first seed's bag with
the second's as ``validation_bag`` (every model kind fitted on the first and
simulated on the second) and prints each kind's validation R_T^2 from
``summary.json``.  ``--parts`` runs identify's pipeline in process
(``sma_control.ident.model_fits.compare``, what ``identify model:=auto
validation_bag:=...`` runs) on the whole bags and on their main parts
(``excite_record.main_part``), every fit part against every validation
part.  ``-p`` passes excite parameters (e.g. ``-p samples:=12000``;
``-p design:=prs`` records excite's default experiment instead, for
comparison) to every recording.  Not a test: it prints.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Dict, List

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


def validation(bag: str, validation_bag: str, folder: str) -> Dict[str, object]:
    """Run identify model:=auto on ``bag``, validated on ``validation_bag``; its summary."""
    report = os.path.join(folder, 'report')
    args = [executable_path('identify'), '--ros-args', '-p', f'bag:={bag}', '-p', 'model:=auto',
            '-p', f'validation_bag:={validation_bag}', '-p', f'report:={report}',
            '-p', 'overwrite:=true']
    start = time.monotonic()
    res = subprocess.run(args, capture_output=True, text=True, timeout=3600)
    if res.returncode != 0:
        sys.exit(f'{" ".join(args)} failed ({res.returncode}):\n{res.stdout}{res.stderr}')
    with open(os.path.join(report, 'summary.json')) as f:
        summary = json.load(f)
    summary['wall'] = time.monotonic() - start
    return summary


def aligned_parts(bag: str):
    """Return the whole bag and its main part, aligned as identify aligns them."""
    from sma_control.ident.align import align
    from sma_control.ident.bag_io import read_bag
    from sma_control.ident.excite_record import main_part

    series = read_bag(bag)
    whole = align(series.force.stamp_ns, series.force.value, series.current.log_ns,
                  series.current.value)
    return {'whole': whole, 'main': main_part(whole, read_record(bag))}


def parts_rows(preset: str, fit_bag: str, validation_bag: str) -> List[List[object]]:
    """Return each kind's validation R_T^2, fitted and validated on whole bags or main parts."""
    from sma_control.ident.model_fits import compare

    fit, val = aligned_parts(fit_bag), aligned_parts(validation_bag)
    rows = []
    for fit_part in ('whole', 'main'):
        for val_part in ('whole', 'main'):
            a, b = fit[fit_part], val[val_part]
            comp = compare(a.force, a.current, a.period, 'auto',
                           validation_bag=(b.force, b.current, validation_bag))
            rows.append([preset, fit_part, len(a.t), val_part, len(b.t)]
                        + [f'{comp.results[k].validation_rt2:.4f}'
                           for k in ('hysteresis', 'tvp', 'linear')])
    return rows


def main() -> int:
    """Record, print the findings, optionally identify and validate."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--presets', nargs='+', default=['paper_rig', 'flexinol_ht'])
    ap.add_argument('--seeds', nargs='+', type=int, default=[0, 1],
                    help='one bag per seed; --identify fits on the first, validates on the '
                         'second')
    ap.add_argument('--identify', action='store_true',
                    help='fit every model kind on the first seed, validate on the second')
    ap.add_argument('--parts', action='store_true',
                    help='also fit and validate on the main parts (identify pipeline in process)')
    ap.add_argument('-p', dest='params', action='append', default=[], metavar='NAME:=VALUE',
                    help='an excite parameter for every recording (repeatable)')
    ap.add_argument('--keep', default='', help='folder to keep the bags in (default: temporary)')
    args = ap.parse_args()
    if (args.identify or args.parts) and len(args.seeds) < 2:
        ap.error('--identify and --parts need two --seeds (fit and validation bags)')
    print_machine()
    folder = args.keep or tempfile.mkdtemp(prefix='excite_auto_')
    os.makedirs(folder, exist_ok=True)
    rows, fits, parts = [], [], []
    for preset in args.presets:
        bags: Dict[int, str] = {}
        for seed in args.seeds:
            bag = os.path.join(folder, f'{preset}_seed{seed}')
            wall = record(preset, seed, bag, args.params)
            bags[seed] = bag
            rows.append(describe(preset, seed, read_record(bag), wall))
        if args.identify:
            summary = validation(bags[args.seeds[0]], bags[args.seeds[1]],
                                 os.path.join(folder, preset))
            for kind, r in summary['models'].items():
                fits.append([preset, kind, args.seeds[0], args.seeds[1], r['rt2_fit'],
                             r['rt2_validation'],
                             'written' if kind == summary['validation']['kind'] else '',
                             summary['wall']])
        if args.parts:
            parts += parts_rows(preset, bags[args.seeds[0]], bags[args.seeds[1]])
    print(f'\ntools/record_auto_bag.sh{"".join(" -p " + p for p in args.params)} '
          f'(bags in {folder})\n')
    print(table(['preset', 'seed', 'band A', 'heating from A', 'cooling from A',
                 '63 % time s', '95 % time s', 'hysteresis N', 'main levels A', 'holds s',
                 'staircase samples', 'main samples', 'total', 'wall s'], rows))
    if fits:
        print('\nidentify -p model:=auto on the first seed\'s bag, validation_bag the second\'s '
              '(summary.json models.*):\n')
        print(table(['preset', 'model', 'fit seed', 'validation seed', 'R_T^2 fit',
                     'validation R_T^2', 'model:=auto', 'identify wall s'],
                    [[*r[:4], f'{r[4]:.4f}', f'{r[5]:.4f}', *r[6:]] for r in fits]))
    if parts:
        print(f'\nvalidation R_T^2, fitted on seed {args.seeds[0]} and validated on seed '
              f'{args.seeds[1]}, whole bags or main parts (model_fits.compare):\n')
        print(table(['preset', 'fit on', 'samples', 'validated on', 'samples', 'hysteresis',
                     'tvp', 'linear'], parts))
    return 0


if __name__ == '__main__':
    sys.exit(main())
