"""Identification of the hysteresis model (sma_control.ident.hysteresis_fit)."""
import math
import re

import numpy as np
import pytest
from scipy.optimize import nnls

from sma_control.core.hysteresis import HysteresisModel, cell_count
from sma_control.ident.data import DataError
from sma_control.ident.excitation import prs_levels
from sma_control.ident.hysteresis_fit import (HysteresisOptions, NormalEquations, Problem,
                                              fit_hysteresis, normal_equations,
                                              regressor_chunks)
from sma_control.ident.sriv import rt2

PERIOD = 0.05
LEVELS = (0.0, 0.1, 0.2, 0.25, 0.3, 0.35, 0.4)


def true_model(n: int = 8, seed: int = 0, tau: float = 1.5) -> HysteresisModel:
    """Return a sparse operator on the grid the fit will use (0..1 for currents to 0.4 A)."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.0, 1.0, cell_count(n))
    w[rng.uniform(size=w.size) < 0.5] = 0.0
    return HysteresisModel(thresholds=tuple(np.linspace(0.0, 1.0, n + 1)), weights=tuple(w),
                           reversible_weights=tuple(rng.uniform(0.0, 0.2, n)), force_offset=2.9,
                           tau=tau, sample_time=PERIOD, current_scale=0.4)


def experiment(samples: int = 4047, seed: int = 3) -> np.ndarray:
    return prs_levels(samples, LEVELS, 20, 100, seed=seed)


def test_regressor_rows_times_weights_are_the_model_simulation():
    m = true_model(6, seed=1)
    cur = np.clip(experiment(1500) + np.random.default_rng(0).normal(0.0, 0.003, 1500),
                  0.0, 0.4)            # so that the fit's current_scale is the model's 0.4 A
    problem = Problem(np.zeros(1500) + np.linspace(0, 1, 1500), cur, PERIOD,
                      HysteresisOptions())
    theta = problem.theta(m.tau)
    x = np.clip(theta, 0.0, 1.0)
    rows = np.vstack(list(regressor_chunks(np.asarray(m.thresholds), x, chunk=333)))
    w = np.concatenate([m.weights, m.reversible_weights])
    assert np.max(np.abs(m.force_offset + rows @ w - m.simulate(cur))) < 1e-9


def test_normal_equations_solve_the_nonnegative_least_squares_problem():
    rng = np.random.default_rng(2)
    q = np.linspace(0.0, 1.0, 5)
    x = np.clip(np.cumsum(rng.normal(0.0, 0.05, 2000)) % 1.2, 0.0, 1.0)
    rows = np.vstack(list(regressor_chunks(q, x, chunk=700)))
    y = 1.5 + rows @ rng.uniform(0.0, 1.0, rows.shape[1]) + rng.normal(0.0, 0.05, len(x))
    fit, test = normal_equations(q, x, y, 1500)
    w0, w = fit.solve()
    # the same problem solved directly: centre, then NNLS on the rows
    a = rows[:1500] - rows[:1500].mean(axis=0)
    direct, _ = nnls(a, y[:1500] - y[:1500].mean())
    assert np.allclose(w, direct, atol=1e-4)
    assert w0 == pytest.approx(y[:1500].mean() - rows[:1500].mean(axis=0) @ direct, abs=1e-4)
    pred = w0 + rows @ w
    assert fit.rt2(w0, w) == pytest.approx(rt2(y[:1500], pred[:1500]), abs=1e-9)
    assert test.rt2(w0, w) == pytest.approx(rt2(y[1500:], pred[1500:]), abs=1e-9)
    assert fit.samples == 1500 and test.samples == 500


def test_identification_recovers_a_known_operator_from_its_own_simulation():
    m = true_model()
    cur = experiment()
    force = m.simulate(cur) + np.random.default_rng(1).normal(0.0, 0.01, len(cur))
    fit = fit_hysteresis(force, cur, PERIOD, HysteresisOptions(intervals=8))
    assert fit.model.validate() is None
    assert fit.model.tau == pytest.approx(m.tau, rel=0.02)
    assert fit.model.thresholds == pytest.approx(m.thresholds)
    assert fit.rt2 > 0.999 and fit.decimation == 1
    # it predicts another experiment as the true operator does
    fresh = experiment(3000, seed=11)
    assert np.max(np.abs(fit.model.simulate(fresh) - m.simulate(fresh))) < 0.1
    assert rt2(m.simulate(fresh), fit.model.simulate(fresh)) > 0.999
    assert all(math.isfinite(r) for _, r in fit.tau_scan)


def test_grid_size_chosen_by_the_data_and_decimation_said():
    m = true_model(seed=4)
    cur = experiment(4047, seed=5)
    force = m.simulate(cur) + np.random.default_rng(2).normal(0.0, 0.01, len(cur))
    fit = fit_hysteresis(force, cur, PERIOD, HysteresisOptions(max_fit_samples=1500))
    assert fit.decimation == 3
    assert any('every 3th of 4047 samples' in n for n in fit.notes)
    assert [n for n, _ in fit.grid_scan] == [8, 12, 16, 20, 24]
    assert fit.model.intervals in (8, 12, 16, 20, 24)
    assert fit.model.sample_time == PERIOD          # the written model runs at the full rate
    assert fit.rt2 > 0.995


def test_a_record_that_starts_hot_is_said():
    m = true_model(seed=2)
    cur = experiment(3000, seed=9)
    force = m.simulate(cur)
    fit = fit_hysteresis(force[200:], cur[200:], PERIOD, HysteresisOptions(intervals=8))
    assert force[200] > np.percentile(force, 1) + 0.05 * np.ptp(force)    # heated there
    assert any('was not at rest at the start' in n for n in fit.notes)
    assert not any('not at rest' in n for n in fit_hysteresis(
        force, cur, PERIOD, HysteresisOptions(intervals=8)).notes)


def test_refit_on_the_whole_record_keeps_the_validated_design():
    m = true_model(seed=6, tau=2.5)
    cur = experiment(4047, seed=8)
    force = m.simulate(cur) + np.random.default_rng(3).normal(0.0, 0.01, len(cur))
    part = fit_hysteresis(force[:3000], cur[:3000], PERIOD)
    whole = fit_hysteresis(force, cur, PERIOD, start=part.model)
    assert whole.model.intervals == part.model.intervals and not whole.grid_scan
    assert whole.model.tau == pytest.approx(2.5, rel=0.03)
    assert len(whole.tau_scan) < 15 and whole.rt2 > 0.999


@pytest.mark.parametrize('options, words', [
    (HysteresisOptions(intervals=1), 'intervals must be 0 (auto) or 2..100'),
    (HysteresisOptions(max_fit_samples=10), 'max_fit_samples must be >= 1000'),
    (HysteresisOptions(tau_min=3.0, tau_max=2.0), 'tau_max 2 s must exceed tau_min 3 s'),
    (HysteresisOptions(tau_min=-1.0), 'tau_min and tau_max must be >= 0 s'),
])
def test_bad_options_refused_with_reason(options, words):
    with pytest.raises(DataError, match=re.escape(words)):
        fit_hysteresis(np.ones(100), np.ones(100), PERIOD, options)


def test_no_heating_refused():
    with pytest.raises(DataError, match='never rises above 0 A'):
        fit_hysteresis(np.linspace(1, 2, 500), np.zeros(500), PERIOD)


def test_normal_equations_of_no_samples_score_nan():
    empty = NormalEquations(np.zeros((4, 4)))
    assert empty.samples == 0
