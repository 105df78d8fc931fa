"""Model scaling and the frozen-model helpers (sma_control.core.model)."""
import math

import numpy as np
import pytest

from sma_control.core.model import ModelConfig, polyval, validate_model
from sma_control.core.units import GRAM_FORCE

from paper_models import TVP


def test_force_scaling_round_trip_and_units():
    assert TVP.force_to_y(295 * GRAM_FORCE + 400 * GRAM_FORCE) == pytest.approx(400.0)
    assert TVP.y_to_force(TVP.force_to_y(7.3)) == pytest.approx(7.3)
    forces = np.linspace(0.0, 12.0, 7)
    assert np.allclose(TVP.y_to_force(TVP.force_to_y(forces)), forces)


def test_current_squared_is_joule_heating_in_model_units():
    # 200 mA -> u = 200^2 mA^2
    assert TVP.current_to_u(0.2) == pytest.approx(40000.0)
    assert TVP.u_to_current(40000.0) == pytest.approx(0.2)
    currents = np.array([0.0, 0.05, 0.4])
    assert np.allclose(TVP.u_to_current(TVP.current_to_u(currents)), currents)


def test_current_squared_negative_u_and_low_current_are_safe():
    shifted = ModelConfig(b1=1.0, a1=(-0.5,), current_offset=0.05, current_scale=0.1,
                          input='current_squared')
    # negative u has no square root: it maps to the offset (v = 0), never NaN
    assert shifted.u_to_current(-3.0) == 0.05
    assert np.array_equal(shifted.u_to_current(np.array([-1.0, 0.0])), [0.05, 0.05])
    # a current below the offset heats no less than the offset: u = 0, not v^2 > 0
    assert shifted.current_to_u(0.0) == 0.0
    assert shifted.current_to_u(0.15) == pytest.approx(1.0)


def test_linear_input_scaling():
    lin = ModelConfig(b1=0.0284, a1=(-0.9656,), force_offset=2.893, force_scale=8.875,
                      current_scale=0.4)
    assert lin.current_to_u(0.2) == pytest.approx(0.5)
    assert lin.u_to_current(-0.5) == pytest.approx(-0.2)   # linear input: no clamping here


def test_a1_polynomial_in_sqrt_y_with_y_clamped_at_zero():
    assert TVP.a1_of_y(400.0) == pytest.approx(-0.9665 - 3e-4 * 20.0)
    # noise below the offset: chi is 0, not NaN
    assert TVP.chi(-2.0) == 0.0
    assert TVP.a1_of_y(-2.0) == -0.9665
    assert np.array_equal(TVP.chi(np.array([-1.0, 4.0])), [0.0, 2.0])
    assert polyval((1.0, 2.0, 3.0), 2.0) == 17.0


def test_steady_state_input_is_an_equilibrium_of_the_frozen_model():
    for y in (0.0, 50.0, 400.0, 900.0):
        u = TVP.steady_state_u(y)
        assert -TVP.a1_of_y(y) * y + TVP.b1 * u == pytest.approx(y, abs=1e-9)
    # in newtons and amperes: 11.8 N needs about 368 mA with this model
    assert TVP.steady_state_current(11.8) == pytest.approx(0.368, abs=0.002)


@pytest.mark.parametrize('change, words', [
    (dict(b1=0.0), 'model.b1 must not be 0'),
    (dict(b1=math.nan), 'model.b1 must be a finite'),
    (dict(a1=()), 'model.a1 needs at least one'),
    (dict(a1=(math.inf,)), 'model.a1 coefficients must be finite'),
    (dict(force_scale=0.0), 'model.force_scale must be a finite number > 0'),
    (dict(current_scale=-1.0), 'model.current_scale must be a finite number > 0'),
    (dict(force_offset=math.nan), 'model.force_offset must be a finite'),
    (dict(input='voltage'), 'model.input must be one of current, current_squared'),
])
def test_validate_model_refuses_with_reason(change, words):
    values = dict(b1=1.0, a1=(-0.9,))
    values.update(change)
    reason = validate_model(ModelConfig(**values))
    assert reason is not None and words in reason


def test_validate_model_accepts_the_paper_model():
    assert validate_model(TVP) is None
