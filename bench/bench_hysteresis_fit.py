"""
The hysteresis model: validation R_T^2 beside tvp and linear on both presets, and identify's speed.

    python bench/bench_hysteresis_fit.py [--repeats 3] [--skip-1h] [--bag-1h PATH] [--core-only]

0. The model's per-sample cost in process (what a controller pays): ``step``,
   ``slope``, ``theta_for_force`` and ``simulate`` per sample, on a dense
   random operator of 24 intervals (300 relay cells) driven by a noisy PRS.

1. Recordings as a user makes them: ``excite`` against ``sim_plant``
   (lockstep, simulated time), 4047 samples at 20 Hz, written to rosbag2
   bags.  ``paper_rig`` with excite's default design (levels 0-0.4 A by
   0.1 A, holds 1-5 s); ``flexinol_ht`` with its levels where its force
   moves (0 A and 0.30-0.40 A by 0.025 A, holds 5-15 s).  A first recording
   (excite seed 0, plant seed 0) is fitted, a second one (excite seed 1,
   plant seed 1: another sequence and other noise) validates:
   ``identify model:=auto validation_bag:=<second>`` prints the validation
   R_T^2 of the hysteresis, tvp and linear models (summary.json ``models``).
2. Speed of the installed ``identify`` (wall time, and the child's CPU time
   and peak RSS from ``wait4``: on a shared machine the CPU time is the robust
   figure): ``model:=hysteresis`` on the 4047-sample flexinol_ht bag
   (output file only, then with the report and its plots), best of
   ``--repeats``; then a 1-hour 1 kHz bag of ``flexinol_ht`` (the same kind
   of experiment, simulated in process at 1 kHz and written once, then kept)
   with ``model:=hysteresis`` and ``model:=auto``, each with a report.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Tuple

import numpy as np

import benchlib
from bench_identify import write_series_bag
from sma_control.core.hysteresis import HysteresisModel, cell_count
from sma_control.ident.excitation import PrsDesign
from sma_control.rosutil.node_process import NodeProcess, executable_path
from sma_hw.plant.characterize import run_open_loop
from sma_hw.plant.presets import preset

BAND = [0.0, 0.30, 0.325, 0.35, 0.375, 0.40]
DESIGNS: Dict[str, Dict[str, object]] = {
    'paper_rig': {},                                            # excite's defaults
    'flexinol_ht': {'levels': BAND, 'hold_min': 5.0, 'hold_max': 15.0},
}
HOUR_SAMPLES = 3_600_000
HOUR_RATE = 1000.0


def core_speed(intervals: int = 24, samples: int = 20000) -> str:
    """Time the model's per-sample calls; return a Markdown table."""
    rng = np.random.default_rng(0)
    model = HysteresisModel(
        thresholds=tuple(np.linspace(0.0, 1.0, intervals + 1)),
        weights=tuple(rng.uniform(0.0, 0.05, cell_count(intervals))),
        reversible_weights=tuple(rng.uniform(0.0, 0.05, intervals)), force_offset=2.9,
        tau=2.0, sample_time=0.05)
    current = np.repeat(rng.uniform(0.0, 0.4, samples // 40), 40)
    current = (current + rng.normal(0.0, 0.002, len(current))).tolist()
    state = model.initial_state()
    model.simulate(current[:1000], state)
    rows = ['| call | us per call |', '|---|---|']

    def timed(label, fn, n):
        best = float('inf')
        for _ in range(3):
            start = time.perf_counter()
            fn(n)
            best = min(best, (time.perf_counter() - start) / n * 1e6)
        rows.append(f'| {label} | {best:.2f} |')

    def steps(n):
        for c in current[:n]:
            model.step(state, c)

    targets = [model.force(state) + d for d in rng.uniform(-3.0, 3.0, 2000)]

    def inverses(n):
        for f in targets[:n]:
            model.theta_for_force(state, f)

    def slopes(n):
        for k in range(n):
            model.slope(state, 1 if k % 2 else -1)

    timed(f'step ({cell_count(intervals)} cells)', steps, samples)
    timed('theta_for_force (inverse on the branch)', inverses, len(targets))
    timed('slope (either direction)', slopes, 2000)
    timed('simulate, per sample', lambda n: model.simulate(current[:n], state.copy()),
          samples)
    return '\n'.join(rows)


def record(folder: str, name: str, seed: int) -> str:
    """Record excite's experiment on sim_plant (lockstep); return the bag."""
    bag = os.path.join(folder, f'{name}_seed{seed}')
    plant = {'preset': name, 'seed': seed, 'lockstep': True, 'use_sim_time': True}
    excite = {'output': bag, 'use_sim_time': True, 'seed': seed, **DESIGNS[name]}
    with NodeProcess('sim_plant', params=plant) as sim:
        with NodeProcess('excite', params=excite) as ex:
            code = ex.proc.wait(600)
            if code != 0:
                raise RuntimeError(f'excite failed ({code}): {ex.output()}{sim.output()}')
    return bag


def run_identify(params: List[str]) -> Tuple[float, float, str, int, float]:
    """Run the installed identify; return (wall s, peak RSS MiB, stdout, exit code, CPU s)."""
    cmd = [executable_path('identify'), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    return (wall, usage.ru_maxrss / 1024.0, out, os.waitstatus_to_exitcode(status),
            usage.ru_utime + usage.ru_stime)


def validation_table(folder: str) -> str:
    """Record, fit, validate; return a Markdown table."""
    rows = ['| preset | design | validation bag samples | hysteresis | tvp | linear | '
            'hysteresis model |', '|---|---|---|---|---|---|---|']
    for name in DESIGNS:
        first, second = record(folder, name, 0), record(folder, name, 1)
        report = os.path.join(folder, f'{name}_report')
        wall, _, out, code, _ = run_identify([f'bag:={first}', f'validation_bag:={second}',
                                              'model:=auto', f'report:={report}',
                                              f'output:={report}.yaml'])
        if code != 0:
            raise RuntimeError(out)
        print(out)
        summary = json.loads(open(os.path.join(report, 'summary.json')).read())
        m = summary['models']
        h = summary['hysteresis']
        design = ('excite default' if not DESIGNS[name] else
                  'levels 0, 0.30-0.40 A, holds 5-15 s')
        rows.append(f'| {name} | {design} | {summary["validation"]["samples"]} | '
                    + ' | '.join(_fmt(m[k]['rt2_validation'])
                                 for k in ('hysteresis', 'tvp', 'linear'))
                    + f' | {h["intervals"]} intervals, tau {h["tau_s"]:.3g} s |')
    return '\n'.join(rows)


def _fmt(value) -> str:
    return 'diverges' if value is None else f'{value:.4f}'


def hour_bag(path: str) -> None:
    """Simulate flexinol_ht for one hour at 1 kHz in its band experiment; write the bag."""
    t0 = time.perf_counter()
    design = PrsDesign(samples=HOUR_SAMPLES, levels=tuple(BAND), hold_min=5.0, hold_max=15.0,
                       sample_rate=HOUR_RATE, seed=2)
    current = design.sequence()
    force = run_open_loop(preset('flexinol_ht'), current, seed=2, period=1.0 / HOUR_RATE)
    write_series_bag(path, 'mcap', force, current, HOUR_RATE)
    print(f'wrote {path}: 3 x {HOUR_SAMPLES} messages in {time.perf_counter() - t0:.0f} s')


def speed_table(folder: str, repeats: int, hour: str) -> str:
    """Time identify; return a Markdown table."""
    rows = ['| bag | command | wall s | CPU s | peak RSS MiB | exit |',
            '|---|---|---|---|---|---|']
    small = os.path.join(folder, 'flexinol_ht_seed0')
    if not os.path.exists(small):
        small = record(folder, 'flexinol_ht', 0)
    out = os.path.join(folder, 'speed')
    for label, extra in (('output file', []), ('output file + report', [f'report:={out}_r'])):
        runs = [run_identify([f'bag:={small}', 'model:=hysteresis', f'output:={out}.yaml',
                              'overwrite:=true'] + extra) for _ in range(repeats)]
        best = min(runs, key=lambda r: r[0])
        rows.append(f'| 4047 samples, 20 Hz | model:=hysteresis, {label} (best of {repeats}) '
                    f'| {best[0]:.2f} | {best[4]:.2f} | {best[1]:.0f} | {best[3]} |')
    if hour:
        if not os.path.exists(hour):
            hour_bag(hour)
        for model in ('hysteresis', 'auto'):
            wall, rss, text, code, cpu = run_identify([f'bag:={hour}', f'model:={model}',
                                                       f'output:={out}_1h.yaml',
                                                       f'report:={out}_1h_{model}',
                                                       'overwrite:=true'])
            print(text)
            rows.append(f'| 3.6 M samples, 1 kHz | model:={model}, output file + report | '
                        f'{wall:.1f} | {cpu:.1f} | {rss:.0f} | {code} |')
    return '\n'.join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--skip-1h', action='store_true')
    parser.add_argument('--core-only', action='store_true')
    parser.add_argument('--speed-only', action='store_true', help='skip the validation table')
    parser.add_argument('--bag-1h', default=os.path.join(tempfile.gettempdir(),
                                                         'sma_bench_1h_1khz_flexinol'))
    args = parser.parse_args()
    print(benchlib.machine())
    with open('/proc/loadavg') as f:
        print(f'load average at start: {f.read().split()[:3]}')
    core = core_speed()
    print('\nthe model in process:\n')
    print(core)
    if args.core_only:
        return 0
    folder = tempfile.mkdtemp(prefix='sma_bench_hyst_')
    table = '(skipped)' if args.speed_only else validation_table(folder)
    speed = speed_table(folder, args.repeats, '' if args.skip_1h else args.bag_1h)
    with open('/proc/loadavg') as f:
        print(f'load average at the end: {f.read().split()[:3]}')
    print('\nValidation R_T^2 on the second recording (identify model:=auto '
          'validation_bag:=...):\n')
    print(table)
    print('\nidentify speed:\n')
    print(speed)
    print(f'\nbags and reports in {folder}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
