"""
What identify tells its user about an identification: console text, summary.json, plots.

The console text (``console_lines``) is what ``identify`` prints; the
provenance comments (``identify_comments``) head the parameter file that
``param_file.params_text`` writes; the report folder (``write_report``)
holds the machine-readable summary, the SDP estimates and the plots: the
paper's (Figs. 3 and 4, a1 against chi), the hysteresis model's (simulated
force, the operator's loops) and the validation figure.  The lines both
texts share (``model_lines``, ``validation_line``) are written once.

Plots of an hour at 1 kHz would draw millions of points for nothing, so the
time plots draw at most ``MAX_PLOT_POINTS`` evenly strided samples and say so
in their title.  Which files a report has depends on the kinds fitted
(``report_files``); ``FILES`` lists every name a report can have.
"""
import dataclasses
import json
import math
import os
from typing import List, Optional, TYPE_CHECKING

import numpy as np

from sma_control.core.hysteresis import first_order
from sma_control.ident.hysteresis_fit import HysteresisFit
from sma_control.ident.model_fits import Comparison, rt2_rank
from sma_control.ident.pipeline import Identification, InputFit
from sma_control.ident.sriv import SrivResult
from sma_control.ident.structure_search import format_table, row_summary

if TYPE_CHECKING:
    from sma_control.ident.identify_bag import IdentifyResult

MAX_PLOT_POINTS = 20000
SUMMARY = 'summary.json'
SDP_CSV = 'sdp_a1.csv'
DATA_PLOT = 'data.png'
TVP_PLOTS = ('fit.png', 'a1_chi.png')
HYSTERESIS_PLOTS = ('hysteresis_fit.png', 'hysteresis_loops.png')
VALIDATION_PLOT = 'validation.png'
FILES = (SUMMARY, SDP_CSV, DATA_PLOT) + TVP_PLOTS + HYSTERESIS_PLOTS + (VALIDATION_PLOT,)


def report_names(tvp: bool, hysteresis: bool) -> List[str]:
    """Return the files of a report with the TVP pipeline's and/or the hysteresis fit's parts."""
    names = [SUMMARY, DATA_PLOT]
    if tvp:
        names += [SDP_CSV, *TVP_PLOTS]
    if hysteresis:
        names += list(HYSTERESIS_PLOTS)
    return names + [VALIDATION_PLOT]


def report_files(comp: Comparison) -> List[str]:
    """Return the files a report of ``comp`` consists of."""
    return report_names(comp.ident is not None, comp.hysteresis is not None)


def _f(v) -> Optional[float]:
    v = float(v)
    return v if math.isfinite(v) else None


def _linear(res: SrivResult, one_step: Optional[float] = None) -> dict:
    s = res.structure
    out = {'structure': [s.n, s.m, s.delay], 'a': list(res.model.a[1:]),
           'b': list(res.model.b), 'std_errors': [_f(v) for v in res.std_errors],
           'yic': _f(res.yic), 'rt2_simulation': _f(res.rt2),
           'iterations': res.iterations, 'converged': res.converged,
           'stable': res.model.is_stable()}
    if one_step is not None:
        out['rt2_one_step'] = _f(one_step)
    return out


def fit_summary(fit: InputFit) -> dict:
    """Everything about one input transform."""
    return {
        'scaling': dataclasses.asdict(fit.units),
        'search_samples': fit.search_samples,
        'table': [row_summary(i, r) for i, r in enumerate(fit.search, start=1)],
        'linear_first_order': _linear(fit.linear, fit.linear_rt2_one_step),
        'best_linear': _linear(fit.best),
        'sdp': {'nvr': _f(fit.sdp.nvr), 'b1': _f(fit.sdp.b1), 'iterations': fit.sdp.iterations,
                'converged': fit.sdp.converged, 'rt2_one_step': _f(fit.sdp.r2),
                'points': int(len(fit.sdp.chi)), 'binned': fit.sdp.binned,
                'wls_fit': {'a1': list(fit.sdp_fit.coefficients),
                            'std_errors': [_f(v) for v in fit.sdp_fit.std_errors]}},
        'tvp': {'b1': fit.tvp.b1, 'a1': list(fit.tvp.a1),
                'rt2_simulation': _f(fit.tvp_rt2_sim),
                'rt2_one_step': _f(fit.tvp_rt2_one_step),
                # largest input with a steady state; null: none up to twice the data's range
                'steady_input_limit': _f(fit.tvp_steady_input_limit),
                'statically_sound': fit.tvp_statically_sound},
    }


def hysteresis_summary(fit: HysteresisFit) -> dict:
    """Everything about the hysteresis fit."""
    m = fit.model
    return {
        'tau_s': m.tau, 'intervals': m.intervals, 'cells': len(m.weights),
        'nonzero_weights': int(sum(w > 0.0 for w in m.weights)),
        'nonzero_reversible_weights': int(sum(w > 0.0 for w in m.reversible_weights)),
        'force_offset': m.force_offset, 'current_scale': m.current_scale,
        'thresholds': list(m.thresholds), 'rt2_simulation': _f(fit.rt2),
        'decimation': fit.decimation,
        'tau_scan': [{'tau_s': t, 'rt2': _f(r)} for t, r in fit.tau_scan],
        'grid_scan': [{'intervals': n, 'rt2_held_out': _f(r)} for n, r in fit.grid_scan],
        'notes': list(fit.notes),
    }


def summary(result: 'IdentifyResult') -> dict:
    """Return the whole summary, ready for JSON."""
    comp = result.comparison
    val = comp.validation
    out = {
        'tool': 'sma_control identify',
        **result.provenance,
        'samples': result.samples,
        'period_s': result.period,
        'rate_hz': 1.0 / result.period,
        'notes': list(result.notes),
        'written_model': comp.chosen,
        'validation': {
            'rt2': _f(comp.written.validation_rt2), 'bag': val.bag, 'samples': val.samples,
            'held_out': val.held_out, 'first_sample': val.start, 'kind': comp.chosen},
        'models': {k: {'rt2_fit': _f(r.fit_rt2), 'rt2_validation': _f(r.validation_rt2),
                       'refused': r.refused}
                   for k, r in comp.results.items()},
    }
    if comp.ident is not None:
        out['chosen_input'] = comp.ident.chosen
        out['inputs'] = {name: fit_summary(fit) for name, fit in comp.ident.fits.items()}
        out['table_text'] = {n: format_table(f.search) for n, f in comp.ident.fits.items()}
    if comp.hysteresis is not None:
        out['hysteresis'] = hysteresis_summary(comp.hysteresis)
    return out


def write_report(folder: str, result: 'IdentifyResult') -> List[str]:
    """Write every file of the report of ``result`` into ``folder``; return their names."""
    comp = result.comparison
    write_json(os.path.join(folder, SUMMARY), summary(result))
    if comp.ident is not None:
        write_sdp_csv(os.path.join(folder, SDP_CSV), comp.ident.fit)
    a = result.aligned
    plot_all(folder, comp, a.t, a.force, a.current, a.period)
    return report_files(comp)


def write_json(path: str, data: dict) -> None:
    """Write ``data`` as indented JSON."""
    with open(path, 'w') as f:
        json.dump(data, f, indent=2)
        f.write('\n')


def write_sdp_csv(path: str, fit: InputFit) -> None:
    """Write the SDP estimates: chi, a1, standard error, samples in each point."""
    data = np.column_stack([fit.sdp.chi, fit.sdp.a1, fit.sdp.se, fit.sdp.counts])
    np.savetxt(path, data, delimiter=',', header='chi,a1,se,count', comments='',
               fmt=['%.10g', '%.10g', '%.6g', '%d'])


def _stride(n: int) -> int:
    return max(1, int(math.ceil(n / MAX_PLOT_POINTS)))


def _every(n: int) -> str:
    k = _stride(n)
    return f' (every {k}th sample)' if k > 1 else ''


def plot_all(folder: str, comp: Comparison, t: np.ndarray, force: np.ndarray,
             current: np.ndarray, period: float) -> List[str]:
    """Write the PNGs of ``report_files`` into ``folder``; return their paths."""
    import matplotlib
    matplotlib.use('Agg')

    paths = [_plot_data(folder, t, force, current, period)]
    if comp.ident is not None:
        paths += _plot_tvp(folder, comp.ident, t, force)
    if comp.hysteresis is not None:
        paths += _plot_hysteresis(folder, comp.hysteresis, t, force, current)
    paths.append(_plot_validation(folder, comp, t, period))
    return paths


def _plot_data(folder: str, t, force, current, period: float) -> str:
    import matplotlib.pyplot as plt
    k = _stride(len(t))
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5))
    ax1.plot(t[::k], current[::k], lw=0.8)
    ax1.set_ylabel('current [A]')
    ax1.set_title(f'Identification data, {len(t)} samples at {1 / period:.4g} Hz'
                  f'{_every(len(t))}')
    ax2.plot(t[::k], force[::k], lw=0.8, color='C1')
    ax2.set_ylabel('force [N]')
    ax2.set_xlabel('time [s]')
    return _save(fig, folder, DATA_PLOT)


def _plot_tvp(folder: str, ident: Identification, t, force) -> List[str]:
    import matplotlib.pyplot as plt
    fit = ident.fit
    k = _stride(len(t))
    sub = _every(len(t))
    paths = []
    units = fit.units
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t[::k], force[::k], lw=1.0, color='k', label='measured')
    ax.plot(t[::k], units.y_to_force(fit.linear_sim)[::k], lw=0.9, color='C0',
            label=f'linear {{1,1,1}}, R_T^2 = {fit.linear.rt2:.3f} (simulation)')
    ax.plot(t[::k], units.y_to_force(fit.tvp_sim)[::k], lw=0.9, color='C3',
            label=f'TVP, R_T^2 = {fit.tvp_rt2_sim:.3f} (simulation)')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('force [N]')
    ax.set_title(f'Measured and simulated output, input = {fit.input}{sub}')
    ax.legend(loc='best', fontsize=8)
    paths.append(_save(fig, folder, 'fit.png'))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    sdp = fit.sdp
    ax.fill_between(sdp.chi, sdp.a1 - 2 * sdp.se, sdp.a1 + 2 * sdp.se, color='C0', alpha=0.25,
                    label='SDP estimate +/- 2 standard errors')
    ax.plot(sdp.chi, sdp.a1, color='C0', lw=1.0)
    grid = np.linspace(float(sdp.chi.min()), float(sdp.chi.max()), 200)
    ax.plot(grid, fit.tvp.a1_of_chi(grid), color='C3', lw=1.5,
            label='TVP model: a1 = ' + ' + '.join(
                f'{c:.4g}' + (f' chi^{i}' if i > 1 else ' chi' if i else '')
                for i, c in enumerate(fit.tvp.a1)))
    lo = min(float(np.min(fit.tvp.a1_of_chi(grid))), float(np.percentile(sdp.a1, 5)))
    hi = max(float(np.max(fit.tvp.a1_of_chi(grid))), float(np.percentile(sdp.a1, 95)))
    pad = max(hi - lo, 0.01)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel('chi = sqrt(y[k-1]) (model units)')
    ax.set_ylabel('a1')
    binned = f', {len(sdp.chi)} blocks of sorted samples' if sdp.binned else ''
    ax.set_title(f'State-dependent a1, NVR = {sdp.nvr:.3g}{binned}')
    ax.legend(loc='best', fontsize=8)
    paths.append(_save(fig, folder, 'a1_chi.png'))
    return paths


def _plot_hysteresis(folder: str, fit: HysteresisFit, t, force, current) -> List[str]:
    import matplotlib.pyplot as plt
    m = fit.model
    k = _stride(len(t))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t[::k], force[::k], lw=1.0, color='k', label='measured')
    ax.plot(t[::k], fit.simulated[::k], lw=0.9, color='C2',
            label=f'hysteresis model, R_T^2 = {fit.rt2:.4f} (simulation from rest)')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('force [N]')
    ax.set_title(f'Measured and simulated force: Preisach on {m.intervals} intervals, '
                 f'tau = {m.tau:.3g} s{_every(len(t))}')
    ax.legend(loc='best', fontsize=8)
    paths = [_save(fig, folder, HYSTERESIS_PLOTS[0])]

    theta = np.empty(len(current))
    theta[0] = 0.0
    theta[1:] = first_order(m.power_array(current[:-1]), m.alpha, 0.0)
    fig, ax = plt.subplots(figsize=(7.5, 5))
    ax.plot(theta[::k], force[::k], '.', ms=1.5, color='0.6', label='measured')
    ax.plot(theta[::k], fit.simulated[::k], lw=0.7, color='C2', label='model on the data')
    state = m.initial_state()
    q = np.asarray(m.thresholds)
    sweep = np.concatenate([np.linspace(q[0], q[-1], 200), np.linspace(q[-1], q[0], 200)])
    ax.plot(sweep, [m.move_to(state, x) for x in sweep], lw=1.6, color='C3',
            label='major loop (cold -> full -> cold)')
    ax.set_xlabel(f'thermal state theta (normalised heating power; 1 = '
                  f'{m.current_scale:.3g} A held)')
    ax.set_ylabel('force [N]')
    ax.set_title('Hysteresis operator: force against thermal state')
    ax.legend(loc='best', fontsize=8)
    paths.append(_save(fig, folder, HYSTERESIS_PLOTS[1]))
    return paths


def _plot_validation(folder: str, comp: Comparison, t, period: float) -> str:
    import matplotlib.pyplot as plt
    val = comp.validation
    tv = t[val.start:] if val.held_out else np.arange(val.samples) * period
    k = _stride(len(tv))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(tv[::k], val.force[::k], lw=1.0, color='k', label='measured')
    colors = {'tvp': 'C3', 'linear': 'C0', 'hysteresis': 'C2'}
    for kind, res in comp.results.items():
        written = ' (written)' if kind == comp.chosen else ''
        ax.plot(tv[::k], res.validation_force[::k], lw=0.9, color=colors[kind],
                label=f'{kind}{written}: R_T^2 = {rt2_text(res.validation_rt2)}')
    where = (f'the last {val.samples} samples, held out of the fit' if val.held_out
             else f'{os.path.basename(val.bag)}, {val.samples} samples')
    ax.set_title(f'Validation, simulated from the first sample: {where}{_every(len(tv))}')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('force [N]')
    ax.legend(loc='best', fontsize=8)
    return _save(fig, folder, VALIDATION_PLOT)


def rt2_text(value: float) -> str:
    """Format an R_T^2, or say that the simulation diverged."""
    return f'{value:.4f}' if math.isfinite(value) else 'undefined (the simulation diverges)'


def _save(fig, folder: str, name: str) -> str:
    path = os.path.join(folder, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


# -- text: the console, and the lines the parameter file repeats ----------------------


def console_lines(result: 'IdentifyResult') -> List[str]:
    """Return what ``identify`` prints about ``result``: fits, validation, the choice."""
    comp = result.comparison
    requested = result.options.model
    lines = [f'identify: {result.bag.path}: {result.samples} samples at '
             f'{1 / result.period:.6g} Hz']
    lines += [f'  note: {n}' for n in result.notes]
    if comp.ident is not None:
        lines += _tvp_console(comp.ident, requested)
    if comp.hysteresis is not None:
        lines += [''] + hysteresis_lines(comp.hysteresis)
        if comp.hysteresis.grid_scan:
            lines.append('  grid (held-out R_T^2 of the last 25 %): ' + ', '.join(
                f'{n}: {rt2_text(r)}' for n, r in comp.hysteresis.grid_scan))
    lines += ['', validation_header(comp),
              '  model        R_T^2 fit (whole bag)   R_T^2 validation']
    for kind, res in comp.results.items():
        lines.append(f'  {kind:<12} {rt2_text(res.fit_rt2):<23} {rt2_text(res.validation_rt2)}')
    lines += [f'  {kind}: the controller would refuse it: {res.refused}'
              for kind, res in comp.results.items() if res.refused]
    why = 'as requested'
    if requested == 'auto':
        why = 'best validation R_T^2' + (' the controller accepts' if any(
            r.refused for r in comp.results.values()) else '')
    lines.append(f'writing model = {comp.chosen} ({why})')
    return lines


def _tvp_console(ident: Identification, requested: str) -> List[str]:
    lines: List[str] = []
    for name, fit in ident.fits.items():
        lines += ['', f'input = {name}: ranked structures (SRIV, {fit.search_samples} samples)',
                  format_table(fit.search, top=10),
                  f'  linear {{1,1,1}}: a1 = {fit.linear.model.a[1]:.6g}, '
                  f'b1 = {fit.linear.model.b[0]:.6g}, R_T^2 = {fit.linear.rt2:.4f} '
                  f'(simulation), {fit.linear_rt2_one_step:.4f} (one step ahead)',
                  f'  TVP: a1(chi) = {a1_text(fit.tvp.a1)}, b1 = {fit.tvp.b1:.6g}, '
                  f'R_T^2 = {rt2_text(fit.tvp_rt2_sim)} (simulation), '
                  f'{fit.tvp_rt2_one_step:.4f} (one step ahead); SDP NVR = {fit.sdp.nvr:.3g}']
    warning = ident.static_warning()
    if warning and requested in ('tvp', 'auto'):
        lines += ['', f'warning: {warning}']
    if ident.input_choice():
        lines += ['', ident.input_choice()]
    elif len(ident.fits) > 1:
        better = max(ident.fits, key=lambda k: rt2_rank(ident.fits[k].tvp_rt2_sim))
        lines += ['', f'better input (TVP R_T^2 in simulation): {better}; writing input = '
                      f'{ident.options.input} as requested']
    return lines


def identify_comments(result: 'IdentifyResult', comment: str = '') -> List[str]:
    """Return the provenance that heads identify's parameter file (``comment`` first)."""
    comp = result.comparison
    prov = result.provenance
    lines = [comment] if comment else []
    lines += [
        'Controller parameters written by sma_control identify; load with',
        '  controller --ros-args --params-file <this file>',
        f'bag: {prov["bag"]} ({prov["storage"]})',
        f'topics: {prov["force_topic"]} (force), {prov["current_topic"]} (current)',
        f'samples: {result.samples}, sampling time {result.period:.6g} s '
        f'({1 / result.period:.6g} Hz); the controller must run at this rate',
    ]
    lines += model_lines(comp)
    lines.append(validation_line(comp))
    if result.options.model == 'auto':
        lines.append('model: auto, validation R_T^2 of each kind: ' + ', '.join(
            f'{k} {rt2_text(r.validation_rt2)}' for k, r in comp.results.items()))
    lines += [f'note: {n}' for n in result.notes]
    return lines


def model_lines(comp: Comparison) -> List[str]:
    """Return the lines that say which model is written, its units and its fit."""
    if comp.chosen == 'hysteresis':
        return hysteresis_lines(comp.hysteresis)
    ident = comp.ident
    fit = ident.fit
    lines = [
        ident.input_choice() or f'input: {fit.input}',
        f'units: y = (F - force_offset)/force_scale [N], v = (I - current_offset)/'
        f'current_scale [A], u = {"v^2" if fit.input == "current_squared" else "v"}',
    ]
    if comp.chosen == 'linear':
        lines.append(f'model: linear {{1,1,1}} SRIV, R_T^2 = {fit.linear.rt2:.4f} '
                     f'(simulation), {fit.linear_rt2_one_step:.4f} (one step ahead)')
    else:
        lines.append(f'model: TVP a1(chi) = {a1_text(fit.tvp.a1)}, '
                     f'chi = sqrt(y), R_T^2 = {fit.tvp_rt2_sim:.4f} (simulation), '
                     f'{fit.tvp_rt2_one_step:.4f} (one step ahead)')
        lines.append(f'       linear {{1,1,1}} for comparison: R_T^2 = '
                     f'{fit.linear.rt2:.4f} (simulation)')
        warning = ident.static_warning()
        if warning:
            lines.append(f'warning: {warning}')
    for name, other in ident.fits.items():
        if name != fit.input:
            lines.append(f'other input {name}: TVP R_T^2 = {rt2_text(other.tvp_rt2_sim)} '
                         f'(simulation)')
    return lines


def hysteresis_lines(fit: HysteresisFit) -> List[str]:
    """Return the line that describes a hysteresis model and its fit."""
    m = fit.model
    active = sum(w > 0.0 for w in m.weights)
    return [f'model: hysteresis, Preisach on {m.intervals} intervals of theta in '
            f'[{m.thresholds[0]:.4g}, {m.thresholds[-1]:.4g}] ({active} of {len(m.weights)} '
            f'relay cells weighted), tau = {m.tau:.4g} s, w0 = {m.force_offset:.4g} N, '
            f'p = (I / {m.current_scale:.4g} A)^2, R_T^2 = {fit.rt2:.4f} (simulation from rest)'
            + (f', fitted on every {fit.decimation}th sample' if fit.decimation > 1 else '')]


def validation_header(comp: Comparison) -> str:
    """Return the line that says what the models were validated on and how."""
    val = comp.validation
    if val.held_out:
        return (f'validation: the last {val.samples} samples held out (models fitted on the '
                f'first {val.start}, simulated from the first sample; the written model is '
                f'then fitted on all samples)')
    return (f'validation: {val.bag}, {val.samples} samples (models fitted on the whole bag, '
            f'simulated from its first sample)')


def validation_line(comp: Comparison) -> str:
    """Return the written model's validation R_T^2 and where it was measured."""
    val = comp.validation
    where = (f'the last {val.samples} samples held out of the fit' if val.held_out
             else f'{val.bag} ({val.samples} samples)')
    return f'validation: R_T^2 = {rt2_text(comp.written.validation_rt2)} on {where}'


def a1_text(coeffs) -> str:
    """Return a1(chi) as text: ``c0 + c1*chi + c2*chi^2``."""
    return ' + '.join(f'{c:.6g}' + (f'*chi^{i}' if i > 1 else '*chi' if i == 1 else '')
                      for i, c in enumerate(coeffs))
