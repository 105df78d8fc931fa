"""
``tune``'s targets: its time on a 10 x 10 grid, and what the tuned files do over DDS.

1. The installed ``tune`` from the shipped ``config/sim_tvp.yaml`` on the
   paper's steps (the demo's ``steps``) with ``poles_grid:=10`` (55 distinct
   pole pairs), once per plant (``paper_rig``, ``flexinol_ht``, ``model``):
   the wall time of the whole command (start to exit), and the sweep's own
   line (runs, seconds, processes).
2. Each tuned file and the shipped one, run by the real ``controller``
   around ``sim_plant`` in lockstep over DDS (``sma_loop.lockstep``: the node
   classes, one process), on the same steps, per preset, for the seed tune
   saw (0) and one it did not (1): the IAE after the warm-up, and the change.
   The file tuned on ``plant:=model`` is checked on both presets.

    python bench/bench_tune.py [--seeds 0 1] [--grid 10]
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first

from sma_control.core.parameters import read_controller_file
from sma_control.report import score
from sma_control.rosutil.node_process import executable_path
from sma_control.trajectories import paper_trajectories
from sma_loop.demo import model_file
from sma_loop.lockstep import LoopSetup, run_closed_loop

PRESETS = ('paper_rig', 'flexinol_ht')
PLANTS = PRESETS + ('model',)


def run_tune(start: str, plant: str, grid: int, folder: str) -> Dict[str, object]:
    """Run the installed tune once; return wall time, its sweep line and the written file."""
    out = os.path.join(folder, f'tuned_{plant}.yaml')
    report = os.path.join(folder, f'report_{plant}')
    cmd = [executable_path('tune'), '--ros-args', '-p', f'params_file:={start}',
           '-p', f'plant:={plant}', '-p', 'trajectory:=steps', '-p', f'poles_grid:={grid}',
           '-p', f'output:={out}', '-p', f'report:={report}', '-p', 'overwrite:=true']
    t0 = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t0
    if done.returncode != 0:
        raise RuntimeError(f'tune failed ({done.returncode}):\n{done.stdout}\n{done.stderr}')
    line = re.search(r'^(\d+) runs \((\d+) samples\) in ([\d.]+) s on (\d+) process',
                     done.stdout, re.MULTILINE)
    with open(os.path.join(report, 'summary.json')) as f:
        summary = json.load(f)
    return {'wall': wall, 'runs': int(line.group(1)), 'samples': int(line.group(2)),
            'sweep': float(line.group(3)), 'workers': int(line.group(4)), 'file': out,
            'chosen': summary['chosen'], 'start': summary['start']}


def dds_iae(preset: str, params_file: str, seed: int) -> float:
    """IAE of ``params_file`` on ``preset`` over DDS in lockstep (the paper's steps)."""
    steps = paper_trajectories()['steps']
    trace = run_closed_loop(LoopSetup(preset, read_controller_file(params_file),
                                      steps.waveform, steps.duration, seed=seed))
    return score(trace, preset, steps.name, 'x', steps.warmup).iae


def main(argv: Optional[List[str]] = None) -> int:
    """Print both tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--grid', type=int, default=10, help='poles_grid')
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1])
    args = parser.parse_args(argv)
    benchlib.print_machine()
    start = model_file('tvp', 'paper_rig', {'tvp_file': ''})
    folder = tempfile.mkdtemp(prefix='bench_tune_')
    tuned = {}
    rows = []
    for plant in PLANTS:
        load = os.getloadavg()[0]
        r = run_tune(start, plant, args.grid, folder)
        tuned[plant] = r
        c = r['chosen']
        rows.append([plant, r['runs'], r['samples'], r['workers'], r['sweep'], r['wall'],
                     f'{load:.1f}', f'[{c["poles"][0]:g}, {c["poles"][1]:g}]',
                     c['iae'], r['start']['iae']])
        print(f'  tune plant:={plant}: {r["wall"]:.1f} s', flush=True)
    print(f'\ntune, {args.grid} x {args.grid} grid, paper steps, from config/sim_tvp.yaml')
    print(benchlib.table(['plant', 'runs', 'samples', 'processes', 'sweep s', 'command s',
                          'load before', 'chosen poles', 'IAE chosen (engine) N s',
                          'IAE start (engine) N s'], rows))
    rows = []
    for preset in PRESETS:
        for label, plant in ((f'tuned on {preset}', preset), ('tuned on model', 'model')):
            for seed in args.seeds:
                shipped = dds_iae(preset, start, seed)
                new = dds_iae(preset, tuned[plant]['file'], seed)
                c = tuned[plant]['chosen']['poles']
                rows.append([preset, label, f'[{c[0]:g}, {c[1]:g}]', seed, shipped, new,
                             f'{100.0 * (new - shipped) / shipped:+.1f} %'])
                print(f'  DDS {preset} {label} seed {seed}: {shipped:.3f} -> {new:.3f}',
                      flush=True)
    print('\nover DDS in lockstep (controller + sim_plant nodes), paper steps, IAE after '
          'the warm-up [N s]')
    print(benchlib.table(['preset', 'file', 'poles', 'seed', 'IAE shipped (0.8, 0.8)',
                          'IAE tuned', 'change'], rows))
    print(f'\n(files and reports in {folder})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
