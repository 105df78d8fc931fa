"""
Closed-loop traces, their scores, the comparison table and the plots of the demo.

Pure numpy and matplotlib (Agg): no ROS, so a trace from any source (the
in-process demo, a bag, a test) is scored and drawn the same way.
"""
from dataclasses import dataclass
import math
import os
from typing import Dict, List, Sequence

import numpy as np

from sma_control.metrics import step_metrics, tracking_metrics

#: floor of the 2 % settling band [N]: about two 2 g quanta of the rig's load
#: cell plus its noise, so that a small step can settle at all
SETTLING_FLOOR = 0.05
#: smallest reference step scored [N]: on a smaller one the 2 g quanta and the
#: hysteresis ripple (a few 0.01 N) read as tens of percent of overshoot
SCORED_STEP = 1.0


@dataclass
class Trace:
    """One run, one row per force sample: time [s], reference [N], force [N], current [A]."""

    time: Sequence[float]
    reference: Sequence[float]
    force: Sequence[float]
    current: Sequence[float]

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.reference = np.asarray(self.reference, dtype=float)
        self.force = np.asarray(self.force, dtype=float)
        self.current = np.asarray(self.current, dtype=float)
        lengths = {len(self.time), len(self.reference), len(self.force), len(self.current)}
        if len(lengths) != 1:
            raise ValueError(f'trace columns must have equal lengths, got {sorted(lengths)}')

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.time)


@dataclass(frozen=True)
class Score:
    """The table row of one run (step columns are NaN for trajectories without steps)."""

    preset: str
    trajectory: str
    controller: str
    overshoot: float      # %, worst step
    rise_time: float      # s, mean over the steps that reached 90 %
    settling_time: float  # s, mean over the steps that settled
    settled: str          # 'settled/steps'
    rms_error: float      # N
    max_error: float      # N
    iae: float            # N s
    peak_current: float   # A
    worst_settling_time: float = math.nan   # s, slowest step; inf if one did not settle


def _mean(values: List[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.mean(finite)) if finite else math.nan


def score(trace: Trace, preset: str, trajectory: str, controller: str,
          warmup: float, min_band: float = SETTLING_FLOOR,
          min_step: float = SCORED_STEP) -> Score:
    """Score a run: steps after ``warmup`` and tracking error from ``warmup`` on."""
    start = trace.time[0] + warmup
    keep = trace.time >= start
    steps = step_metrics(trace.time[keep], trace.reference[keep], trace.force[keep],
                         min_step=min_step, min_band=min_band)
    tracking = tracking_metrics(trace.time, trace.reference, trace.force, trace.current,
                                start_time=start)
    if steps:
        overshoot = max(s.overshoot for s in steps)
        rise = _mean([s.rise_time for s in steps])
        settling = _mean([s.settling_time for s in steps])
        settled = f'{sum(s.settled for s in steps)}/{len(steps)}'
        worst = max(s.settling_time if s.settled else math.inf for s in steps)
    else:
        overshoot = rise = settling = worst = math.nan
        settled = '-'
    return Score(preset, trajectory, controller, overshoot, rise, settling, settled,
                 tracking.rms_error, tracking.max_error, tracking.iae, tracking.peak_current,
                 worst)


_COLUMNS = (
    ('preset', 'preset', '{}'), ('trajectory', 'trajectory', '{}'),
    ('controller', 'controller', '{}'), ('overshoot', 'overshoot %', '{:.1f}'),
    ('rise_time', 'rise s', '{:.2f}'), ('settling_time', 'settle s', '{:.2f}'),
    ('settled', 'settled', '{}'), ('rms_error', 'RMS N', '{:.3f}'),
    ('max_error', 'max N', '{:.3f}'), ('iae', 'IAE N*s', '{:.2f}'),
    ('peak_current', 'peak A', '{:.3f}'),
)


def _cell(value: object, fmt: str) -> str:
    if isinstance(value, float) and math.isnan(value):
        return '-'
    return fmt.format(value)


def format_table(scores: Sequence[Score]) -> str:
    """Return the scores as one aligned text table (a Markdown table, too)."""
    header = [title for _, title, _ in _COLUMNS]
    rows = [[_cell(getattr(s, name), fmt) for name, _, fmt in _COLUMNS] for s in scores]
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        return '| ' + ' | '.join(c.rjust(w) if i > 2 else c.ljust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + ' |'

    rule = '|' + '|'.join('-' * (w + 1) + (':' if i > 2 else '-')
                          for i, w in enumerate(widths)) + '|'
    return '\n'.join([line(header), rule] + [line(r) for r in rows])


def write_csv(scores: Sequence[Score], path: str) -> None:
    """Write the scores as CSV (one row per run, units in the header)."""
    with open(path, 'w') as f:
        f.write(','.join(title for _, title, _ in _COLUMNS) + '\n')
        for s in scores:
            f.write(','.join(str(getattr(s, name)) for name, _, _ in _COLUMNS) + '\n')


def plot_runs(traces: Dict[str, Trace], title: str, path: str, warmup: float = 0.0) -> None:
    """Draw reference, force and current over time, one colour per controller, to a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    fig, (ax_f, ax_i) = plt.subplots(2, 1, sharex=True, figsize=(9, 6),
                                     gridspec_kw={'height_ratios': [2, 1]})
    first = next(iter(traces.values()))
    t0 = first.time[0]
    ax_f.plot(first.time - t0, first.reference, 'k--', lw=1.2, label='reference')
    for name, trace in traces.items():
        line, = ax_f.plot(trace.time - t0, trace.force, lw=1.0, label=name)
        ax_i.step(trace.time - t0, trace.current * 1e3, where='post', lw=0.8,
                  color=line.get_color(), label=name)
    if warmup > 0.0:
        for ax in (ax_f, ax_i):
            ax.axvspan(0.0, warmup, color='0.9', zorder=0)
        ax_f.text(0.2, 0.02, 'warm-up (not scored)', transform=ax_f.get_xaxis_transform(),
                  fontsize=7, color='0.4')
    ax_f.set_ylabel('force [N]')
    ax_f.set_title(title)
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(loc='best', fontsize=8)
    ax_i.set_ylabel('current [mA]')
    ax_i.set_xlabel('time [s]')
    ax_i.grid(True, alpha=0.3)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
