"""SDP/TVP estimation on data from a known state-dependent model."""
import math

import numpy as np
import pytest

from ident_data import prs, tvp_data
from sma_control.ident.sdp import (TvpModel, fit_polynomial, refine, refit_b1, sdp_a1)

TRUE = TvpModel(b1=0.05, a1=(-0.90, -0.05))


@pytest.fixture(scope='module')
def data():
    u = prs()
    return u, tvp_data(TRUE, u, noise=0.005, seed=0)


def test_sdp_then_parametric_fit_recovers_c0_c1(data):
    u, y = data
    sdp = sdp_a1(y, u)
    assert sdp.converged and not sdp.binned
    shape = fit_polynomial(sdp, order=1)
    model, sim = refine(y, u, TvpModel(sdp.b1, shape.coefficients))
    assert np.allclose(sim, model.simulate(u, y0=y[0]))
    c0, c1 = model.a1
    assert abs(c1 - TRUE.a1[1]) < 0.15 * abs(TRUE.a1[1])
    assert abs(c0 - TRUE.a1[0]) < 0.005 * abs(TRUE.a1[0])
    assert model.b1 == pytest.approx(TRUE.b1, rel=0.03)
    # the non-parametric estimate itself follows the true curve where data are dense
    dense = sdp.chi > 0.4
    assert np.max(np.abs(sdp.a1[dense] - TRUE.a1_at(sdp.chi[dense]))) < 0.01


def test_sdp_binned_on_many_points_agrees(data):
    u, y = data
    sdp = sdp_a1(y, u, max_points=500)
    assert sdp.binned and 400 < len(sdp.chi) <= 500
    shape = fit_polynomial(sdp, order=1)
    assert shape.coefficients[0] == pytest.approx(TRUE.a1[0], abs=0.01)


def test_tvp_simulation_and_one_step():
    u = prs(200)
    y = tvp_data(TRUE, u, noise=0.0)
    assert np.allclose(TRUE.simulate(u, y0=0.0), y)
    assert np.allclose(TRUE.one_step(y, u)[1:], y[1:])
    assert refit_b1(y, u, TRUE.a1).b1 == pytest.approx(TRUE.b1)


def test_diverging_simulation_is_nan_not_overflow():
    unstable = TvpModel(b1=1.0, a1=(-1.2,))
    sim = unstable.simulate(np.ones(2000))
    assert np.isnan(sim[-1])


def test_steady_input_limit_is_the_peak_of_the_static_map():
    # g(y) = y (1 + c0 + c1 sqrt(y)) peaks where sqrt(y) = 2 (1 + c0) / (-3 c1)
    c0, c1, b1 = -0.95, -0.03, 0.024
    root = 2 * (1 + c0) / (-3 * c1)
    peak = root ** 2 * (1 + c0 + c1 * root)
    model = TvpModel(b1, (c0, c1))
    assert model.steady_input_limit(4.0) == pytest.approx(peak / b1, rel=1e-4)
    # below the limit the simulation settles, above it runs away
    settled = model.simulate(np.full(5000, 0.95 * peak / b1))
    assert abs(settled[-1] - settled[-2]) < 1e-9 and settled[-1] < root ** 2
    assert not np.isfinite(model.simulate(np.full(5000, 1.05 * peak / b1))[-1])


def test_steady_input_limit_without_a_peak_and_refusals():
    assert TvpModel(0.02, (-0.95,)).steady_input_limit(10.0) == math.inf
    assert TvpModel(0.02, (-1.01,)).steady_input_limit(10.0) == 0.0   # unstable at y = 0
    with pytest.raises(ValueError, match='y_limit'):
        TvpModel(0.02, (-0.95,)).steady_input_limit(float('nan'))
    with pytest.raises(ValueError, match='finite'):
        TvpModel(0.02, (-0.95, float('nan'))).steady_input_limit(1.0)
