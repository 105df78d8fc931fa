"""
What ``tune`` prints and writes: the ranked table, the comparison, the report folder.

Pure python and matplotlib (Agg).  The report folder holds ``FILES``:
the ranked table (Markdown), every candidate with its scores or the reason
it was skipped (CSV), a summary (JSON), the IAE over the pole grid and the
best run's trace against the start file's (PNG).  ``tune`` stages them
with ``sma_control.output_files.NewFiles``: all are placed, or none.
"""
import csv
import json
import math
import os
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from sma_control.report import plot_runs, Trace
from sma_loop.sweep import Candidate, Outcome

TABLE = 'table.md'
CANDIDATES = 'candidates.csv'
SUMMARY = 'summary.json'
GRID_PLOT = 'iae_grid.png'
TRACE_PLOT = 'best_trace.png'
FILES = (TABLE, CANDIDATES, SUMMARY, GRID_PLOT, TRACE_PLOT)
#: the report's folder of run bags, and the runs in it (rosbag2 folders)
BAGS = 'bags'
START_BAG = 'start_file'
TUNED_BAG = 'tuned'

_HEADER = ('rank', 'poles', 'deadband N', 'feedforward', 'IAE N*s', 'overshoot %',
           'slowest settling s', 'settled', 'RMS N', 'peak A', 'constraints')


def _num(value: float, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, float) and math.isinf(value):
        return 'not settled'
    return fmt.format(value)


def _row(rank: str, o: Outcome, start: Optional[Candidate]) -> List[str]:
    c, s = o.candidate, o.score
    name = f'[{c.poles[0]:.3g}, {c.poles[1]:.3g}]' + (' (start file)' if c == start else '')
    return [rank, name, f'{c.error_deadband:g}', 'true' if c.feedforward else 'false',
            _num(s.iae, '{:.3f}'), _num(s.overshoot, '{:.1f}'),
            _num(s.worst_settling_time, '{:.2f}'), s.settled, _num(s.rms_error, '{:.3f}'),
            _num(s.peak_current, '{:.3f}'), '; '.join(o.violations) or 'met']


def format_ranked(ranked: Sequence[Outcome], start: Optional[Outcome],
                  top: Optional[int] = None) -> str:
    """Return the ranked candidates as a Markdown table (the start file's row always in)."""
    rows = []
    start_candidate = start.candidate if start is not None else None
    for i, o in enumerate(ranked, start=1):
        if top is None or i <= top or o.candidate == start_candidate:
            rows.append(_row(str(i), o, start_candidate))
    if start is not None and not start.ran:
        c = start.candidate
        rows.append(['-', f'[{c.poles[0]:.3g}, {c.poles[1]:.3g}] (start file)',
                     f'{c.error_deadband:g}', str(c.feedforward).lower()]
                    + ['-'] * 6 + [f'skipped: {start.failure}'])
    widths = [max(len(r[i]) for r in [list(_HEADER)] + rows) for i in range(len(_HEADER))]

    def line(cells: Sequence[str]) -> str:
        return '| ' + ' | '.join(c.ljust(w) for c, w in zip(cells, widths)) + ' |'

    rule = '|' + '|'.join('-' * (w + 2) for w in widths) + '|'
    return '\n'.join([line(_HEADER), rule] + [line(r) for r in rows])


def _value(value: float, unit: str, fmt: str) -> str:
    text = _num(value, fmt)
    return text if text in ('-', 'not settled') else f'{text} {unit}'


def _change(new: float, old: float, unit: str, fmt: str = '{:.3f}',
            relative: bool = True) -> str:
    text = f'{_value(new, unit, fmt)} (start file {_value(old, unit, fmt)}'
    if relative and math.isfinite(new) and math.isfinite(old) and old > 0.0:
        text += f', {100.0 * (new - old) / old:+.1f} %'
    return text + ')'


def comparison(best: Outcome, start: Outcome) -> List[str]:
    """Return the lines that set the chosen candidate against the start file."""
    c = best.candidate
    lines = [f'chosen: poles [{c.poles[0]:.6g}, {c.poles[1]:.6g}], error_deadband '
             f'{c.error_deadband:g} N, feedforward {str(c.feedforward).lower()}']
    if best.candidate == start.candidate:
        lines.append('  the start file is the best of the candidates: its settings are kept')
    if not start.ran:
        lines.append(f'  the start file itself was skipped: {start.failure}')
        s = best.score
        lines.append(f'  IAE {s.iae:.3f} N*s, worst overshoot {_num(s.overshoot, "{:.1f}")} %')
        return lines
    b, s = best.score, start.score
    overshoot = _change(b.overshoot, s.overshoot, '%', '{:.1f}', relative=False)
    settling = _change(b.worst_settling_time, s.worst_settling_time, 's', '{:.2f}',
                       relative=False)
    lines += [f'  IAE {_change(b.iae, s.iae, "N*s")}',
              f'  worst step overshoot {overshoot}',
              f'  slowest settling {settling}',
              f'  RMS error {_change(b.rms_error, s.rms_error, "N")}']
    if start.violations:
        lines.append(f'  the start file misses the constraints: {"; ".join(start.violations)}')
    return lines


def summary(settings: Dict[str, Any], ranked: Sequence[Outcome], start: Outcome,
            best: Optional[Outcome], failed: Sequence[Outcome]) -> Dict[str, Any]:
    """Return the JSON summary of a tune run."""
    def entry(o: Outcome) -> Dict[str, Any]:
        data: Dict[str, Any] = dict(o.candidate.parameters())
        if o.ran:
            s = o.score
            data.update(iae=s.iae, overshoot=_finite(s.overshoot),
                        worst_settling_time=_finite(s.worst_settling_time),
                        rms_error=s.rms_error, peak_current=s.peak_current, settled=s.settled,
                        violations=list(o.violations))
        else:
            data['skipped'] = o.failure
        return data

    return {'settings': settings, 'start': entry(start),
            'chosen': entry(best) if best is not None else None,
            'counts': {'ran': len(ranked), 'feasible': sum(o.feasible for o in ranked),
                       'skipped': len(failed)},
            'skipped': [entry(o) for o in failed]}


def _finite(value: float) -> Optional[float]:
    return value if math.isfinite(value) else None


def write_candidates_csv(path: str, outcomes: Sequence[Outcome]) -> None:
    """Write every candidate: its options, its scores or why it was skipped."""
    with open(path, 'w', newline='') as f:
        out = csv.writer(f)
        out.writerow(['lambda1', 'lambda2', 'error_deadband N', 'feedforward', 'IAE N*s',
                      'overshoot %', 'slowest settling s', 'settled', 'RMS N', 'peak A',
                      'constraints', 'skipped'])
        for o in outcomes:
            c = o.candidate
            head = [c.poles[0], c.poles[1], c.error_deadband, c.feedforward]
            if o.ran:
                s = o.score
                out.writerow(head + [s.iae, s.overshoot, s.worst_settling_time, s.settled,
                                     s.rms_error, s.peak_current,
                                     '; '.join(o.violations) or 'met', ''])
            else:
                out.writerow(head + [''] * 7 + [o.failure])


def plot_grid(path: str, grid: Sequence[float], outcomes: Sequence[Outcome],
              best: Optional[Outcome], start: Candidate, title: str) -> None:
    """Draw the IAE over the pole grid (best option per cell; constraints and skips marked)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import colors, pyplot as plt

    n = len(grid)
    where = {p: i for i, p in enumerate(grid)}
    iae = np.full((n, n), np.nan)
    meets = np.zeros((n, n), dtype=bool)
    skipped = np.zeros((n, n), dtype=bool)
    for o in outcomes:
        a, b = o.candidate.poles
        if a not in where or b not in where:
            continue
        for i, j in {(where[a], where[b]), (where[b], where[a])}:
            if not o.ran:
                skipped[j, i] = np.isnan(iae[j, i]) or skipped[j, i]
                continue
            value = o.score.iae
            better = np.isnan(iae[j, i]) or (o.feasible, -value) > (meets[j, i], -iae[j, i])
            if better:
                iae[j, i], meets[j, i], skipped[j, i] = value, o.feasible, False
    fig, ax = plt.subplots(figsize=(6.4, 5.4))
    step = 1.0 / n
    finite = iae[np.isfinite(iae)]
    norm = colors.Normalize(vmin=finite.min(), vmax=finite.max()) if finite.size else None
    image = ax.imshow(iae, origin='lower', extent=(0, 1, 0, 1), cmap='viridis_r', norm=norm,
                      interpolation='nearest')
    fig.colorbar(image, ax=ax, label='IAE [N s] (lower is better)')
    for j in range(n):
        for i in range(n):
            x, y = (i + 0.5) * step, (j + 0.5) * step
            if skipped[j, i]:
                ax.plot(x, y, 'x', color='0.3', ms=6)
            elif np.isfinite(iae[j, i]) and not meets[j, i]:
                ax.add_patch(plt.Rectangle((i * step, j * step), step, step, fill=False,
                                           hatch='///', edgecolor='w', lw=0))
    ax.plot(*start.poles, 'o', mfc='none', mec='r', ms=10, mew=1.5, label='start file')
    if best is not None:
        ax.plot(*best.candidate.poles, '*', color='gold', mec='k', ms=15, label='chosen')
    ax.set_xlabel('lambda1')
    ax.set_ylabel('lambda2')
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title(title, fontsize=9)
    ax.legend(loc='lower left', fontsize=8, title='hatched: misses a constraint; x: skipped',
              title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(folder: str, table: str, outcomes: Sequence[Outcome],
                 data: Dict[str, Any], grid: Sequence[float], best: Optional[Outcome],
                 start: Candidate, traces: Dict[str, Trace], title: str,
                 warmup: float) -> None:
    """Write ``FILES`` into ``folder`` (a staging folder of ``output_files.NewFiles``)."""
    with open(os.path.join(folder, TABLE), 'w') as f:
        f.write(table + '\n')
    write_candidates_csv(os.path.join(folder, CANDIDATES), outcomes)
    with open(os.path.join(folder, SUMMARY), 'w') as f:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write('\n')
    plot_grid(os.path.join(folder, GRID_PLOT), grid, outcomes, best, start, title)
    plot_runs(traces, title, os.path.join(folder, TRACE_PLOT), warmup)
