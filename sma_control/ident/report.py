"""
Machine-readable summary and the paper's plots (Figs. 3 and 4, a1 against chi).

Plots of an hour at 1 kHz would draw millions of points for nothing, so the
time plots draw at most ``MAX_PLOT_POINTS`` evenly strided samples and say so
in their title.
"""
import json
import math
import os
from typing import Dict, List, Optional

import numpy as np

from sma_control.ident.pipeline import Identification, InputFit
from sma_control.ident.sriv import SrivResult
from sma_control.ident.structure_search import row_summary

MAX_PLOT_POINTS = 20000
SUMMARY = 'summary.json'
PLOTS = ('data.png', 'fit.png', 'a1_chi.png')
SDP_CSV = 'sdp_a1.csv'
FILES = (SUMMARY, SDP_CSV) + PLOTS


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
        'scaling': fit.scaling.as_dict(),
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


def summary(ident: Identification, provenance: Dict[str, object], written: str) -> dict:
    """Return the whole summary, ready for JSON."""
    return {
        'tool': 'sma_control identify',
        **provenance,
        'samples': ident.samples,
        'period_s': ident.period,
        'rate_hz': 1.0 / ident.period,
        'notes': list(ident.notes),
        'chosen_input': ident.chosen,
        'written_model': written,
        'inputs': {name: fit_summary(fit) for name, fit in ident.fits.items()},
    }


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


def plot_all(folder: str, ident: Identification, t: np.ndarray, force: np.ndarray,
             current: np.ndarray) -> List[str]:
    """Write the three PNGs into ``folder``; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fit = ident.fit
    k = _stride(len(t))
    sub = f' (every {k}th sample)' if k > 1 else ''
    paths = []

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5))
    ax1.plot(t[::k], current[::k], lw=0.8)
    ax1.set_ylabel('current [A]')
    ax1.set_title(f'Identification data, {len(t)} samples at {1 / ident.period:.4g} Hz{sub}')
    ax2.plot(t[::k], force[::k], lw=0.8, color='C1')
    ax2.set_ylabel('force [N]')
    ax2.set_xlabel('time [s]')
    paths.append(_save(fig, folder, 'data.png'))

    sc = fit.scaling
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t[::k], force[::k], lw=1.0, color='k', label='measured')
    ax.plot(t[::k], sc.force_from_model(fit.linear_sim)[::k], lw=0.9, color='C0',
            label=f'linear {{1,1,1}}, R_T^2 = {fit.linear.rt2:.3f} (simulation)')
    ax.plot(t[::k], sc.force_from_model(fit.tvp_sim)[::k], lw=0.9, color='C3',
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
    ax.plot(grid, fit.tvp.a1_at(grid), color='C3', lw=1.5,
            label='TVP model: a1 = ' + ' + '.join(
                f'{c:.4g}' + (f' chi^{i}' if i > 1 else ' chi' if i else '')
                for i, c in enumerate(fit.tvp.a1)))
    lo = min(float(np.min(fit.tvp.a1_at(grid))), float(np.percentile(sdp.a1, 5)))
    hi = max(float(np.max(fit.tvp.a1_at(grid))), float(np.percentile(sdp.a1, 95)))
    pad = max(hi - lo, 0.01)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel('chi = sqrt(y[k-1]) (model units)')
    ax.set_ylabel('a1')
    binned = f', {len(sdp.chi)} blocks of sorted samples' if sdp.binned else ''
    ax.set_title(f'State-dependent a1, NVR = {sdp.nvr:.3g}{binned}')
    ax.legend(loc='best', fontsize=8)
    paths.append(_save(fig, folder, 'a1_chi.png'))
    return paths


def _save(fig, folder: str, name: str) -> str:
    path = os.path.join(folder, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
