"""
Speed of the in-process closed loop (``sma_loop.engine``), one core.

The paper's steps trajectory (the demo's ``steps``: six levels, 90 s of
simulated time, 1801 samples at 20 Hz) run by the engine: the controller's
core around the simulated wire (``paper_rig``, ``flexinol_ht``) or around
the controller file's own model (``plant:=model``), with the shipped
gain-scheduled (``config/sim_tvp.yaml``) and linear (``sim_linear.yaml``)
files.  The process is pinned to one CPU; each row is the median and best
of ``--repeats`` runs.  Real-time factor = simulated seconds / wall seconds.

    python bench/bench_engine.py [--repeats 7] [--cpu 0]
"""
import argparse
import os
import statistics
import sys
import time
from typing import List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first

from sma_control.trajectories import paper_trajectories
from sma_loop.demo import controller_parameters, model_file
from sma_loop.engine import LoopController, model_simulator, ModelPlant, run_loop, WirePlant

CASES = (('paper_rig', 'tvp'), ('flexinol_ht', 'tvp'), ('paper_rig', 'linear'),
         ('model', 'tvp'), ('model', 'hysteresis'))


def measure(plant_name: str, kind: str, repeats: int) -> Optional[List[float]]:
    """Return samples/s of ``repeats`` runs, or None if the model kind has no file yet."""
    try:
        path = model_file(kind, 'paper_rig', {f'{kind}_file': ''})
    except Exception:  # noqa: B902 - no installed file of this kind: report, do not fail
        return None
    loop = LoopController.from_parameters(controller_parameters(path))
    steps = paper_trajectories()['steps']
    rates = []
    for _ in range(repeats):
        plant = (ModelPlant(model_simulator(loop.config)) if plant_name == 'model'
                 else WirePlant(plant_name, 0))
        start = time.perf_counter()
        result = run_loop(loop, plant, steps.waveform, steps.duration)
        wall = time.perf_counter() - start
        if not result.completed:
            raise RuntimeError(f'{plant_name}/{kind}: {result.failure}')
        rates.append(result.samples / wall)
    return rates


def main(argv: Optional[List[str]] = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=7, help='runs per row')
    parser.add_argument('--cpu', type=int, default=0, help='CPU to pin the process to')
    args = parser.parse_args(argv)
    os.sched_setaffinity(0, {args.cpu})
    benchlib.print_machine()
    print(f'pinned to CPU {args.cpu}; load average {os.getloadavg()[0]:.2f} at the start')
    rows = []
    for plant_name, kind in CASES:
        rates = measure(plant_name, kind, args.repeats)
        if rates is None:
            rows.append([plant_name, kind, '-', '-', '-', 'no installed file of this kind'])
            continue
        median = statistics.median(rates)
        rows.append([plant_name, kind, median, max(rates), median * 0.05, ''])
    print(f'\nengine, paper steps (1801 samples at 20 Hz), {args.repeats} runs per row')
    print(benchlib.table(['plant', 'controller file', 'samples/s (median)', 'samples/s (best)',
                          'real-time factor (median)', 'note'], rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
