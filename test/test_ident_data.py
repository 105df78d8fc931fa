"""Data checks, scaling and the whole pipeline on synthetic data."""
import numpy as np
import pytest

from ident_data import prs, tvp_data
from sma_control.core.model import ModelUnits, TvpModel
from sma_control.ident.data import check_series, DataError, units_for
from sma_control.ident.pipeline import Options, identify


def _ok_data():
    current = 0.4 * prs(600)
    force = 3.0 + 20.0 * np.convolve(current, np.full(20, 0.05))[:600]
    return force, current


@pytest.mark.parametrize('mutate, reason', [
    (lambda f, c: (f, np.full_like(c, 0.2)), 'input current is constant'),
    (lambda f, c: (np.full_like(f, 3.0), c), 'force is constant'),
    (lambda f, c: (f[:20], c[:20]), 'too few samples: 20'),
    (lambda f, c: (np.where(np.arange(len(f)) == 17, np.nan, f), c), 'NaN/inf values'),
    (lambda f, c: (f, np.where(np.arange(len(c)) == 5, np.inf, c)), 'current has 1 NaN'),
    (lambda f, c: (f[:-1], c), 'equal length'),
])
def test_degenerate_data_refused_with_reason(mutate, reason):
    force, current = mutate(*_ok_data())
    with pytest.raises(DataError, match=reason):
        identify(force, current, 0.05)


def test_good_data_passes_the_checks():
    check_series(*_ok_data(), min_samples=100)


def test_invalid_options_refused():
    with pytest.raises(DataError, match='input must be one of'):
        identify(*_ok_data(), 0.05, Options(input='voltage'))
    with pytest.raises(DataError, match='exceeds'):
        identify(*_ok_data(), 0.05, Options(structure_min=(2, 1, 1), structure_max=(1, 1, 1)))


def test_units_are_eq_1_2_and_round_trip():
    force = np.array([2.9, 5.0, 11.8])
    current = np.array([0.0, 0.2, 0.4])
    units = units_for(force, current, True, 'current_squared')
    assert units == ModelUnits(2.9, 11.8 - 2.9, 0.0, 0.4, 'current_squared')
    y, u = units.force_to_y(force), units.current_to_u(current)
    assert y == pytest.approx([0.0, 2.1 / 8.9, 1.0])
    assert u == pytest.approx([0.0, 0.25, 1.0])
    assert units.y_to_force(y) == pytest.approx(force)
    assert units_for(force, current, False, 'current') == ModelUnits()


def test_pipeline_prefers_current_squared_on_joule_heating_data():
    current = 0.4 * prs()
    true = TvpModel(b1=0.05, a1=(-0.90, -0.05))
    y = tvp_data(true, (current / 0.4) ** 2, noise=0.002, seed=4)
    force = 2.9 + 8.0 * y
    res = identify(force, current, 0.05, Options(structure_max=(2, 2, 2)))
    assert set(res.fits) == {'current', 'current_squared'}
    assert res.chosen == 'current_squared'
    fit = res.fit
    assert fit.tvp_rt2_sim > fit.linear.rt2
    assert fit.tvp_rt2_sim > 0.98
    # u = I fits worse: its TVP simulation is lower or diverges (nan)
    assert not res.fits['current'].tvp_rt2_sim >= fit.tvp_rt2_sim
