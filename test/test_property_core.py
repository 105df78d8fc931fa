"""
Property-based bad input on the pure cores: model, gains, PI law, SRIV input checks.

The core tests check the law on the paper's two models; here hypothesis draws
the models, limits, options and inputs themselves (bounded example counts, no
deadlines: nothing here is timed), so the safety promises hold for any
configuration a user or ``identify`` can produce, not only for the shipped ones.
"""
import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import assume, given, HealthCheck, settings, strategies as st

from controller_fuzz import (any_float, CoreController, plausible_sets, sample_runs,
                             set_sequences)
from model_round_trip import assert_round_trip
from sma_control.core.controller import ControllerConfig, GainScheduledPI, validate_config
from sma_control.core.gains import pole_placement_gains
from sma_control.core.model import ModelUnits, TvpModel
from sma_control.core.operating_range import operating_forces
from sma_control.core.parameters import (config_from_parameters, DEFAULTS, load_params_file,
                                         NODE_DEFAULTS, validate_parameters)
from sma_control.ident.data import check_series, DataError
from sma_control.ident.sriv import sriv, Structure

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6)
positive = st.floats(min_value=1e-3, max_value=1e3)
pole = st.floats(min_value=0.01, max_value=0.99)
# anything a parameter message or a hand-written YAML can hold
junk = st.one_of(st.none(), st.booleans(), st.text(max_size=5),
                 st.floats(allow_nan=True, allow_infinity=True),
                 st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3))


@st.composite
def models(draw):
    """Any usable model: b1 > 0, a1 of order 0..2, any offsets and scales, either input."""
    return TvpModel(
        b1=draw(st.floats(min_value=1e-6, max_value=10.0)),
        a1=tuple(draw(st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=3))),
        units=ModelUnits(force_offset=draw(st.floats(-10.0, 10.0)),
                         force_scale=draw(positive),
                         current_offset=draw(st.floats(-0.1, 0.1)),
                         current_scale=draw(st.floats(min_value=1e-3, max_value=100.0)),
                         input=draw(st.sampled_from(['current', 'current_squared']))))


@st.composite
def configs(draw):
    """Any configuration validate_config accepts, with limits inside [0, 0.4] A."""
    lo = draw(st.floats(0.0, 0.3))
    hi = draw(st.floats(lo + 1e-3, 0.4))
    return ControllerConfig(model=draw(models()), poles=(draw(pole), draw(pole)),
                            current_limits=(lo, hi),
                            error_deadband=draw(st.floats(0.0, 1.0)),
                            feedforward=draw(st.booleans()))


samples = st.lists(st.tuples(finite, finite), min_size=1, max_size=40)
#: the controller's parameters as config/sim_tvp.yaml gives them
SIM_TVP = load_params_file(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..',
                                        'config', 'sim_tvp.yaml'))


# --- model --------------------------------------------------------------------------------
@SETTINGS
@given(models(), st.floats(-1.0, 1.0), st.floats(-1e3, 1e3))
def test_model_unit_maps_are_monotone_inverse_and_finite(model, current, force):
    units = model.units
    y = units.force_to_y(force)
    assert units.y_to_force(y) == pytest.approx(force, rel=1e-9, abs=1e-9)
    u = units.current_to_u(current)
    assert math.isfinite(u)
    assert math.isfinite(model.chi(y)) and model.chi(y) >= 0.0
    back = units.u_to_current(u)
    if units.squared and current < units.current_offset:
        assert back == pytest.approx(units.current_offset)   # below the offset: no heating
    else:
        assert back == pytest.approx(current, rel=1e-6, abs=1e-9)
    assert units.current_to_u(current + 0.01) >= u              # more current, never less u


@SETTINGS
@given(model=models())
def test_a_tvp_model_survives_its_parameters_and_a_parameter_file(model, tmp_path_factory):
    """from_parameters(to_parameters(m)) == m, directly, by model.kind and through YAML."""
    assert_round_trip(model, TvpModel, tmp_path_factory.mktemp('tvp'))


# --- gains and configuration ----------------------------------------------------------------
@SETTINGS
@given(models(), pole, pole)
def test_valid_design_always_has_positive_integral_gain(model, l1, l2):
    config = ControllerConfig(model=model, poles=(l1, l2))
    assert validate_config(config) is None
    _, ki = pole_placement_gains(model.a1[0], model.b1, (l1, l2))
    assert ki > 0.0


@SETTINGS
@given(st.sampled_from(sorted(DEFAULTS)), junk)
def test_any_parameter_value_is_either_usable_or_refused_with_a_reason(name, value):
    """What the node's validate() does with user input: never an exception, never NaN used."""
    try:
        config = config_from_parameters({name: value})
    except (TypeError, ValueError):
        return                  # e.g. a scalar where an array belongs: the node refuses it
    reason = validate_config(config)
    if reason is None:
        units = config.model.units
        numbers = (config.model.b1, *config.model.a1, units.force_offset, units.force_scale,
                   units.current_offset, units.current_scale, *config.poles,
                   *config.current_limits, config.error_deadband)
        assert all(math.isfinite(v) for v in numbers)
        GainScheduledPI(config).step(5.0, 6.0)
    else:
        assert isinstance(reason, str) and reason


@SETTINGS
@given(configs(), st.sampled_from(['b1', 'force_scale', 'current_scale', 'force_offset']),
       st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_model_numbers_are_always_refused(config, field, bad):
    model = (dataclasses.replace(config.model, b1=bad) if field == 'b1' else
             dataclasses.replace(config.model,
                                 units=dataclasses.replace(config.model.units, **{field: bad})))
    broken = ControllerConfig(model=model, poles=config.poles,
                              current_limits=config.current_limits)
    assert validate_config(broken)
    with pytest.raises(ValueError):
        GainScheduledPI(broken)


# --- PI law -----------------------------------------------------------------------------------
@SETTINGS
@given(configs(), samples)
def test_command_is_finite_and_inside_the_limits_for_any_model_and_input(config, seq):
    pi = GainScheduledPI(config)
    lo, hi = config.current_limits
    for force, reference in seq:
        s = pi.step(force, reference)
        assert math.isfinite(s.command) and lo <= s.command <= hi
        assert math.isfinite(s.kp) and math.isfinite(s.ki)


@SETTINGS
@given(configs(), configs(), samples, samples)
def test_reconfigure_at_any_point_keeps_the_command_inside_the_new_limits(a, b, first, then):
    pi = GainScheduledPI(a)
    for force, reference in first:
        pi.step(force, reference)
    pi.reconfigure(b)
    lo, hi = b.current_limits
    assert lo <= pi.command <= hi
    for force, reference in then:
        s = pi.step(force, reference)
        assert math.isfinite(s.command) and lo <= s.command <= hi


@SETTINGS
@given(configs(), samples, st.sampled_from([math.nan, math.inf, -math.inf]),
       st.booleans())
def test_a_non_finite_input_raises_and_changes_nothing(config, seq, bad, in_force):
    pi = GainScheduledPI(config)
    for force, reference in seq:
        pi.step(force, reference)
    before = pi.command
    with pytest.raises(ValueError):
        pi.step(bad, 5.0) if in_force else pi.step(5.0, bad)
    assert pi.command == before
    twin = GainScheduledPI(config)
    for force, reference in seq:
        twin.step(force, reference)
    assert pi.step(4.0, 6.0).command == twin.step(4.0, 6.0).command   # state untouched


# --- the whole controller: any parameter sets, any inputs (issue 10) ----------------------------
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
batches = st.lists(sample_runs, min_size=1, max_size=4)


@FUZZ
@given(sets=set_sequences(), samples=batches, start=st.sampled_from(['defaults', 'sim']))
def test_any_parameter_sets_in_sequence_and_any_inputs_never_give_a_non_finite_command(
        sets, samples, start):
    """Sets of 1-4 parameters over the whole float range, applied one after another."""
    controller = CoreController({} if start == 'defaults' else SIM_TVP)
    for changes, batch in zip(sets, samples):
        reason = controller.set(changes)
        assert reason is None or (isinstance(reason, str) and reason)
        for force, reference in batch:
            controller.check_command(controller.sample(force, reference))
            controller.check_state()


@FUZZ
@given(values=plausible_sets(), fractions=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30),
       references=st.lists(any_float, min_size=1, max_size=30))
def test_an_accepted_set_computes_every_sample_of_its_operating_range(values, fractions,
                                                                      references):
    """What validation promises: no fault anywhere in the widened reference range."""
    assume(validate_parameters(values) is None)
    controller = CoreController(values)
    f_lo, f_hi = operating_forces(values['reference_limits'])
    lo, hi = values['current_limits']
    for fraction, reference in zip(fractions, references * len(fractions)):
        command = controller.sample(f_lo + fraction * (f_hi - f_lo), reference)
        # 0 A only until the first finite reference
        assert command is None or lo <= command <= hi or \
            (command == 0.0 and controller.supervisor.status().values['reference [N]'] == 'none')
    assert controller.supervisor.counts['faults'] == 0, controller.supervisor.status().message
    controller.check_state()


@SETTINGS
@given(st.dictionaries(st.sampled_from(sorted(set(DEFAULTS) | set(NODE_DEFAULTS))), junk,
                       min_size=1, max_size=4))
def test_validate_parameters_answers_any_values_with_a_reason_or_none(values):
    reason = validate_parameters(values)
    assert reason is None or (isinstance(reason, str) and reason)


# --- SRIV input checks ------------------------------------------------------------------------
@st.composite
def series(draw):
    """Force/current series of any length, possibly with NaN/inf, constant or of unequal size."""
    n = draw(st.integers(0, 300))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 16)))
    current = rng.uniform(0.0, 0.4, n)
    force = 3.0 + np.convolve(np.append(current, 0.0), 0.1 * 0.9 ** np.arange(30))[:n]
    force += rng.normal(0, 0.01, n)
    kind = draw(st.sampled_from(['ok', 'nan', 'inf', 'constant_u', 'constant_y', 'ragged']))
    if kind in ('nan', 'inf') and n:
        target = force if draw(st.booleans()) else current
        target[draw(st.integers(0, n - 1))] = math.nan if kind == 'nan' else -math.inf
    elif kind == 'constant_u':
        current[:] = 0.2
    elif kind == 'constant_y':
        force[:] = 3.0
    elif kind == 'ragged':
        current = current[:max(0, n - 1 - draw(st.integers(0, 5)))]
    return force, current, kind


@SETTINGS
@given(series(), st.integers(10, 120))
def test_data_checks_refuse_bad_series_and_sriv_never_returns_nan(data, min_samples):
    force, current, kind = data
    try:
        check_series(force, current, min_samples)
    except DataError as exc:
        assert str(exc)
        return
    assert kind == 'ok' and len(force) >= min_samples
    try:
        res = sriv(force - force[0], current, Structure(1, 1, 1))
    except np.linalg.LinAlgError:
        return                              # refused loudly: acceptable
    assert np.all(np.isfinite(res.theta))
    assume(np.isfinite(res.rt2))
    assert res.rt2 <= 1.0
