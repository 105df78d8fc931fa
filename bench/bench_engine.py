"""
Speed of the in-process closed loop (``sma_loop.engine``), one core.

The paper's steps trajectory (the demo's ``steps``: six levels, 90 s of
simulated time, 1801 samples at 20 Hz) run by the engine: the controller's
core around the simulated wire (``paper_rig``, ``flexinol_ht``) or around
the controller file's own model (``plant:=model``), with the shipped
gain-scheduled (``config/sim_tvp.yaml``) and linear (``sim_linear.yaml``)
files.  The hysteresis kind has no shipped file: its model is identified
here (``sma_control.ident.hysteresis_fit``) on a 4047-sample open-loop PRS
of the simulated ``paper_rig`` wire, and run with its feedforward on.  The
process is pinned to one CPU; each row is the median and best of
``--repeats`` runs.  Real-time factor = simulated seconds / wall seconds.
Samples per CPU second (``time.process_time``) is the figure of one core
whatever else the machine runs; samples per wall second is what a run
took here, and drops below it when other processes share the core.

    python bench/bench_engine.py [--repeats 7] [--cpu 0]
"""
import argparse
import os
import statistics
import sys
import time
from typing import List, Optional, Tuple

import benchlib  # noqa: I100 - sets the DDS domain first

from sma_control.core.parameters import read_controller_file
from sma_control.ident.hysteresis_fit import fit_hysteresis
from sma_control.trajectories import paper_trajectories
from sma_hw.plant.characterize import prs_current, run_open_loop, SAMPLE_TIME
from sma_hw.plant.presets import preset
from sma_loop.engine import LoopController, ModelPlant, run_loop, WirePlant
from sma_loop.model_files import model_file

CASES = (('paper_rig', 'tvp'), ('flexinol_ht', 'tvp'), ('paper_rig', 'linear'),
         ('model', 'tvp'), ('paper_rig', 'hysteresis'), ('model', 'hysteresis'))


def hysteresis_parameters() -> dict:
    """Identify a hysteresis model of the simulated paper_rig wire; return its parameters."""
    current = prs_current()
    force = run_open_loop(preset('paper_rig'), current)
    fit = fit_hysteresis(force, current, SAMPLE_TIME)
    print(f'hysteresis model of paper_rig: {len(fit.model.thresholds) - 1} intervals, '
          f'tau {fit.model.tau:.3g} s, R_T^2 {fit.rt2:.4f} on its data')
    return dict(fit.model.to_parameters(), feedforward=True)


def measure(plant_name: str, kind: str, repeats: int, files: dict) -> List[Tuple[float, float]]:
    """Return (samples per wall s, per CPU s) of ``repeats`` runs of ``kind`` on ``plant_name``."""
    if kind not in files:
        files[kind] = (hysteresis_parameters() if kind == 'hysteresis' else
                       read_controller_file(model_file(kind, 'paper_rig',
                                                       {f'{kind}_file': ''})))
    loop = LoopController.from_parameters(files[kind])
    steps = paper_trajectories()['steps']
    rates = []
    for _ in range(repeats):
        plant = (ModelPlant(loop.config.model) if plant_name == 'model'
                 else WirePlant(plant_name, 0))
        start, cpu = time.perf_counter(), time.process_time()
        result = run_loop(loop, plant, steps.waveform, steps.duration)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        if not result.completed:
            raise RuntimeError(f'{plant_name}/{kind}: {result.failure}')
        rates.append((result.samples / wall, result.samples / cpu))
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
    files: dict = {}
    for plant_name, kind in CASES:
        rates = measure(plant_name, kind, args.repeats, files)
        wall = statistics.median(r[0] for r in rates)
        cpu = statistics.median(r[1] for r in rates)
        rows.append([plant_name, kind, cpu, max(r[1] for r in rates), wall, wall * 0.05])
    print(f'\nengine, paper steps (1801 samples at 20 Hz), {args.repeats} runs per row')
    print(benchlib.table(['plant', 'controller file', 'samples per CPU s (median)',
                          'samples per CPU s (best)', 'samples per wall s (median)',
                          'real-time factor (wall, median)'], rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
