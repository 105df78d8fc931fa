"""GainScheduledPI: the law, saturation, anti-windup, bumpless changes, options."""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sma_control.core.controller import (ControllerConfig, GainScheduledPI,
                                         validate_config)
from sma_control.core.model import TvpModel
from sma_control.core.units import GRAM_FORCE

from paper_models import LINEAR, TVP


class FrozenPlant:
    """The model itself as the plant, in newtons and amperes."""

    def __init__(self, model: TvpModel, force: float) -> None:
        self.model = model
        self.state = model.state_at(force)

    @property
    def force(self) -> float:
        return self.model.force(self.state)

    def step(self, current: float) -> None:
        self.model.step(self.state, current)


def run(pi, plant, references):
    steps = []
    for r in references:
        s = pi.step(plant.force, r)
        plant.step(s.command)
        steps.append(s)
    return steps


@pytest.mark.parametrize('model', [LINEAR, TVP], ids=['linear', 'tvp'])
def test_step_settles_with_zero_steady_state_error(model):
    pi = GainScheduledPI(ControllerConfig(model))
    plant = FrozenPlant(model, 295 * GRAM_FORCE)
    steps = run(pi, plant, [6.0] * 300)
    assert abs(plant.force - 6.0) < 1e-9
    assert abs(steps[-1].error) < 1e-9
    assert not steps[-1].saturated
    assert all(0.0 <= s.command <= 0.4 for s in steps)


def test_control_step_reports_error_in_newtons_and_the_scheduled_gains():
    pi = GainScheduledPI(ControllerConfig(TVP))
    force = TVP.units.y_to_force(400.0)
    s = pi.step(force, force + 0.5)
    assert s.error == pytest.approx(0.5)
    assert s.chi == pytest.approx(20.0)
    assert s.a1 == pytest.approx(-0.9725)
    assert s.kp == pytest.approx(2027.4, abs=0.05) and s.ki == pytest.approx(243.9, abs=0.05)
    # first step after a reset: integral increment only, in mA^2 -> A
    assert s.command == pytest.approx(1e-3 * math.sqrt(s.ki * 0.5 / GRAM_FORCE))


def test_saturation_holds_limits_and_recovers_without_windup():
    config = ControllerConfig(LINEAR, current_limits=(0.05, 0.3))
    pi = GainScheduledPI(config)
    plant = FrozenPlant(LINEAR, 3.0)
    high = run(pi, plant, [11.5] * 200)        # unreachable at 0.3 A
    assert all(0.05 <= s.command <= 0.3 for s in high)
    assert high[-1].command == 0.3 and high[-1].saturated
    low = run(pi, plant, [4.0] * 200)
    # no windup: the very first sample asking for less leaves the limit
    assert low[0].command < 0.3
    assert abs(plant.force - 4.0) < 1e-6
    # a positional PI fed the same errors would still be wound up far past the limit
    integral = sum(s.error for s in high) / LINEAR.units.force_scale * high[-1].ki
    assert integral * LINEAR.units.current_scale > 1.0


def test_saturation_below_with_current_squared_is_safe():
    pi = GainScheduledPI(ControllerConfig(TVP, current_limits=(0.0, 0.4)))
    pi.reset(0.2)
    s = pi.step(11.0, 3.0)                 # large negative error: u < 0 requested
    assert s.command == 0.0 and s.saturated
    assert not math.isnan(s.command)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-5.0, 20.0), st.floats(-5.0, 20.0)),
                min_size=1, max_size=60),
       st.sampled_from([TVP, LINEAR]),
       st.floats(0.0, 0.2), st.floats(0.21, 0.4))
def test_command_never_leaves_current_limits(samples, model, lo, hi):
    pi = GainScheduledPI(ControllerConfig(model, current_limits=(lo, hi),
                                          feedforward=True))
    for force, reference in samples:
        s = pi.step(force, reference)
        assert lo <= s.command <= hi


def test_gains_changing_every_sample_give_no_jump():
    """With constant error the increment is kI e only, whatever kp does."""
    model = TvpModel(b1=1.0, a1=(-0.9, -0.01))
    pi = GainScheduledPI(ControllerConfig(model, current_limits=(-1e9, 1e9)))
    pi.step(4.0, 5.0)
    prev = pi.step(4.0, 5.0)
    for k in range(30):
        poles = (0.5 + 0.015 * k, 0.9 - 0.01 * k)
        a1 = (-0.9 + 0.002 * k, -0.01 * (1 + k % 3))
        pi.reconfigure(ControllerConfig(dataclasses.replace(model, a1=a1), poles=poles,
                                        current_limits=(-1e9, 1e9)))
        s = pi.step(4.0, 5.0)
        assert s.command - prev.command == pytest.approx(s.ki * 1.0, abs=1e-9)
        # a positional law (kp e + kI sum e) would have jumped by (kp - kp_prev) e
        assert abs(s.kp - prev.kp) > 1e-3
        prev = s


def test_reconfigure_to_equivalent_units_changes_nothing():
    """The same model in other units: switching mid-run leaves the commands identical."""
    kgf_ma = dataclasses.replace(  # y in kgf above preload, u in A^2
        TVP, a1=(-0.9665, -3e-4 * math.sqrt(1000.0)), b1=1.64e-4 / 1000 * 1e6,
        units=dataclasses.replace(TVP.units, force_scale=1000 * GRAM_FORCE, current_scale=1.0))
    refs = [5.0] * 40 + [8.0] * 40 + [4.0] * 40
    plant_a = FrozenPlant(TVP, 3.0)
    plain = run(GainScheduledPI(ControllerConfig(TVP)), plant_a, refs)
    plant_b = FrozenPlant(TVP, 3.0)
    pi = GainScheduledPI(ControllerConfig(TVP))
    switched = []
    for k, r in enumerate(refs):
        if k % 7 == 3:
            pi.reconfigure(ControllerConfig(kgf_ma if k % 2 else TVP))
        s = pi.step(plant_b.force, r)
        plant_b.step(s.command)
        switched.append(s.command)
    assert np.allclose(switched, [s.command for s in plain], atol=1e-9)


def test_reconfigure_with_narrower_limits_clamps_the_held_command():
    pi = GainScheduledPI(ControllerConfig(LINEAR))
    pi.reset(0.35)
    pi.reconfigure(ControllerConfig(LINEAR, current_limits=(0.0, 0.2)))
    assert pi.command == 0.2
    assert pi.step(5.0, 5.0).command == 0.2


@pytest.mark.parametrize('change, words', [
    (dict(poles=(1.0, 0.8)), 'poles must each lie in (0, 1)'),
    (dict(poles=(0.8, 0.0)), 'poles must each lie in (0, 1)'),
    (dict(model=dataclasses.replace(TVP, b1=0.0)), 'model.b1 must not be 0'),
    (dict(model=dataclasses.replace(TVP, b1=-1e-4)), 'kI'),
    (dict(current_limits=(0.3, 0.1)), 'min < max'),
    (dict(current_limits=(0.0, math.inf)), 'finite'),
    (dict(error_deadband=-0.1), 'error_deadband'),
])
def test_invalid_configs_are_refused_and_change_nothing(change, words):
    bad = dataclasses.replace(ControllerConfig(TVP), **change)
    reason = validate_config(bad)
    assert reason is not None and words in reason
    with pytest.raises(ValueError, match='.'):
        GainScheduledPI(bad)
    pi, twin = GainScheduledPI(ControllerConfig(TVP)), GainScheduledPI(ControllerConfig(TVP))
    pi.step(5.0, 6.0)
    twin.step(5.0, 6.0)
    with pytest.raises(ValueError):
        pi.reconfigure(bad)
    assert pi.config == ControllerConfig(TVP)
    assert pi.step(5.1, 6.0) == twin.step(5.1, 6.0)


def test_non_finite_inputs_raise_and_leave_state_alone():
    pi, twin = GainScheduledPI(ControllerConfig(TVP)), GainScheduledPI(ControllerConfig(TVP))
    pi.step(5.0, 6.0)
    twin.step(5.0, 6.0)
    for bad in ((math.nan, 6.0), (5.0, math.inf)):
        with pytest.raises(ValueError, match='finite'):
            pi.step(*bad)
    assert pi.step(5.1, 6.0) == twin.step(5.1, 6.0)


def test_deadband_skips_only_the_integral_increment():
    model = TvpModel(b1=1.0, a1=(-0.9,))
    banded = GainScheduledPI(ControllerConfig(model, error_deadband=0.1,
                                              current_limits=(-10, 10)))
    exact = GainScheduledPI(ControllerConfig(model, current_limits=(-10, 10)))
    for pi in (banded, exact):
        pi.reset(1.0)
    # inside the band with constant force: the command holds
    inside = [banded.step(5.0, 5.05).command for _ in range(5)]
    assert inside == [1.0] * 5
    # the exact law integrates the same small error
    drift = [exact.step(5.0, 5.05).command for _ in range(5)]
    ki = (1 - 0.8) ** 2 / model.b1
    assert drift == pytest.approx([1.0 + (k + 1) * ki * 0.05 for k in range(5)])
    # outside the band it integrates again
    assert banded.step(5.0, 5.3).command > 1.0
    # the proportional increment still acts inside the band
    banded.reset(1.0)
    banded.step(5.0, 5.0)
    s = banded.step(5.05, 5.0)
    assert s.command == pytest.approx(1.0 + s.kp * (-0.05))


def test_deadband_zero_is_the_paper_law():
    a = GainScheduledPI(ControllerConfig(TVP))
    b = GainScheduledPI(ControllerConfig(TVP, error_deadband=0.0))
    plant_a, plant_b = FrozenPlant(TVP, 3.0), FrozenPlant(TVP, 3.0)
    assert run(a, plant_a, [6.0] * 50) == run(b, plant_b, [6.0] * 50)


def test_feedforward_adds_the_model_steady_state_inside_saturation():
    config = ControllerConfig(TVP, feedforward=True)
    pi = GainScheduledPI(config)
    force = 3.0
    s = pi.step(force, 6.0)
    # after a reset: full feedforward plus the integral increment, in mA^2
    u = TVP.steady_state_u(TVP.units.force_to_y(6.0)) + s.ki * (6.0 - force) / GRAM_FORCE
    assert s.command == pytest.approx(1e-3 * math.sqrt(u))
    # a reference above what 0.4 A can hold saturates, it does not exceed
    assert pi.step(force, 40.0).command == 0.4


def test_feedforward_moves_the_command_by_the_model_steady_state_change():
    def settled_then_step(ff):
        pi = GainScheduledPI(ControllerConfig(TVP, feedforward=ff))
        plant = FrozenPlant(TVP, 3.0)
        run(pi, plant, [5.0] * 300)
        assert abs(plant.force - 5.0) < 1e-9
        return TVP.units.current_to_u(pi.step(plant.force, 5.3).command)
    extra = settled_then_step(True) - settled_then_step(False)
    to_y = TVP.units.force_to_y
    ff = TVP.steady_state_u(to_y(5.3)) - TVP.steady_state_u(to_y(5.0))
    assert ff > 1000.0   # mA^2: a real difference, not noise
    assert extra == pytest.approx(ff, rel=1e-4)


def test_switching_feedforward_on_at_run_time_is_bumpless():
    off = ControllerConfig(TVP)
    a, b = GainScheduledPI(off), GainScheduledPI(off)
    plant = FrozenPlant(TVP, 3.0)
    for _ in range(30):
        s = a.step(plant.force, 6.0)
        b.step(plant.force, 6.0)
        plant.step(s.command)
    b.reconfigure(dataclasses.replace(off, feedforward=True))
    # same reference: the feedforward held so far is counted, the command continues
    assert b.step(plant.force, 6.0).command == pytest.approx(a.step(plant.force, 6.0).command)
    # a reference change then acts through the feedforward as well
    assert b.step(plant.force, 6.02).command > a.step(plant.force, 6.02).command


def test_reset_restarts_from_the_given_command_without_a_proportional_kick():
    pi = GainScheduledPI(ControllerConfig(LINEAR))
    pi.step(3.0, 9.0)
    pi.reset(0.1)
    assert pi.command == pytest.approx(0.1)
    s = pi.step(5.0, 6.0)
    expect_u = LINEAR.units.current_to_u(0.1) + s.ki * 1.0 / LINEAR.units.force_scale
    assert s.command == pytest.approx(LINEAR.units.u_to_current(expect_u))
    pi.reset(5.0)   # clamped to the limits
    assert pi.command == 0.4
