"""SDP/TVP estimation on data from a known state-dependent model."""
import numpy as np
import pytest

from ident_data import prs, tvp_data
from sma_control.core.model import ModelUnits, TvpModel
from sma_control.ident.sdp import fit_polynomial, refine, refit_b1, sdp_a1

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
    units = ModelUnits(force_offset=2.9, force_scale=8.0, input='current_squared')
    model, sim = refine(y, u, TvpModel(sdp.b1, shape.coefficients, units))
    assert model.units == units                       # the fit keeps the model's units
    assert np.allclose(sim, model.simulate_output(u, y0=y[0]))
    c0, c1 = model.a1
    assert abs(c1 - TRUE.a1[1]) < 0.15 * abs(TRUE.a1[1])
    assert abs(c0 - TRUE.a1[0]) < 0.005 * abs(TRUE.a1[0])
    assert model.b1 == pytest.approx(TRUE.b1, rel=0.03)
    # the non-parametric estimate itself follows the true curve where data are dense
    dense = sdp.chi > 0.4
    assert np.max(np.abs(sdp.a1[dense] - TRUE.a1_of_chi(sdp.chi[dense]))) < 0.01


def test_sdp_binned_on_many_points_agrees(data):
    u, y = data
    sdp = sdp_a1(y, u, max_points=500)
    assert sdp.binned and 400 < len(sdp.chi) <= 500
    shape = fit_polynomial(sdp, order=1)
    assert shape.coefficients[0] == pytest.approx(TRUE.a1[0], abs=0.01)


def test_tvp_simulation_and_one_step():
    u = prs(200)
    y = tvp_data(TRUE, u, noise=0.0)
    assert np.allclose(TRUE.simulate_output(u, y0=0.0), y)
    assert np.allclose(TRUE.one_step_output(y, u)[1:], y[1:])
    assert refit_b1(y, u, TRUE).b1 == pytest.approx(TRUE.b1)
