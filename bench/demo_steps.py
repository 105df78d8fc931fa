"""
Step by step, what each controller did in a demo run: the figures behind docs/experiments.md.

    python bench/demo_steps.py [demo_output/traces.npz] [--preset paper_rig]
                               [--trajectory random_steps]

Reads the ``traces.npz`` that ``demo`` writes and prints, for every scored
step (>= 1 N, as the demo's table) and every controller: the step, its
overshoot, the applied current at the first sample where the force reached
the new level, the force's extreme past the level, and the current it needs
there (mean of the step's last second).  A down-step whose current is still
short of the needed one when the force arrives is an overshoot in the making.
Not a benchmark: it only reads a file.
"""
import argparse
import sys
from typing import List

import numpy as np

from sma_control.metrics import step_metrics
from sma_control.report import SCORED_STEP


def step_rows(time: np.ndarray, reference: np.ndarray, force: np.ndarray,
              current: np.ndarray) -> List[str]:
    """Return one table row per scored step of one run."""
    rows = []
    for step in step_metrics(time, reference, force, min_step=SCORED_STEP):
        k0 = int(np.searchsorted(time, step.time))
        later = np.flatnonzero(np.diff(reference[k0:]) != 0.0)
        k1 = k0 + int(later[0]) + 1 if len(later) else len(time)
        sign = 1.0 if step.target > step.start else -1.0
        seg_f, seg_i, seg_t = force[k0:k1], current[k0:k1], time[k0:k1]
        reached = np.flatnonzero(sign * (seg_f - step.target) >= 0.0)
        if len(reached):
            at = int(reached[0])
            arrival = f'{seg_t[at] - seg_t[0]:.2f} s, {seg_i[at]:.3f} A'
        else:
            arrival = 'never'
        extreme = float(np.max(seg_f)) if sign > 0 else float(np.min(seg_f))
        needed = float(np.mean(seg_i[seg_t >= seg_t[-1] - 1.0]))
        rows.append(f'| {step.time:7.2f} | {step.start:6.3f} -> {step.target:6.3f} | '
                    f'{step.overshoot:5.1f} | {arrival} | {extreme:6.3f} | {needed:.3f} |')
    return rows


def main(argv=None) -> int:
    """Print the per-step table of each controller of one preset and trajectory."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('traces', nargs='?', default='demo_output/traces.npz')
    parser.add_argument('--preset', default='paper_rig')
    parser.add_argument('--trajectory', default='random_steps')
    args = parser.parse_args(argv)
    try:
        data = np.load(args.traces)
    except OSError as exc:
        print(f'cannot read {args.traces}: {exc} (run demo first)', file=sys.stderr)
        return 1
    prefix = f'{args.preset}/{args.trajectory}/'
    controllers = list(dict.fromkeys(k.split('/')[2] for k in data.files
                                     if k.startswith(prefix)))   # the demo's order
    if not controllers:
        runs = sorted({'/'.join(k.split('/')[:2]) for k in data.files})
        print(f'no run {args.preset}/{args.trajectory} in {args.traces}; it has: '
              f'{", ".join(runs)}', file=sys.stderr)
        return 1
    for name in controllers:
        t, r, f, i = (data[prefix + name + '/' + c]
                      for c in ('time', 'reference', 'force', 'current'))
        print(f'\n{args.preset} {args.trajectory} {name}\n')
        print('| step at s | start -> target N | overshoot % | force reaches target: '
              'after, current | extreme N | current needed A |')
        print('|---|---|---|---|---|---|')
        print('\n'.join(step_rows(t, r, f, i)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
