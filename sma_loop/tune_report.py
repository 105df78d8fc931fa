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

_HEADER = ('rank', 'poles or pi gains', 'deadband N', 'feedforward', 'IAE N*s', 'overshoot %',
           'slowest settling s', 'settled', 'RMS N', 'peak A', 'constraints')


def _num(value: float, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, float) and math.isinf(value):
        return 'not settled'
    return fmt.format(value)


def _row(rank: str, o: Outcome, start: Optional[Candidate]) -> List[str]:
    c, s = o.candidate, o.score
    name = c.setting() + (' (start file)' if c == start else '')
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
    if start is not None and start.ran and all(o.candidate != start_candidate for o in ranked):
        rows.append(_row('-', start, start_candidate)[:-1] + ['not a candidate (kinds)'])
    if start is not None and not start.ran:
        c = start.candidate
        rows.append(['-', f'{c.setting()} (start file)',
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
    if c.is_pi:
        lines = [f'chosen: model.kind pi, kp {c.gains[0]:.6g} A/N, ki {c.gains[1]:.6g} '
                 f'A/(N s), error_deadband {c.error_deadband:g} N, feedforward false']
    else:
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
        out.writerow(['kind', 'lambda1', 'lambda2', 'kp A/N', 'ki A/(N s)', 'error_deadband N',
                      'feedforward', 'IAE N*s', 'overshoot %', 'slowest settling s', 'settled',
                      'RMS N', 'peak A', 'constraints', 'skipped'])
        for o in outcomes:
            head = _csv_head(o.candidate)
            if o.ran:
                s = o.score
                out.writerow(head + [s.iae, s.overshoot, s.worst_settling_time, s.settled,
                                     s.rms_error, s.peak_current,
                                     '; '.join(o.violations) or 'met', ''])
            else:
                out.writerow(head + [''] * 7 + [o.failure])


def _csv_head(c: Candidate) -> List[Any]:
    """Return a candidate's kind, poles (blank for pi), gains (blank for poles), options."""
    poles = list(c.poles) if not c.is_pi else ['', '']
    gains = list(c.gains) if c.is_pi else ['', '']
    return [c.kind or 'file'] + poles + gains + [c.error_deadband, c.feedforward]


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
        if o.candidate.is_pi:          # no poles: in the table and candidates.csv only
            continue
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
    if not start.is_pi:
        ax.plot(*start.poles, 'o', mfc='none', mec='r', ms=10, mew=1.5, label='start file')
    if best is not None and not best.candidate.is_pi:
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


# --- plant:=live: the trials on the wire ---------------------------------------------------
LIVE_TRIALS = 'trials.csv'
LIVE_PLOT = 'trials.png'
#: the report files of a live run (the bag of every trial is ``BAGS``/``LIVE_BAG``)
LIVE_FILES = (TABLE, LIVE_TRIALS, SUMMARY, LIVE_PLOT, TRACE_PLOT)
LIVE_BAG = 'live'

_LIVE_HEADER = ('trial', 'origin', 'poles or pi gains', 'deadband N', 'feedforward', 'IAE N*s',
                'overshoot %', 'mean |e| N', 'ripple N', 'swing A', 'wire s', 'constraints')


def _live_cells(trial, chosen) -> List[str]:
    c, s = trial.candidate, trial.score
    head = [str(trial.number) + (' (chosen)' if trial is chosen else ''), trial.origin,
            c.setting(), f'{c.error_deadband:g}',
            'true' if c.feedforward else 'false']
    if s is None:
        return head + ['-'] * 5 + [f'{trial.wire_time:.0f}', trial.aborted or 'not run']
    return head + [f'{s.iae:.3f}', f'{s.overshoot:.1f}', f'{s.mean_abs_error:.3f}',
                   f'{s.ripple:.3f}', f'{s.swing:.3f}', f'{trial.wire_time:.0f}',
                   '; '.join(trial.violations) or 'met']


def format_trials(trials: Sequence[Any], chosen: Optional[Any] = None) -> str:
    """Return the live trials in the order they ran as a Markdown table."""
    rows = [_live_cells(t, chosen) for t in trials]
    widths = [max(len(r[i]) for r in [list(_LIVE_HEADER)] + rows)
              for i in range(len(_LIVE_HEADER))]

    def line(cells: Sequence[str]) -> str:
        return '| ' + ' | '.join(c.ljust(w) for c, w in zip(cells, widths)) + ' |'

    rule = '|' + '|'.join('-' * (w + 2) for w in widths) + '|'
    return '\n'.join([line(_LIVE_HEADER), rule] + [line(r) for r in rows])


def live_summary(settings: Dict[str, Any], trials: Sequence[Any], chosen: Optional[Any],
                 start_values: Dict[str, Any]) -> Dict[str, Any]:
    """Return the JSON summary of a live run: settings, every trial, the chosen one."""
    def entry(t) -> Dict[str, Any]:
        data: Dict[str, Any] = {'trial': t.number, 'origin': t.origin,
                                'parameters': t.parameters or t.candidate.parameters(),
                                'wire_time': t.wire_time, 'model_iae': t.model_iae}
        if t.score is not None:
            s = t.score
            data.update(iae=s.iae, overshoot=s.overshoot, mean_abs_error=s.mean_abs_error,
                        ripple=s.ripple, swing=s.swing, violations=list(t.violations),
                        levels=[vars(level) for level in s.levels])
        else:
            data['aborted'] = t.aborted
        return data

    return {'settings': settings, 'start': start_values,
            'trials': [entry(t) for t in trials],
            'chosen': entry(chosen) if chosen is not None else None,
            'counts': {'trials': len(trials), 'ran': sum(t.score is not None for t in trials),
                       'feasible': sum(t.feasible for t in trials),
                       'wire_time': sum(t.wire_time for t in trials)}}


def plot_trials(path: str, trials: Sequence[Any], title: str) -> None:
    """Draw every trial's force and command one after the other on the wire's time."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    fig, (ax_f, ax_i) = plt.subplots(2, 1, sharex=True, figsize=(10, 6),
                                     gridspec_kw={'height_ratios': [2, 1]})
    offset = 0.0
    for t in trials:
        if not t.time:
            continue
        x = np.asarray(t.time) + offset
        ax_f.plot(x, t.reference, 'k--', lw=0.8)
        line, = ax_f.plot(x, t.force, lw=0.9, label=f'{t.number}')
        ax_i.step(x, np.asarray(t.command) * 1e3, where='post', lw=0.7, color=line.get_color())
        ax_f.axvline(offset, color='0.8', lw=0.6)
        offset = x[-1]
    ax_f.set_ylabel('force [N]')
    ax_f.set_title(title, fontsize=9)
    ax_f.grid(True, alpha=0.3)
    ax_f.legend(loc='upper right', fontsize=6, ncol=8, title='trial', title_fontsize=6)
    ax_i.set_ylabel('current [mA]')
    ax_i.set_xlabel('wire time [s] (trials one after another)')
    ax_i.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_live_report(folder: str, trials: Sequence[Any], chosen: Optional[Any],
                      data: Dict[str, Any], title: str) -> None:
    """Write ``LIVE_FILES`` into ``folder`` (a staging folder of ``NewFiles``)."""
    with open(os.path.join(folder, TABLE), 'w') as f:
        f.write(format_trials(trials, chosen) + '\n')
    with open(os.path.join(folder, LIVE_TRIALS), 'w', newline='') as f:
        out = csv.writer(f)
        out.writerow(['trial', 'origin', 'kind', 'lambda1', 'lambda2', 'kp A/N', 'ki A/(N s)',
                      'error_deadband N', 'feedforward', 'IAE N*s', 'overshoot %', 'mean |e| N',
                      'ripple N', 'swing A',
                      'wire time s', 'model IAE N*s', 'constraints', 'aborted'])
        for t in trials:
            c, s = t.candidate, t.score
            scores = ([s.iae, s.overshoot, s.mean_abs_error, s.ripple, s.swing]
                      if s is not None else [''] * 5)
            out.writerow([t.number, t.origin] + _csv_head(c) + scores + [
                t.wire_time, '' if t.model_iae is None else t.model_iae,
                ('; '.join(t.violations) or 'met') if s is not None else '', t.aborted])
    with open(os.path.join(folder, SUMMARY), 'w') as f:
        json.dump(data, f, indent=2, allow_nan=False, default=str)
        f.write('\n')
    plot_trials(os.path.join(folder, LIVE_PLOT), trials, title)
    shown = {f'trial {t.number} ({t.origin})': t for t in trials[:1]}
    if chosen is not None:
        shown[f'chosen: trial {chosen.number}'] = chosen
    traces = {name: Trace(t.time, t.reference, t.force, t.command)
              for name, t in shown.items() if t.time}
    if traces:
        plot_runs(traces, title, os.path.join(folder, TRACE_PLOT))
