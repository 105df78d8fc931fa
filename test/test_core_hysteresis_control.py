"""HysteresisPI: inverse feedforward, local gains, saturation, memory, bumpless changes."""
import dataclasses
import math

import numpy as np
import pytest

from sma_control.core.controller import ControllerConfig, GainScheduledPI
from sma_control.core.controller_kinds import make_controller, reconfigure
from sma_control.core.gains import pole_placement_gains
from sma_control.core.hysteresis_control import (carry_memory, HOLD_TAUS,
                                                 HysteresisControllerConfig, HysteresisPI,
                                                 kp_warning, peak_branch_slope,
                                                 validate_hysteresis_config)
from sma_control.core.model import ModelUnits, TvpModel
from sma_control.core.parameters import config_from_parameters, validate_model_parameters

from hysteresis_models import random_model, wire_model  # noqa: I100 - test helper

WIRE = wire_model()
FF = HysteresisControllerConfig(WIRE, feedforward=True)


class ModelWire:
    """The hysteresis model itself as the plant (its own memory, stepped with the command)."""

    def __init__(self, model, current: float = 0.0) -> None:
        self.model = model
        self.state = model.initial_state(current)

    @property
    def force(self) -> float:
        return self.model.force(self.state)

    def step(self, current: float) -> None:
        self.model.step(self.state, current)


def run(ctrl, plant, references):
    steps = []
    for r in references:
        s = ctrl.step(plant.force, r)
        plant.step(s.command)
        steps.append(s)
    return steps


def test_feedforward_alone_holds_the_model_at_the_reference():
    """The plant is the model: feedforward with no feedback error reaches the reference."""
    ctrl, plant = HysteresisPI(FF), ModelWire(WIRE)
    steps = run(ctrl, plant, [6.0] * 600)
    assert abs(plant.force - 6.0) < 1e-3
    assert steps[-1].model_force == pytest.approx(plant.force, abs=1e-9)   # memory in step
    assert all(0.0 <= s.command <= 0.4 for s in steps)


@pytest.mark.parametrize('feedforward', [False, True])
def test_steps_up_and_down_settle_without_steady_state_error(feedforward):
    config = dataclasses.replace(FF, feedforward=feedforward)
    ctrl, plant = HysteresisPI(config), ModelWire(WIRE)
    for level in (5.0, 8.5, 4.0, 7.0):
        steps = run(ctrl, plant, [level] * 1200)
        assert abs(plant.force - level) < 2e-3, level
        assert not steps[-1].saturated


def test_the_dynamic_inverse_moves_theta_to_the_branch_inverse():
    """feedforward_pole 0: one sample of p_ff puts theta exactly at theta* (inverse identity)."""
    config = dataclasses.replace(FF, feedforward_pole=0.0, current_limits=(0.0, 0.8))
    ctrl = HysteresisPI(config)
    ctrl.idle(400, 0.33)                       # heated to the middle of the loop
    for target in (7.5, 8.0, 5.0, 4.2):
        theta_star = ctrl.target_theta(target)
        state = ctrl.state
        assert WIRE.branch_force(state, theta_star) == pytest.approx(target, abs=1e-9)
        p = ctrl.feedforward_power(target)
        assert WIRE.alpha * state.theta + (1 - WIRE.alpha) * p == pytest.approx(theta_star)


def test_local_gains_are_pole_placement_on_the_branch_slope():
    ctrl = HysteresisPI(FF)
    ctrl.idle(400, 0.33)
    s = ctrl.step(ctrl.model_force(), ctrl.model_force() + 0.2)
    assert s.slope == pytest.approx(ctrl.branch_slope(True))
    assert s.slope > FF.slope_floor
    kp, ki = pole_placement_gains(-WIRE.alpha, s.slope * (1 - WIRE.alpha), FF.poles)
    assert (s.kp, s.ki, s.a1) == pytest.approx((kp, ki, -WIRE.alpha))
    assert s.theta == s.chi


def test_flat_branch_after_a_reversal_uses_the_slope_floor():
    ctrl = HysteresisPI(FF)
    ctrl.idle(400, 0.36)
    ctrl.idle(40, 0.30)                         # turned back: cooling, far enough
    assert ctrl.branch_slope(True) < FF.slope_floor
    s = ctrl.step(ctrl.model_force(), ctrl.model_force() + 0.5)
    kp, _ = pole_placement_gains(-WIRE.alpha, FF.slope_floor * (1 - WIRE.alpha), FF.poles)
    assert s.kp == pytest.approx(kp)


def test_peak_branch_slope_is_the_steepest_secant_of_the_major_branches():
    for model in (WIRE, random_model(seed=3), random_model(n=6, seed=4, sparse=True)):
        q = model.thresholds
        rise = model.initial_state(0.0)
        fall = model.initial_state(model.steady_current(q[-1]), heating=False)
        secants = []
        for a, b in zip(q, q[1:]):
            up = model.branch_force(rise, b) - model.branch_force(rise, a)
            down = model.branch_force(fall, b) - model.branch_force(fall, a)
            secants += [up / (b - a), down / (b - a)]
        assert peak_branch_slope(model) == pytest.approx(max(secants))
        assert HysteresisPI(dataclasses.replace(FF, model=model)).peak_slope == \
            pytest.approx(max(secants))


def test_a_hold_places_the_gains_on_at_least_the_steepest_branch_slope():
    """After 2 tau of a still reference the floor is the model's steepest branch slope."""
    ctrl = HysteresisPI(FF)
    ctrl.idle(400, 0.33)
    peak = ctrl.peak_slope
    assert peak > FF.slope_floor
    hold = int(round(HOLD_TAUS * WIRE.tau / WIRE.sample_time))
    target = ctrl.model_force() + 0.01
    steps = [ctrl.step(ctrl.model_force(), target) for _ in range(hold + 5)]

    def kp_on(slope):
        return pole_placement_gains(-WIRE.alpha, slope * (1 - WIRE.alpha), FF.poles)[0]
    early, late = steps[hold // 2], steps[-1]
    assert early.kp == pytest.approx(kp_on(max(early.slope, FF.slope_floor)))
    assert late.slope < peak and late.kp == pytest.approx(kp_on(peak))
    # a new reference is a step again: the local slope, until it has stood still as long
    step = ctrl.step(ctrl.model_force(), target + 0.5)
    assert step.kp == pytest.approx(kp_on(max(step.slope, FF.slope_floor)))
    assert abs(step.command - late.command) < 0.1            # the switch is bumpless
    # a moving reference keeps the tracking poles on the local slope
    ramp = [ctrl.step(ctrl.model_force(), target + 0.5 + 0.01 * k) for k in range(hold + 5)]
    assert ramp[-1].kp == pytest.approx(pole_placement_gains(
        -WIRE.alpha, max(ramp[-1].slope, FF.slope_floor) * (1 - WIRE.alpha),
        FF.tracking_poles)[0])


def test_saturation_holds_the_limits_and_recovers_without_windup():
    config = dataclasses.replace(FF, current_limits=(0.05, 0.3))
    ctrl, plant = HysteresisPI(config), ModelWire(WIRE)
    high = run(ctrl, plant, [11.0] * 400)       # unreachable at 0.3 A
    assert all(0.05 <= s.command <= 0.3 for s in high)
    assert high[-1].command == 0.3 and high[-1].saturated
    low = run(ctrl, plant, [3.5] * 5)
    assert low[0].command < 0.3                 # the first sample asking for less leaves it


def test_the_lead_follows_a_ramp_and_ignores_a_step():
    ctrl = HysteresisPI(FF)
    ctrl.idle(400, 0.33)
    f = ctrl.model_force()
    ramp = [f + 0.02 * k for k in range(20)]
    for r in ramp:
        ctrl.step(f, r)
    # 0.02 N per 0.05 s sample is 0.4 N/s: the target leads by reference_lead of it
    assert ctrl._reference_rate(ramp[-1] + 0.02) == pytest.approx(0.4)
    assert ctrl._reference_rate(ramp[-1] + 2.0) == 0.0      # a step: no lead


def test_a_moving_reference_is_tracked_with_the_tracking_poles_a_still_one_not():
    ctrl = HysteresisPI(FF)
    ctrl.idle(400, 0.33)
    f = ctrl.model_force()
    still = ctrl.step(f, f + 0.2)               # a step: the reference does not move yet
    rising = ctrl.step(f, f + 0.2)              # held: still
    assert (still.kp, still.ki) == pytest.approx(pole_placement_gains(
        -WIRE.alpha, max(still.slope, FF.slope_floor) * (1 - WIRE.alpha), FF.poles))
    assert (rising.kp, rising.ki) == pytest.approx(pole_placement_gains(
        -WIRE.alpha, max(rising.slope, FF.slope_floor) * (1 - WIRE.alpha), FF.poles))
    for k in range(1, 8):                       # 0.01 N a sample = 0.2 N/s > tracking_rate
        moving = ctrl.step(f, f + 0.2 + 0.01 * k)
    assert (moving.kp, moving.ki) == pytest.approx(pole_placement_gains(
        -WIRE.alpha, max(moving.slope, FF.slope_floor) * (1 - WIRE.alpha), FF.tracking_poles))
    assert moving.ki > rising.ki                 # faster poles: more integral action
    slow = dataclasses.replace(FF, tracking_rate=1.0)         # 0.2 N/s is not moving now
    ctrl = HysteresisPI(slow)
    ctrl.idle(400, 0.33)
    for k in range(8):
        crawl = ctrl.step(f, f + 0.2 + 0.01 * k)
    assert (crawl.kp, crawl.ki) == pytest.approx(pole_placement_gains(
        -WIRE.alpha, max(crawl.slope, FF.slope_floor) * (1 - WIRE.alpha), FF.poles))


def test_memory_follows_the_command_and_idle_cools_it():
    ctrl = HysteresisPI(FF)
    twin = WIRE.initial_state(0.0)
    for _ in range(50):
        s = ctrl.step(3.0, 8.0)
        WIRE.step(twin, s.command)
    assert ctrl.state.theta == pytest.approx(twin.theta)
    hot = ctrl.state.theta
    ctrl.reset(0.0)
    assert ctrl.state.theta == hot              # a reset keeps the wire's history
    ctrl.idle(10)
    assert ctrl.state.theta == pytest.approx(hot * WIRE.alpha ** 10)
    ctrl.idle(10 ** 9)                          # bounded work, fully cooled
    assert ctrl.state.theta < 1e-4 * hot


def test_reconfigure_with_the_same_model_changes_nothing():
    refs = [5.0] * 200 + [8.0] * 200 + [4.5] * 200
    plain, p1 = HysteresisPI(FF), ModelWire(WIRE)
    a = [s.command for s in run(plain, p1, refs)]
    switched, p2 = HysteresisPI(FF), ModelWire(WIRE)
    b = []
    for k, r in enumerate(refs):
        if k % 37 == 5:
            switched.reconfigure(dataclasses.replace(FF))
        s = switched.step(p2.force, r)
        p2.step(s.command)
        b.append(s.command)
    assert np.allclose(a, b, atol=1e-12)


def test_carry_memory_replays_the_turning_points():
    state = WIRE.initial_state(0.0)
    for current in (0.37, 0.31, 0.35, 0.33):
        for _ in range(100):
            WIRE.step(state, current)
    same = carry_memory(WIRE, state, WIRE)
    assert same.points == pytest.approx(state.points)
    assert WIRE.force(same) == pytest.approx(WIRE.force(state))
    # the same wire with unit heating power at 0.5 A: p' = 0.64 p, thresholds alike
    rescaled = dataclasses.replace(WIRE, current_scale=0.5,
                                   thresholds=tuple(0.64 * q for q in WIRE.thresholds))
    other = carry_memory(WIRE, state, rescaled)
    assert rescaled.force(other) == pytest.approx(WIRE.force(state))
    assert other.theta == pytest.approx(0.64 * state.theta)


def test_option_changes_are_bumpless():
    ctrl, plant = HysteresisPI(FF), ModelWire(WIRE)
    run(ctrl, plant, [6.0] * 300)
    before = ctrl.command
    ctrl.reconfigure(dataclasses.replace(FF, poles=(0.6, 0.7), feedforward_pole=0.5,
                                         reference_lead=3.0, slope_floor=20.0))
    assert ctrl.command == before
    s = ctrl.step(plant.force, 6.0)
    assert abs(s.command - before) < 0.01


def test_switching_kinds_is_bumpless_both_ways():
    linear = ControllerConfig(TvpModel(b1=0.0256, a1=(-0.962,),
                                       units=ModelUnits(force_offset=2.885, force_scale=8.667,
                                                        current_scale=0.4)))
    ctrl = make_controller(linear)
    plant = ModelWire(WIRE)
    run(ctrl, plant, [6.0] * 400)
    held = ctrl.command
    ctrl = reconfigure(ctrl, FF)
    assert isinstance(ctrl, HysteresisPI) and ctrl.command == pytest.approx(held)
    first = ctrl.step(plant.force, 6.0)
    assert abs(first.command - held) < 0.01
    plant.step(first.command)
    run(ctrl, plant, [7.0] * 400)
    held = ctrl.command
    ctrl = reconfigure(ctrl, linear)
    assert isinstance(ctrl, GainScheduledPI) and ctrl.command == pytest.approx(held)
    assert abs(ctrl.step(plant.force, 7.0).command - held) < 0.01


@pytest.mark.parametrize('change, words', [
    (dict(feedforward_pole=1.0), 'feedforward_pole'),
    (dict(feedforward_pole=math.nan), 'feedforward_pole'),
    (dict(reference_lead=-1.0), 'reference_lead'),
    (dict(reference_lead=math.inf), 'reference_lead'),
    (dict(lead_step=0.0), 'lead_step'),
    (dict(slope_floor=0.0), 'slope_floor'),
    (dict(slope_floor=math.nan), 'slope_floor'),
    (dict(poles=(1.0, 0.8)), 'poles'),
    (dict(tracking_poles=(0.0, 0.3)), 'tracking_poles'),
    (dict(tracking_poles=(0.2,)), 'tracking_poles'),
    (dict(tracking_rate=0.0), 'tracking_rate'),
    (dict(tracking_rate=math.inf), 'tracking_rate'),
    (dict(current_limits=(0.3, 0.1)), 'min < max'),
    (dict(error_deadband=-0.1), 'error_deadband'),
    (dict(model=dataclasses.replace(WIRE, weights=(-1.0,) + WIRE.weights[1:])), '>= 0'),
    (dict(model=dataclasses.replace(WIRE, tau=math.nan)), 'model.tau'),
    (dict(model=TvpModel(b1=1.0, a1=(-0.9,))), 'hysteresis model'),
])
def test_invalid_configs_are_refused_and_change_nothing(change, words):
    bad = dataclasses.replace(FF, **change)
    reason = validate_hysteresis_config(bad)
    assert reason and words in reason
    with pytest.raises(ValueError):
        HysteresisPI(bad)
    ctrl, twin = HysteresisPI(FF), HysteresisPI(FF)
    ctrl.step(5.0, 6.0)
    twin.step(5.0, 6.0)
    with pytest.raises(ValueError):
        ctrl.reconfigure(bad)
    assert ctrl.config == FF
    assert ctrl.step(5.1, 6.0) == twin.step(5.1, 6.0)


def test_parameters_of_a_hysteresis_file_build_the_controller_or_say_what_is_missing():
    values = dict(WIRE.to_parameters(), feedforward=True)
    assert validate_model_parameters(values) is None
    config = config_from_parameters(values)
    assert isinstance(config, HysteresisControllerConfig) and config.model == WIRE
    reason = validate_model_parameters({'model.kind': 'hysteresis'})
    assert 'model.weights' in reason and 'not set' in reason
    del values['model.weights']
    assert 'model.weights' in validate_model_parameters(values)
    assert 'model.kind' in validate_model_parameters({'model.kind': 'preisach'})
    nan = dict(WIRE.to_parameters(), **{'model.force_offset': math.nan})
    assert 'force_offset' in validate_model_parameters(nan)


def test_kp_warning_when_the_poles_are_faster_than_the_thermal_pole():
    assert kp_warning(FF) is None
    fast = dataclasses.replace(FF, model=dataclasses.replace(WIRE, tau=0.05))
    assert 'kp <= 0' in kp_warning(fast)


@pytest.mark.parametrize('force', [1e300, -1e300, 1e15])
def test_absurd_force_samples_give_a_finite_command_or_a_fault_at_0_A(force):
    for model in (WIRE, random_model(20, seed=4, tau=1e5)):
        config = dataclasses.replace(FF, model=model, slope_floor=1e-6)
        ctrl = HysteresisPI(config)
        s = ctrl.step(force, 6.0)
        assert math.isfinite(s.command) and 0.0 <= s.command <= 0.4
        assert s.fault is None or s.command == 0.0
        for value in (ctrl.state.theta, ctrl.model_force(), s.theta, s.slope):
            assert math.isfinite(value)
        assert math.isfinite(ctrl.step(6.0, 6.0).command)
