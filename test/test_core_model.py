"""The TVP model and its units (sma_control.core.model): maps, frozen-model helpers, WireModel."""
import math

import numpy as np
import pytest

from sma_control.core.controller_kinds import model_from_parameters
from sma_control.core.model import ModelUnits, polyval, TvpModel, TvpState
from sma_control.core.units import GRAM_FORCE
from sma_control.core.wire_model import ModelError

from paper_models import LINEAR, TVP


def test_force_scaling_round_trip_and_units():
    units = TVP.units
    assert units.force_to_y(295 * GRAM_FORCE + 400 * GRAM_FORCE) == pytest.approx(400.0)
    assert units.y_to_force(units.force_to_y(7.3)) == pytest.approx(7.3)
    forces = np.linspace(0.0, 12.0, 7)
    assert np.allclose(units.y_to_force(units.force_to_y(forces)), forces)


def test_current_squared_is_joule_heating_in_model_units():
    # 200 mA -> u = 200^2 mA^2
    units = TVP.units
    assert units.current_to_u(0.2) == pytest.approx(40000.0)
    assert units.u_to_current(40000.0) == pytest.approx(0.2)
    currents = np.array([0.0, 0.05, 0.4])
    assert np.allclose(units.u_to_current(units.current_to_u(currents)), currents)


def test_current_squared_negative_u_and_low_current_are_safe():
    shifted = ModelUnits(current_offset=0.05, current_scale=0.1, input='current_squared')
    # negative u has no square root: it maps to the offset (v = 0), never NaN
    assert shifted.u_to_current(-3.0) == 0.05
    assert np.array_equal(shifted.u_to_current(np.array([-1.0, 0.0])), [0.05, 0.05])
    # a current below the offset heats no less than the offset: u = 0, not v^2 > 0
    assert shifted.current_to_u(0.0) == 0.0
    assert shifted.current_to_u(0.15) == pytest.approx(1.0)


def test_linear_input_scaling():
    lin = ModelUnits(force_offset=2.893, force_scale=8.875, current_scale=0.4)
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
    (dict(units=ModelUnits(force_scale=0.0)), 'model.force_scale must be a finite number > 0'),
    (dict(units=ModelUnits(current_scale=-1.0)),
     'model.current_scale must be a finite number > 0'),
    (dict(units=ModelUnits(force_offset=math.nan)), 'model.force_offset must be a finite'),
    (dict(units=ModelUnits(input='voltage')),
     'model.input must be one of current, current_squared'),
])
def test_validate_refuses_with_reason(change, words):
    values = dict(b1=1.0, a1=(-0.9,))
    values.update(change)
    reason = TvpModel(**values).validate()
    assert reason is not None and words in reason


def test_validate_accepts_the_paper_models():
    assert TVP.validate() is None and LINEAR.validate() is None


# --- the WireModel interface, in newtons and amperes ------------------------------------
def old_step(b1, a1, y, u):
    """Return y' = -a1(sqrt y) y + b1 u, the model equation as written before the one type."""
    chi = math.sqrt(y) if y > 0.0 else 0.0
    return -sum(c * chi ** i for i, c in enumerate(a1)) * y + b1 * u


@pytest.mark.parametrize('model', [TVP, LINEAR], ids=['tvp', 'linear'])
def test_step_and_simulate_are_the_model_equation_in_newtons_and_amperes(model):
    rng = np.random.default_rng(3)
    current = rng.uniform(0.0, 0.4, 300)
    units = model.units
    # the old formulas: scale, recurse in model units, scale back
    y = [units.force_to_y(4.0)]
    for i in current[:-1]:
        v = i / units.current_scale
        y.append(old_step(model.b1, model.a1, y[-1], v * v if units.squared else v))
    expected = units.y_to_force(np.array(y))
    assert np.ptp(expected) > 1.0          # the input moves the force by newtons
    state = model.state_at(4.0)
    stepped = [model.force(state)] + [model.step(state, i) for i in current[:-1]]
    np.testing.assert_allclose(stepped, expected, rtol=1e-12)
    start = model.state_at(4.0)
    simulated = model.simulate(current, start)
    np.testing.assert_allclose(simulated, expected, rtol=1e-12)
    assert start == state                  # simulate advances the state as step does


def test_initial_state_is_the_steady_state_of_the_current():
    assert TVP.initial_state() == TvpState(0.0)
    assert TVP.force(TVP.initial_state()) == TVP.units.force_offset
    for model in (TVP, LINEAR):
        state = model.initial_state(0.25)
        before = model.force(state)
        assert before > model.units.force_offset + 1.0
        assert model.step(state, 0.25) == pytest.approx(before, rel=1e-12)   # it stays
        assert model.steady_state_current(before) == pytest.approx(0.25, rel=1e-9)


def test_initial_state_refuses_a_model_without_a_steady_state():
    runaway = TvpModel(b1=1.0, a1=(-1.2,))
    assert runaway.initial_state(0.0) == TvpState(0.0)       # rest is an equilibrium
    with pytest.raises(ValueError, match='no steady state'):
        runaway.initial_state(0.1)


def test_a_diverging_simulation_is_nan_not_overflow():
    runaway = TvpModel(b1=1.0, a1=(-1.2,))
    assert np.isnan(runaway.simulate_output(np.ones(2000))[-1])
    out = runaway.simulate(np.full(2000, 1.0))
    assert np.isfinite(out[:10]).all() and np.isnan(out[-1])


def test_steady_input_limit_is_the_peak_of_the_static_map():
    # g(y) = y (1 + c0 + c1 sqrt(y)) peaks where sqrt(y) = 2 (1 + c0) / (-3 c1)
    c0, c1, b1 = -0.95, -0.03, 0.024
    root = 2 * (1 + c0) / (-3 * c1)
    peak = root ** 2 * (1 + c0 + c1 * root)
    model = TvpModel(b1, (c0, c1))
    assert model.steady_input_limit(4.0) == pytest.approx(peak / b1, rel=1e-4)
    # below the limit the simulation settles, above it runs away
    settled = model.simulate_output(np.full(5000, 0.95 * peak / b1))
    assert abs(settled[-1] - settled[-2]) < 1e-9 and settled[-1] < root ** 2
    assert model.steady_state_output(0.95 * peak / b1) == pytest.approx(settled[-1], rel=1e-9)
    assert not np.isfinite(model.simulate_output(np.full(5000, 1.05 * peak / b1))[-1])


def test_steady_input_limit_without_a_peak_and_refusals():
    assert TvpModel(0.02, (-0.95,)).steady_input_limit(10.0) == math.inf
    assert TvpModel(0.02, (-1.01,)).steady_input_limit(10.0) == 0.0   # unstable at y = 0
    with pytest.raises(ValueError, match='y_limit'):
        TvpModel(0.02, (-0.95,)).steady_input_limit(float('nan'))
    with pytest.raises(ValueError, match='finite'):
        TvpModel(0.02, (-0.95, float('nan'))).steady_input_limit(1.0)


@pytest.mark.parametrize('model', [TVP, LINEAR], ids=['tvp', 'linear'])
def test_parameters_are_the_controller_names(model):
    params = model.to_parameters()
    assert list(params) == ['model.kind', 'model.b1', 'model.a1', 'model.force_offset',
                            'model.force_scale', 'model.current_offset', 'model.current_scale',
                            'model.input']
    assert TvpModel.from_parameters(params) == model
    del params['model.kind']                 # files written before model.kind: tvp
    assert model_from_parameters(params) == model


@pytest.mark.parametrize('change, words', [
    ({'model.kind': 'hysteresis'}, "model.kind must be 'tvp'"),
    ({'model.a1': 0.5}, 'model.a1 must be an array of numbers, got 0.5'),
    ({'model.a1': 'ab'}, "model.a1 must be an array of numbers, got 'ab'"),
])
def test_from_parameters_refuses_types_with_reason(change, words):
    with pytest.raises(ModelError, match=words):
        TvpModel.from_parameters({**TVP.to_parameters(), **change})


def test_from_parameters_names_what_is_missing_and_numbers_are_checked_later():
    params = TVP.to_parameters()
    del params['model.b1'], params['model.input']
    with pytest.raises(ModelError, match='missing model.b1, model.input'):
        TvpModel.from_parameters(params)
    odd = TvpModel.from_parameters({**TVP.to_parameters(), 'model.b1': True})
    assert 'model.b1 must be a finite number' in odd.validate()
    with pytest.raises(ModelError, match="model.kind must be one of tvp, hysteresis, pi, got 'x'"):
        model_from_parameters({'model.kind': 'x'})
