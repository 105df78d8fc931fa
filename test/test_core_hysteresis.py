"""The hysteresis model (sma_control.core.hysteresis): Preisach properties, state, inverse."""
import math

import numpy as np
import pytest

from sma_control.core.hysteresis import (MAX_POINTS, PARAMETERS, HysteresisModel, ModelError,
                                         cell_index, first_order, ramp_fractions,
                                         relay_fractions)
from sma_control.core.parameters import load_params_file
from sma_control.ident.param_file import params_text

from hysteresis_models import random_model  # noqa: I100 - test helper


def currents(n: int = 3000, seed: int = 1, noise: float = 0.002) -> np.ndarray:
    rng = np.random.default_rng(seed)
    levels = np.repeat(rng.uniform(0.0, 0.4, n // 10), rng.integers(2, 40, n // 10))[:n]
    return levels + rng.normal(0.0, noise, len(levels))


def brute_everett(model: HysteresisModel, a: float, b: float, grid: int = 200) -> float:
    """Midpoint rule over each cell: the density is uniform inside a cell."""
    q = np.asarray(model.thresholds)
    total = 0.0
    for i in range(model.intervals):
        for j in range(i + 1):
            up = q[i] + (np.arange(grid) + 0.5) * (q[i + 1] - q[i]) / grid
            down = q[j] + (np.arange(grid) + 0.5) * (q[j + 1] - q[j]) / grid
            uu, dd = np.meshgrid(up, down, indexing='ij')
            cell = dd <= uu
            inside = cell & (dd >= b) & (uu <= a)
            total += model.weights[cell_index(i, j)] * inside.sum() / cell.sum()
    return total


def test_everett_is_the_relay_mass_of_its_triangle():
    m = random_model(6, seed=3, lo=0.1, hi=0.9)
    for a, b in ((0.55, 0.12), (0.33, 0.31), (0.9, 0.1), (0.7, 0.65), (0.2, 0.8), (0.5, 0.5),
                 (1.5, -1.0), (0.3, 0.3 - 1e-9)):
        e = m.everett(a, b)
        assert e == pytest.approx(brute_everett(m, a, b), abs=2e-3)
        assert float(m.everett_array(a, b)) == pytest.approx(e, abs=1e-12)
        assert float((relay_fractions(m.thresholds, a, b) @ m.weights)[0]) == pytest.approx(
            e, abs=1e-12)
    assert m.everett(0.9, 0.1) == pytest.approx(sum(m.weights))
    x = np.linspace(0.0, 1.0, 31)
    assert np.allclose(ramp_fractions(m.thresholds, x) @ m.reversible_weights,
                       m.reversible_array(x))


def test_simulate_equals_a_loop_of_step_and_leaves_the_same_state():
    m = random_model(12, seed=1)
    cur = currents()
    cur[[10, 500, 501]] = [math.nan, math.inf, -math.inf]   # bad inputs heat 0 or V_MAX
    s_sim, s_step = m.initial_state(), m.initial_state()
    sim = m.simulate(cur, s_sim)
    stepped = [m.force(s_step)] + [m.step(s_step, c) for c in cur[:-1]]
    assert np.all(np.isfinite(sim))
    assert np.max(np.abs(sim - stepped)) < 1e-9
    assert s_sim.points == pytest.approx(s_step.points, abs=1e-12)
    assert s_sim.values == pytest.approx(s_step.values, abs=1e-9)
    assert s_sim.theta == pytest.approx(s_step.theta, abs=1e-12)
    # the state carries on: simulating the rest from it equals stepping on
    more = currents(200, seed=9)
    assert np.max(np.abs(m.simulate(more, s_sim)[1:] - [m.step(s_step, c) for c in more[:-1]])
                  ) < 1e-9


def test_thermal_state_is_the_first_order_recursion():
    u = np.random.default_rng(0).uniform(0.0, 1.0, 5000)
    for alpha in (0.3, 0.975, 0.99995):
        y, out = 0.2, []
        for v in u:
            y = alpha * y + (1.0 - alpha) * v
            out.append(y)
        assert np.max(np.abs(first_order(u, alpha, 0.2) - out)) < 1e-12


def _path(model, thetas, state=None):
    state = model.initial_state() if state is None else state
    forces = [model.move_to(state, t) for t in thetas]
    return state, forces


def test_wiping_out_a_minor_loop_is_forgotten_once_passed():
    m = random_model(10, seed=2)
    direct, f_direct = _path(m, [0.8])
    looped, _ = _path(m, [0.6, 0.35, 0.55, 0.45, 0.8])     # nested loops inside 0.35..0.6
    assert looped.points == direct.points
    assert m.force(looped) == pytest.approx(f_direct[-1], abs=1e-12)
    # return-point memory: back at a stored extremum the output is exactly the one there
    s, f = _path(m, [0.7, 0.3])
    at_min = f[-1]
    _path(m, [0.5, 0.4, 0.45], s)
    assert m.move_to(s, 0.3) == pytest.approx(at_min, abs=1e-12)


def test_congruency_minor_loops_between_the_same_extremes_have_one_shape():
    m = random_model(10, seed=4)
    loop = np.concatenate([np.linspace(0.45, 0.7, 20), np.linspace(0.7, 0.45, 20)])
    shapes = []
    for history in ([0.9, 0.2], [0.8, 0.3], [0.75, 0.1, 0.6, 0.35]):
        s, _ = _path(m, history + [0.7, 0.45])    # 0.7 and 0.45 consecutive extrema
        base = m.force(s)
        shapes.append(np.array([m.move_to(s, t) for t in loop]) - base)
    assert np.max(np.abs(shapes[1] - shapes[0])) < 1e-9
    assert np.max(np.abs(shapes[2] - shapes[0])) < 1e-9
    # and it is a loop: rising and falling through 0.6 give different forces
    assert shapes[0][np.argmin(np.abs(loop[:20] - 0.6))] < shapes[0][
        20 + np.argmin(np.abs(loop[20:] - 0.6))] - 1e-3
    # the histories themselves differ: the loops sit at different heights
    s1, f1 = _path(m, [0.9, 0.2, 0.7, 0.45])
    s2, f2 = _path(m, [0.8, 0.3, 0.7, 0.45])
    assert abs(f1[-1] - f2[-1]) > 1e-3


@pytest.mark.parametrize('seed', range(5))
def test_branches_are_monotone_and_continuous(seed):
    m = random_model(8, seed=seed, sparse=True)
    rng = np.random.default_rng(seed)
    s = m.initial_state()
    bound = (2.0 * sum(m.weights) + max(m.reversible_weights)) / 0.125
    for _ in range(8):
        target = rng.uniform(-0.1, 1.1)
        thetas = np.linspace(s.theta, target, 2000)
        forces = np.array([m.move_to(s, t) for t in thetas])
        steps = np.diff(forces) * (1 if target >= thetas[0] else -1)
        assert np.all(steps >= -1e-12)
        # continuous: no step exceeds the largest possible slope times the step in theta
        # (a point relay of 0.1 N or more switching at once would)
        assert np.all(np.abs(np.diff(forces)) <= bound * abs(thetas[1] - thetas[0]) + 1e-12)


def test_relay_states_rebuilt_from_the_memory_give_its_output():
    m = random_model(9, seed=5)
    s = m.initial_state()
    m.simulate(currents(800, seed=2), s)
    on = m.relay_on_fractions(s)
    assert np.all((on >= -1e-12) & (on <= 1.0 + 1e-12))
    assert float(on @ m.weights) == pytest.approx(s.h, abs=1e-9)


def test_memory_save_and_restore():
    m = random_model(10, seed=6)
    s = m.initial_state()
    m.simulate(currents(500, seed=3), s)
    saved = s.copy()
    cur = currents(300, seed=4)
    first = m.simulate(cur, s)
    assert s != saved                           # it moved; the copy did not
    second = m.simulate(cur, saved.copy())
    assert np.array_equal(first, second)
    before = saved.copy()
    m.theta_for_force(saved, 7.0)
    m.slope(saved)
    m.branch_force(saved, 0.9)
    assert saved == before                      # queries leave the state alone


def test_moves_back_below_the_tolerance_are_no_reversal_and_the_lag_is_bounded():
    m = random_model(10, seed=3)
    s, _ = _path(m, [0.2, 0.6])
    points, force = list(s.points), m.force(s)
    for wiggle in (0.6 - 5e-6, 0.6, 0.6 - 9e-6, 0.6 - 1e-16):    # rounding and noise
        assert m.move_to(s, wiggle) == force
    assert s.points == points
    for k in range(1, 200):                  # a slow drift back is followed within 1e-5
        m.move_to(s, 0.6 - 2e-6 * k)
        assert s.x - (0.6 - 2e-6 * k) < 1e-5
    assert len(s.points) == len(points) + 1 and s.points[-1] == pytest.approx(0.6)
    # simulate follows the same rule as step
    cur = np.full(400, 0.3)
    cur[::2] += 1e-9                         # wiggles far below the tolerance
    a, b = m.initial_state(), m.initial_state()
    sim = m.simulate(cur, a)
    stepped = [m.force(b)] + [m.step(b, c) for c in cur[:-1]]
    assert np.max(np.abs(sim - stepped)) < 1e-9
    assert a.points == b.points and len(a.points) == 1


def test_stored_extrema_stay_bounded_under_endless_nested_wiggles():
    m = random_model(10, seed=7)
    s = m.initial_state()
    m.move_to(s, 0.9)
    for k in range(1, 400):                      # ever smaller nested reversals
        m.move_to(s, 0.5 + (0.4 if k % 2 else -0.4) / (1.0 + 0.01 * k))
    assert len(s.points) <= MAX_POINTS
    assert math.isfinite(m.force(s))


def test_initial_states_sit_on_the_heating_and_the_cooling_branch():
    m = random_model(10, seed=8)
    cold, hot = m.initial_state(0.3), m.initial_state(0.3, heating=False)
    assert cold.theta == hot.theta == pytest.approx((0.3 / 0.4) ** 2)
    assert m.force(hot) > m.force(cold)         # the cooling branch holds more force
    assert m.force(m.initial_state(0.0)) == pytest.approx(m.force_offset)


@pytest.mark.parametrize('seed', range(4))
def test_inverse_on_the_branch_from_the_memory(seed):
    m = random_model(10, seed=seed, sparse=seed % 2 == 1)
    rng = np.random.default_rng(10 + seed)
    s = m.initial_state()
    m.simulate(currents(400, seed=seed), s)
    now = m.force(s)
    low, high = m.branch_force(s, 0.0), m.branch_force(s, 1.0)
    for target in np.concatenate([rng.uniform(low, high, 25), [now, low, high]]):
        theta = m.theta_for_force(s, target)
        assert 0.0 <= theta <= 1.0
        assert m.branch_force(s, theta) == pytest.approx(target, abs=1e-9)
        # the nearest theta: a little less far along does not reach the force yet
        if abs(theta - s.x) > 1e-6:
            back = theta - 1e-7 * np.sign(theta - s.x)
            if target > now:
                assert m.branch_force(s, back) < target + 1e-9
            else:
                assert m.branch_force(s, back) > target - 1e-9
    # out of reach: clipped to the grid; NaN: stay
    assert m.theta_for_force(s, high + 5.0) == 1.0
    assert m.theta_for_force(s, low - 5.0) == 0.0
    assert m.theta_for_force(s, math.nan) == s.x
    assert m.theta_for_force(s, math.inf) == s.x
    assert m.current_for_force(s, high + 5.0) == pytest.approx(0.4)


def test_inverse_from_the_top_and_from_cold():
    m = random_model(6, seed=1)
    top = m.initial_state(0.4, heating=False)              # at q_n, falling
    assert m.theta_for_force(top, m.force(top) + 1.0) == 1.0
    cold = m.initial_state()
    assert m.theta_for_force(cold, m.force(cold) - 1.0) == 0.0
    mid = m.branch_force(cold, 0.5)
    assert m.branch_force(cold, m.theta_for_force(cold, mid)) == pytest.approx(mid, abs=1e-9)


@pytest.mark.parametrize('seed', range(3))
def test_slope_is_the_derivative_of_the_branch(seed):
    m = random_model(8, seed=seed)
    s = m.initial_state()
    m.simulate(currents(300, seed=seed), s)
    for direction in (+1, -1):
        eps = 1e-4 * direction                  # above the reversal tolerance (1e-5)
        numeric = (m.branch_force(s, s.x + eps) - m.force(s)) / eps
        curvature = 2.0 * max(m.weights) / 0.125 ** 2
        assert m.slope(s, direction) == pytest.approx(numeric, abs=curvature * 1e-4 + 1e-9)
    assert m.slope(s) == m.slope(s, 1 if s.rising else -1)
    # turning back: only the reversible part is left at the reversal
    s2, _ = _path(m, [0.7, 0.71])
    i = int(0.7 * 8)
    assert m.slope(s2, -1) == pytest.approx(m.reversible_weights[i] / 0.125)
    assert m.slope(m.initial_state(0.4), +1) == 0.0          # saturated at the top


def test_parameters_round_trip_through_a_controller_file(tmp_path):
    m = random_model(7, seed=9)
    params = m.to_parameters()
    assert set(params) == set(PARAMETERS)
    assert params['model.kind'] == 'hysteresis'
    for name, value in params.items():
        kind = PARAMETERS[name].type_name
        if kind == 'double[]':
            assert isinstance(value, list) and all(type(v) is float for v in value)
        elif kind == 'double':
            assert type(value) is float
        else:
            assert type(value) is str
    assert HysteresisModel.from_parameters(params) == m
    path = tmp_path / 'model.yaml'
    path.write_text(params_text(params, ['test']))
    loaded = load_params_file(str(path))
    assert HysteresisModel.from_parameters(loaded) == m
    assert HysteresisModel.from_parameters({**params, 'poles': [0.8, 0.8]}) == m


def test_parameters_from_ros_arrays():
    import array
    m = random_model(4, seed=1)
    params = {k: (array.array('d', v) if isinstance(v, list) else v)
              for k, v in m.to_parameters().items()}
    assert HysteresisModel.from_parameters(params) == m


@pytest.mark.parametrize('change, words', [
    ({'model.weights': 'w'}, 'model.weights must be an array of numbers'),
    ({'model.kind': 'tvp'}, "model.kind must be 'hysteresis'"),
])
def test_from_parameters_refuses_types_with_reason(change, words):
    params = {**random_model(4).to_parameters(), **change}
    with pytest.raises(ModelError, match=words):
        HysteresisModel.from_parameters(params)


def test_from_parameters_names_a_missing_entry():
    params = random_model(4).to_parameters()
    del params['model.reversible_weights']
    with pytest.raises(ModelError, match='missing model.reversible_weights'):
        HysteresisModel.from_parameters(params)


def _changed(**change):
    m = random_model(4)
    values = dict(thresholds=m.thresholds, weights=m.weights,
                  reversible_weights=m.reversible_weights, force_offset=m.force_offset,
                  tau=m.tau, sample_time=m.sample_time, current_offset=m.current_offset,
                  current_scale=m.current_scale)
    values.update(change)
    return HysteresisModel(**values)


@pytest.mark.parametrize('change, words', [
    (dict(weights=(-0.1,) + (0.5,) * 9), 'model.weights must be >= 0'),
    (dict(reversible_weights=(0.1, -1.0, 0.0, 0.0)), 'model.reversible_weights must be >= 0'),
    (dict(weights=(math.nan,) * 10), 'model.weights must be finite'),
    (dict(weights=(0.5,) * 9), 'model.weights needs 10 entries for 5 thresholds, got 9'),
    (dict(reversible_weights=(0.1,) * 5), 'model.reversible_weights needs 4 entries'),
    (dict(thresholds=(0.0, 0.5, 0.4, 0.8, 1.0)), 'model.thresholds must increase strictly'),
    (dict(thresholds=(0.0,), weights=(), reversible_weights=()), 'at least 2 entries'),
    (dict(thresholds=(0.0, 0.25, 0.5, 0.75, math.nan)), 'model.thresholds must lie in'),
    (dict(thresholds=(0.0, 250.0, 500.0, 750.0, 1000.0)), 'model.thresholds must lie in'),
    (dict(weights=(1e6,) * 10), 'model.weights sum to'),
    (dict(force_offset=math.inf), 'model.force_offset must be a finite force'),
    (dict(tau=0.0), 'model.tau must be in (0'),
    (dict(tau=math.nan), 'model.tau must be in (0'),
    (dict(tau=1e-6), 'gives a thermal pole of 0'),
    (dict(sample_time=-0.05), 'model.sample_time must be in (0'),
    (dict(current_scale=0.0), 'model.current_scale must be in (0, 100] A'),
    (dict(current_offset=math.nan), 'model.current_offset must be a finite current'),
    (dict(tau=True), 'model.tau must be in (0'),
])
def test_validate_refuses_with_reason_and_use_is_refused_too(change, words):
    m = _changed(**change)
    reason = m.validate()
    assert reason is not None and words in reason
    with pytest.raises(ModelError, match='invalid hysteresis model'):
        m.step(m.initial_state(), 0.1)


def test_outputs_stay_finite_for_any_input():
    m = random_model(10, seed=11)
    s = m.initial_state()
    for c in (math.nan, math.inf, -math.inf, 1e300, -1e300, 0.2, 1e-300):
        assert math.isfinite(m.step(s, c))
        assert math.isfinite(m.slope(s)) and m.slope(s) >= 0.0
        for f in (-1e300, 1e300, 0.0, 5.0, math.nan, -math.inf):
            theta = m.theta_for_force(s, f)
            assert math.isfinite(theta) and math.isfinite(m.steady_current(theta))
    assert m.steady_current(math.nan) == 0.0 and m.steady_current(-1.0) == 0.0
    assert m.power(math.nan) == 0.0 and m.power(1e300) == 4.0
