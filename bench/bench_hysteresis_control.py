"""
The hysteresis controller against the issue's targets, in process and through the demo.

    python bench/bench_hysteresis_control.py [--engine inprocess|dds|both]
        [--out DIR] [--seed 0] [--hold 6.0] [--hysteresis-file PRESET=FILE ...]
        [-p NAME:=VALUE ...]

For both presets it runs the demo's controllers (``linear``: config/sim_linear.yaml,
``gain_scheduled``: config/sim_tvp.yaml, ``hysteresis``: the preset's own
config/sim_hysteresis.yaml or config/flexinol_hysteresis.yaml, the installed
copies) on the demo's trajectories, scores them as the demo does
(``sma_control.report.score``) and prints one row per target:

* flexinol_ht against the linear PI: worst step overshoot <= 2 %, no fewer
  steps settled, mean 2 % settling <= 0.8x, RMS on the 0.05 Hz sine and the
  triangle <= 0.8x, on the 0.1 Hz sine no worse;
* paper_rig against the gain-scheduled PI: every demo metric <= 1.05x
  (overshoot: at most 0.5 points more);
* a hold at ``--hold`` N on flexinol_ht for 40 s after settling: force ripple
  peak to peak over the last 20 s <= 0.15 N, and the current's swing there.

``--engine inprocess`` runs the loops with ``sma_loop.engine`` (the core
around the simulated wire, the nodes' timing), ``dds`` with the demo's
lockstep runs of the real nodes over DDS (``sma_loop.lockstep``), ``both``
prints both.  ``--hysteresis-file`` runs another hysteresis file on a preset
and ``-p`` overrides a parameter of the hysteresis files (e.g.
``-p feedforward_pole:=0.95``), to try a variant.  Writes the demo's table and
CSV per engine into ``--out``.  Not a test: it prints.
"""
import argparse
import math
import os
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

import benchlib  # noqa: I100 - sets the DDS domain first
from sma_control.core.parameters import read_controller_file
from sma_control.metrics import DEFAULT_SETTLING_BAND
from sma_control.report import format_table, Score, score, SETTLING_FLOOR, Trace, write_csv
from sma_control.trajectories import paper_trajectories, Waveform
from sma_loop.demo import model_file
from sma_loop.engine import LoopController, run_loop, WirePlant

CONTROLLERS = ('linear', 'gain_scheduled', 'hysteresis')
KIND = {'linear': 'linear', 'gain_scheduled': 'tvp', 'hysteresis': 'hysteresis'}
PRESETS = ('flexinol_ht', 'paper_rig')
#: s the hold is scored for after settling, and the last part of it measured
HOLD_AFTER, HOLD_LAST = 40.0, 20.0


def run_trace(engine: str, preset: str, params: Dict, waveform: Waveform, duration: float,
              seed: int) -> Trace:
    """Run one closed loop on ``engine`` and return its trace."""
    if engine == 'inprocess':
        result = run_loop(LoopController.from_parameters(params), WirePlant(preset, seed),
                          waveform, duration)
        if result.failure:
            raise RuntimeError(f'{preset}: the run stopped: {result.failure}')
        return result.trace
    from sma_loop.lockstep import LoopSetup, run_closed_loop
    return run_closed_loop(LoopSetup(preset, params, waveform, duration, seed))


def controller_files(overrides: Dict[str, object],
                     hysteresis: Dict[str, str]) -> Dict[Tuple[str, str], Dict]:
    """Return the parameters of every (preset, controller), hysteresis overrides applied."""
    files = {}
    for preset in PRESETS:
        for name in CONTROLLERS:
            options = {'hysteresis_file': hysteresis.get(preset, '')}
            params = read_controller_file(model_file(KIND[name], preset, options))
            if name == 'hysteresis':
                params.update(overrides)
            files[preset, name] = params
    return files


def score_all(engine: str, files, seed: int) -> List[Score]:
    """Run and score every preset x trajectory x controller."""
    scores = []
    for preset in PRESETS:
        for trajectory in paper_trajectories().values():
            for name in CONTROLLERS:
                t0 = time.monotonic()
                trace = run_trace(engine, preset, files[preset, name], trajectory.waveform,
                                  trajectory.duration, seed)
                scores.append(score(trace, preset, trajectory.name, name, trajectory.warmup))
                print(f'  [{engine}] {preset} {trajectory.name} {name}: '
                      f'{time.monotonic() - t0:.1f} s', file=sys.stderr, flush=True)
    return scores


def hold(engine: str, params: Dict, level: float, seed: int) -> Dict[str, float]:
    """
    Hold ``level`` N on flexinol_ht; return when it settled, the ripple and the current swing.

    Settled: the force enters the 2 % band of the pull from rest (at least
    the demo's SETTLING_FLOOR) and stays in it to the end of the run.  A run
    that never settles is scored on the same window at its end (settled NaN);
    one that settles late is run again long enough.
    """
    duration = 60.0 + HOLD_AFTER
    while True:
        trace = run_trace(engine, 'flexinol_ht', params, Waveform('constant', offset=level),
                          duration, seed)
        t = trace.time - trace.time[0]
        band = max(DEFAULT_SETTLING_BAND * abs(level - trace.force[0]), SETTLING_FLOOR)
        outside = np.flatnonzero(np.abs(trace.force - level) > band)
        if outside.size == 0:
            settled = 0.0
        elif outside[-1] + 1 < len(t):
            settled = float(t[outside[-1] + 1])
        else:
            settled = math.nan
        if math.isnan(settled) or settled + HOLD_AFTER <= t[-1] or duration >= 600.0:
            break
        duration = settled + HOLD_AFTER + 5.0      # settled late: run long enough to score
    end = (settled if not math.isnan(settled) else t[-1] - HOLD_AFTER) + HOLD_AFTER
    last = (t >= end - HOLD_LAST) & (t <= end)
    force, current = trace.force[last], trace.current[last]
    return {'settled': settled, 'ripple': float(force.max() - force.min()),
            'i_min': float(current.min()), 'i_max': float(current.max()),
            'mean_error': float(np.mean(level - force))}


def _find(scores: Sequence[Score], preset: str, trajectory: str, controller: str) -> Score:
    return next(s for s in scores if (s.preset, s.trajectory, s.controller) ==
                (preset, trajectory, controller))


def _settled(text: str) -> Tuple[int, int]:
    a, b = text.split('/')
    return int(a), int(b)


def target_rows(scores: Sequence[Score]) -> List[Tuple[str, str, str, str, str]]:
    """Return (target, hysteresis, baseline, ratio or difference, met) rows."""
    rows = []

    def add(what: str, value: float, base: float, ok: bool, ratio: Optional[float] = None,
            fmt: str = '{:.3f}') -> None:
        rel = '' if ratio is None else f'{ratio:.2f}x'
        rows.append((what, fmt.format(value), fmt.format(base), rel, 'yes' if ok else 'NO'))

    f = 'flexinol_ht'
    over = [max(_find(scores, f, t, c).overshoot for t in ('steps', 'random_steps'))
            for c in ('hysteresis', 'linear')]
    add('flexinol_ht worst step overshoot <= 2 % (vs linear)', over[0], over[1], over[0] <= 2.0,
        fmt='{:.1f} %')
    for t in ('steps', 'random_steps'):
        h, lin = _find(scores, f, t, 'hysteresis'), _find(scores, f, t, 'linear')
        rows.append((f'flexinol_ht {t}: steps settled, no fewer than linear', h.settled,
                     lin.settled, '', 'yes' if _settled(h.settled)[0] >= _settled(
                         lin.settled)[0] else 'NO'))
        add(f'flexinol_ht {t}: mean 2 % settling <= 0.8x linear', h.settling_time,
            lin.settling_time, h.settling_time <= 0.8 * lin.settling_time,
            h.settling_time / lin.settling_time, '{:.2f} s')
    pooled = []
    for c in ('hysteresis', 'linear'):     # every settled step of both trajectories, one mean
        runs = [_find(scores, f, t, c) for t in ('steps', 'random_steps')]
        counts = [_settled(r.settled)[0] for r in runs]
        pooled.append(sum(r.settling_time * n for r, n in zip(runs, counts) if n)
                      / max(sum(counts), 1))
    add('flexinol_ht both step trajectories pooled: mean 2 % settling <= 0.8x linear',
        pooled[0], pooled[1], pooled[0] <= 0.8 * pooled[1], pooled[0] / pooled[1], '{:.2f} s')
    for t, limit in (('sine_0.05Hz', 0.8), ('triangle', 0.8), ('sine_0.1Hz', 1.0)):
        h, lin = _find(scores, f, t, 'hysteresis'), _find(scores, f, t, 'linear')
        add(f'flexinol_ht {t}: RMS error <= {limit:g}x linear', h.rms_error, lin.rms_error,
            h.rms_error <= limit * lin.rms_error, h.rms_error / lin.rms_error, '{:.3f} N')
    p = 'paper_rig'
    for t in paper_trajectories():
        h, g = _find(scores, p, t, 'hysteresis'), _find(scores, p, t, 'gain_scheduled')
        for name, unit in (('overshoot', '%'), ('rise_time', 's'), ('settling_time', 's'),
                           ('rms_error', 'N'), ('max_error', 'N'), ('iae', 'N s'),
                           ('peak_current', 'A')):
            value, base = getattr(h, name), getattr(g, name)
            if math.isnan(value) and math.isnan(base):
                continue
            if name == 'overshoot':
                add(f'paper_rig {t}: overshoot <= gain-scheduled + 0.5 points', value, base,
                    value <= base + 0.5, fmt='{:.2f} %')
            else:
                add(f'paper_rig {t}: {name} <= 1.05x gain-scheduled', value, base,
                    value <= 1.05 * base, value / base if base else math.nan,
                    '{:.3f} ' + unit)
        if h.settled != '-':
            rows.append((f'paper_rig {t}: steps settled', h.settled, g.settled, '',
                         'yes' if _settled(h.settled)[0] >= _settled(g.settled)[0] else 'NO'))
    return rows


def print_rows(title: str, rows) -> None:
    """Print the target rows as a Markdown table."""
    print(f'\n{title}\n')
    print('| target | hysteresis | baseline | ratio | met |\n|---|---|---|---|---|')
    for row in rows:
        print('| ' + ' | '.join(str(c) for c in row) + ' |')


def main(argv: Optional[List[str]] = None) -> int:
    """Run and print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--engine', choices=('inprocess', 'dds', 'both'), default='both')
    parser.add_argument('--out', default='', help='folder for table.md and metrics.csv')
    parser.add_argument('--seed', type=int, default=0, help='seed of the simulated wire')
    parser.add_argument('--hold', type=float, default=6.0, help='hold level [N]')
    parser.add_argument('--hysteresis-file', action='append', default=[],
                        metavar='PRESET=FILE', help='the hysteresis file to run on PRESET')
    parser.add_argument('-p', action='append', default=[], metavar='NAME:=VALUE',
                        help='override a parameter of the hysteresis files')
    args = parser.parse_args(argv)
    benchlib.print_machine()
    hysteresis = dict(item.split('=', 1) for item in args.hysteresis_file)
    files = controller_files(benchlib.parse_overrides(args.p), hysteresis)
    for preset in PRESETS:
        print(f'{preset} hysteresis file: '
              f'{model_file("hysteresis", preset, {"hysteresis_file": hysteresis.get(preset)})}')
    engines = ('inprocess', 'dds') if args.engine == 'both' else (args.engine,)
    for engine in engines:
        t0 = time.monotonic()
        scores = score_all(engine, files, args.seed)
        print(f'\n## engine {engine} ({time.monotonic() - t0:.0f} s)\n')
        print(format_table(scores))
        if args.out:
            folder = os.path.join(args.out, engine)
            os.makedirs(folder, exist_ok=True)
            with open(os.path.join(folder, 'table.md'), 'w') as f:
                f.write(format_table(scores) + '\n')
            write_csv(scores, os.path.join(folder, 'metrics.csv'))
        print_rows(f'targets ({engine})', target_rows(scores))
        print(f'\nhold at {args.hold:g} N on flexinol_ht (seed {args.seed}), '
              f'{HOLD_AFTER:g} s after settling, the last {HOLD_LAST:g} s ({engine}):\n')
        print('| controller | settled at [s] | ripple p-p [N] | current [A] | mean error [N] '
              '| ripple <= 0.15 N |\n|---|---|---|---|---|---|')
        for name in CONTROLLERS:
            h = hold(engine, files['flexinol_ht', name], args.hold, args.seed)
            print(f"| {name} | {h['settled']:.2f} | {h['ripple']:.3f} | "
                  f"{h['i_min']:.3f}-{h['i_max']:.3f} | {h.get('mean_error', math.nan):+.3f} | "
                  f"{'yes' if h['ripple'] <= 0.15 else 'NO'} |")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
