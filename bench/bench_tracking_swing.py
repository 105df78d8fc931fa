"""
The price of ``tracking_poles``: how much the current swings while the reference moves.

    python bench/bench_tracking_swing.py

Runs config/flexinol_hysteresis.yaml on flexinol_ht (seed 0, in process,
``sma_loop.engine``) on the demo's 0.05 Hz sine, once with the default
``tracking_poles`` and once with ``tracking_poles`` equal to ``poles``, and
prints, over a descent (28.5-33.5 s, clear of the 0 and 0.4 A limits), how
far the current departs from its own 0.45 s moving mean, with the RMS
error of the run.  Not a test: it prints.
"""
import os

import numpy as np

from sma_control.core.parameters import load_params_file
from sma_control.report import score
from sma_control.trajectories import paper_trajectories
from sma_loop.engine import LoopController, run_loop, WirePlant

FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                    'flexinol_hysteresis.yaml')
WINDOW = (28.5, 33.5)     # s: a descent of the sine
MEAN_SAMPLES = 9          # 0.45 s at 20 Hz


def main() -> None:
    """Run both variants and print one row each."""
    trajectory = paper_trajectories()['sine_0.05Hz']
    base = load_params_file(FILE)
    print('| variant | mean current A | swing RMS mA | swing max mA | tracking RMS N |')
    print('|---|---:|---:|---:|---:|')
    for label, extra in (('tracking_poles default', {}),
                         ('tracking_poles = poles', {'tracking_poles': list(base['poles'])})):
        controller = LoopController.from_parameters({**base, **extra})
        run = run_loop(controller, WirePlant('flexinol_ht', seed=0), trajectory.waveform,
                       trajectory.duration)
        t, current = run.trace.time, run.trace.current
        part = current[(t > WINDOW[0]) & (t < WINDOW[1])]
        trend = np.convolve(part, np.ones(MEAN_SAMPLES) / MEAN_SAMPLES, mode='same')
        swing = (part - trend)[MEAN_SAMPLES:-MEAN_SAMPLES]
        rms = score(run.trace, 'flexinol_ht', trajectory.name, label, trajectory.warmup)
        print(f'| {label} | {part.mean():.3f} | {1e3 * swing.std():.0f} | '
              f'{1e3 * np.max(np.abs(swing)):.0f} | {rms.rms_error:.3f} |')


if __name__ == '__main__':
    main()
