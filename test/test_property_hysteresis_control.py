"""
Property-based input on the hysteresis controller: any model, options, samples, parameters.

Hypothesis draws the operator (grid, masses, thermal time constant,
scaling), the law's options and the force and reference samples, so the
promises hold for any model ``identify`` or a user can produce: the command
is a number inside current_limits (never above max_current), and nothing
the law keeps (thermal state, model force, slope, gains) is ever NaN or
infinite.  A sample whose arithmetic overflows gives exactly 0 A and its
reason, as the tvp law does (docs/safety.md).
"""
import math

import numpy as np
from hypothesis import given, HealthCheck, settings, strategies as st

from sma_control.core.controller_kinds import make_controller, reconfigure
from sma_control.core.hysteresis import cell_count, HysteresisModel
from sma_control.core.hysteresis_control import (HysteresisControllerConfig, HysteresisPI,
                                                 validate_hysteresis_config)
from sma_control.core.parameters import (config_from_parameters, DEFAULTS,
                                         validate_model_parameters)

from hysteresis_models import wire_model  # noqa: I100 - test helper
from model_round_trip import assert_round_trip  # noqa: I100 - test helper

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

pole = st.floats(min_value=0.01, max_value=0.99)
sample = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([1e300, -1e300, 0.0, 5e-324]))
samples = st.lists(st.tuples(sample, sample), min_size=1, max_size=40)
junk = st.one_of(st.none(), st.booleans(), st.text(max_size=5),
                 st.floats(allow_nan=True, allow_infinity=True),
                 st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4))


@st.composite
def models(draw):
    """Any valid hysteresis model: grid, non-negative masses (some zero), any scaling."""
    n = draw(st.integers(1, 24))
    top = draw(st.floats(0.05, 4.0))
    q = np.sort(draw(st.lists(st.floats(0.0, top), min_size=n + 1, max_size=n + 1,
                              unique=True)))
    if np.any(np.diff(q) <= 1e-9 * top):
        q = np.linspace(0.0, top, n + 1)
    mass = st.one_of(st.just(0.0), st.floats(0.0, 1e3))
    return HysteresisModel(
        thresholds=tuple(q), weights=tuple(draw(st.lists(mass, min_size=cell_count(n),
                                                         max_size=cell_count(n)))),
        reversible_weights=tuple(draw(st.lists(mass, min_size=n, max_size=n))),
        force_offset=draw(st.floats(-100.0, 100.0)),
        tau=draw(st.floats(1e-2, 1e5)), sample_time=draw(st.floats(1e-3, 1.0)),
        current_offset=draw(st.floats(-0.1, 0.1)), current_scale=draw(st.floats(0.01, 10.0)))


@st.composite
def configs(draw):
    """Any configuration the validation accepts, with limits inside [0, 0.4] A."""
    lo = draw(st.floats(0.0, 0.3))
    hi = draw(st.floats(lo + 1e-3, 0.4))
    config = HysteresisControllerConfig(
        model=draw(models()), poles=(draw(pole), draw(pole)), current_limits=(lo, hi),
        error_deadband=draw(st.floats(0.0, 1.0)), feedforward=draw(st.booleans()),
        feedforward_pole=draw(st.floats(0.0, 0.999)), reference_lead=draw(st.floats(0.0, 60.0)),
        lead_step=draw(st.floats(1e-6, 10.0)), slope_floor=draw(st.floats(1e-6, 1e6)))
    assert validate_hysteresis_config(config) is None, validate_hysteresis_config(config)
    return config


@SETTINGS
@given(model=models())
def test_a_hysteresis_model_survives_its_parameters_and_a_parameter_file(
        model, tmp_path_factory):
    """from_parameters(to_parameters(m)) == m, directly, by model.kind and through YAML."""
    assert_round_trip(model, HysteresisModel, tmp_path_factory.mktemp('hysteresis'))


def check(ctrl, step, limits) -> None:
    """Inside current_limits, or exactly 0 A on a sample that did not compute (safety.md)."""
    lo, hi = limits
    assert math.isfinite(step.command)
    assert lo <= step.command <= hi or (step.fault and step.command == 0.0)
    for value in (step.kp, step.ki, step.theta, step.slope, step.model_force):
        assert math.isfinite(value)
    assert math.isfinite(ctrl.state.theta) and math.isfinite(ctrl.model_force())


@SETTINGS
@given(configs(), samples)
def test_any_model_and_samples_give_a_finite_command_inside_the_limits(config, seq):
    ctrl = HysteresisPI(config)
    for force, reference in seq:
        check(ctrl, ctrl.step(force, reference), config.current_limits)


@SETTINGS
@given(configs(), configs(), samples, samples, st.booleans())
def test_changes_and_kind_switches_at_any_point_keep_the_command_inside(a, b, first, then,
                                                                        via_tvp):
    ctrl = make_controller(a)
    for force, reference in first:
        ctrl.step(force, reference)
    if via_tvp:
        ctrl = reconfigure(ctrl, config_from_parameters({}))
        ctrl.step(5.0, 6.0)
    ctrl = reconfigure(ctrl, b)
    lo, hi = b.current_limits
    assert lo <= ctrl.command <= hi
    for force, reference in then:
        check(ctrl, ctrl.step(force, reference), b.current_limits)


@SETTINGS
@given(st.sampled_from(sorted(set(wire_model().to_parameters()) | {
    'feedforward_pole', 'reference_lead', 'lead_step', 'slope_floor', 'poles',
    'current_limits', 'error_deadband', 'feedforward'})), junk, samples)
def test_any_parameter_value_is_refused_with_a_reason_or_runs_finitely(name, value, seq):
    """What the node's validation does with a hysteresis file and one bad entry."""
    values = dict(wire_model().to_parameters(), feedforward=True)
    values[name] = value
    reason = validate_model_parameters(values)
    if reason is not None:
        assert isinstance(reason, str) and reason
        return
    config = config_from_parameters({**DEFAULTS, **values})
    ctrl = HysteresisPI(config)
    for force, reference in seq:
        check(ctrl, ctrl.step(force, reference), config.current_limits)
