"""
No NaN out of the law: risky parameter sets refused, a sample that overflows gives 0 A.

A parameter set whose arithmetic could overflow over the operating range is
refused with its reason, and a sample that does not compute all the same
gives 0 A, the reason and a reset (issue 10, docs/safety.md).

``CoreController`` (controller_fuzz.py) applies sets the way the node's
parameter services do: the whole candidate set through
``validate_parameters``, applied whole or not at all, the law reconfigured
bumplessly.
"""
import dataclasses
import math
import os
from typing import Dict

import pytest

from controller_fuzz import CoreController
from sma_control.core.controller import GainScheduledPI
from sma_control.core.operating_range import (a1_term_sum, operating_forces,
                                              validate_operating_range)
from sma_control.core.parameters import (config_from_parameters, DEFAULTS, load_params_file,
                                         NODE_DEFAULTS, validate_parameters)

CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config')
#: issue 10's path to NaN: three sets the controller accepted, in this order
#: (a force_scale near 1e-300, then an a1 that overflows at such a y)
NAN_SEQUENCE = ({'model.input': 'current'},
                {'model.force_scale': 1e-300},
                {'model.a1': [-0.9, 0.0, 1e10]})


def sim_tvp(**changes) -> Dict[str, object]:
    """Return the full parameter set of a controller started with config/sim_tvp.yaml."""
    values = dict(DEFAULTS, **NODE_DEFAULTS)
    values.update(load_params_file(os.path.join(CONFIG, 'sim_tvp.yaml')))
    values.update({k.replace('__', '.'): v for k, v in changes.items()})
    return values


def assert_safe(step, limits) -> None:
    """Check that a command is a number inside current_limits, or 0 A with a reason."""
    assert math.isfinite(step.command)
    if step.fault is None:
        assert limits[0] <= step.command <= limits[1]
    else:
        assert step.command == 0.0 and step.fault


# --- the regression ---------------------------------------------------------------------------
def test_the_issue_10_sequence_is_refused_where_it_would_overflow():
    # Before the fix all three sets were accepted and from the second sample
    # after the third every command was NaN (force 3 N, 3 N, 4 N, 4.5 N; 5 N wanted).
    service = CoreController(sim_tvp())
    for force in (3.0, 3.5):
        service.law.step(force, 5.0)
    reasons = [service.set(changes) for changes in NAN_SEQUENCE]
    steps = [service.law.step(force, 5.0) for force in (3.0, 3.0, 4.0, 4.5)]
    assert all(math.isfinite(s.command) for s in steps), steps   # NaN before the fix
    for step in steps:
        assert_safe(step, (0.0, 0.4))
        assert step.fault is None
    assert reasons[0] is None                                  # a linear input is fine
    assert 'model.force_scale must be within [1e-06, 10000] N' in reasons[1]
    assert 'model.a1 coefficients must each be at most 1e+06' in reasons[2]
    # the same changes at once (set_parameters_atomically): refused as a whole
    service = CoreController(sim_tvp())
    merged = {k: v for changes in NAN_SEQUENCE for k, v in changes.items()}
    assert service.set(merged)
    assert service.values == sim_tvp()


@pytest.mark.parametrize('change, words', [
    (dict(model__force_scale=5e-324), 'model.force_scale must be within'),
    (dict(model__force_scale=1e-300), 'model.force_scale must be within'),
    (dict(model__force_scale=2e4), 'model.force_scale must be within'),
    (dict(model__current_scale=1e-7), 'model.current_scale must be within'),
    (dict(model__current_scale=1e3), 'model.current_scale must be within'),
    (dict(model__force_offset=1000.5), 'model.force_offset must be within [-1000, 1000] N'),
    (dict(model__force_offset=-1e308), 'model.force_offset must be within'),
    (dict(model__current_offset=11.0), 'model.current_offset must be within [-10, 10] A'),
    (dict(model__b1=1e-31), 'model.b1 = 1e-31 is outside 1e-30 <= |b1| <= 1e+30'),
    (dict(model__b1=5e-324), 'model.b1'),
    (dict(model__b1=1e31), 'model.b1'),
    (dict(model__a1=[-0.9, 2e6]), 'model.a1 coefficients must each be at most 1e+06'),
    (dict(model__a1=[-0.9, 0.0, 1e6]), 'model.a1 terms reach'),   # 1.7e6 at 18 N
    (dict(reference_limits=[0.0, 1000.5]), 'reference_limits must lie within [-1000, 1000] N'),
    (dict(reference_limits=[-1e308, 0.0]), 'reference_limits must lie within'),
    (dict(reference_limits=[0.0, math.inf]), 'reference_limits must be two finite numbers'),
    (dict(reference_limits=[math.nan, 1.0]), 'reference_limits must be two finite numbers'),
    (dict(reference_limits=[1.0]), 'reference_limits must be two finite numbers'),
    (dict(model__b1=1e-25, feedforward=True), 'feedforward input u reaches'),
    (dict(model__a1=[math.nan]), 'model.a1 coefficients must be finite'),
    (dict(model__a1=['x']), 'model.a1 coefficients must be finite'),
    (dict(max_current='a lot'), 'max_current must be > 0 A'),
])
def test_parameter_sets_that_could_overflow_are_refused_with_their_reason(change, words):
    reason = validate_parameters(sim_tvp(**change))
    assert reason is not None and words in reason, reason


def test_the_bounds_accept_every_shipped_file_and_extreme_but_physical_units():
    for name in ('paper_tvp.yaml', 'paper_linear.yaml', 'sim_tvp.yaml', 'sim_linear.yaml'):
        values = dict(DEFAULTS, **NODE_DEFAULTS)
        values.update(load_params_file(os.path.join(CONFIG, name)))
        assert validate_parameters(values) is None, name
        assert validate_parameters(dict(values, feedforward=True)) is None, name
    # a micronewton and microampere model over the widest reference range
    assert validate_parameters(sim_tvp(
        model__force_scale=1e-6, model__current_scale=1e-6, model__a1=[-0.9],
        reference_limits=[-1000.0, 1000.0])) is None


def test_the_operating_range_is_the_reference_range_widened_by_half_its_span():
    assert operating_forces([0.0, 12.0]) == (-6.0, 18.0)
    # the term sum bounds a1 and every Horner partial sum, also below chi = 1
    assert a1_term_sum([-0.9, 0.5, -0.25], 4.0) == pytest.approx(0.9 + 2.0 + 4.0)
    assert a1_term_sum([-0.9, 0.5, -0.25], 0.1) == pytest.approx(0.9 + 0.5 + 0.25)


@pytest.mark.parametrize('model_change, words', [
    (dict(force_scale=1e-300), 'model output y reaches'),
    (dict(force_offset=6.0, force_scale=1.6e-14), 'error e reaches'),
    (dict(current_scale=1e-300), 'model input u at current_limits reaches'),
    (dict(b1=1e-320), 'the gains overflow'),
])
def test_the_range_check_bounds_every_value_of_the_sample(model_change, words):
    # models the physical bounds would refuse first: the range check is a second line
    config = config_from_parameters(sim_tvp())
    model = config.model
    unit_change = {k: v for k, v in model_change.items() if hasattr(model.units, k)}
    model = dataclasses.replace(model, units=dataclasses.replace(model.units, **unit_change),
                                **{k: v for k, v in model_change.items() if k not in unit_change})
    config = dataclasses.replace(config, model=model)
    reason = validate_operating_range(config, [0.0, 12.0])
    assert reason is not None and words in reason, reason


# --- the runtime guard ------------------------------------------------------------------------
@pytest.mark.parametrize('name', ['paper_tvp.yaml', 'sim_tvp.yaml'])
def test_a_sample_that_overflows_gives_zero_amperes_its_reason_and_a_reset(name):
    values = dict(DEFAULTS, **NODE_DEFAULTS)
    values.update(load_params_file(os.path.join(CONFIG, name)))
    config = config_from_parameters(dict(values, feedforward=True))
    law, twin = GainScheduledPI(config), GainScheduledPI(config)
    for force in (3.0, 3.5, 4.0):
        assert law.step(force, 6.0).command > 0.0
    step = law.step(1e308, 6.0)          # a force no wire has: y, a1 or the increment overflow
    assert step.command == 0.0 and not step.saturated
    assert step.fault.startswith('non-finite control law at force 1e+308 N, reference 6 N (')
    assert step.fault.endswith('): 0 A, state reset')
    # the next sample that computes resumes from 0 A, exactly as a law just reset
    twin.reset(0.0)
    for force in (4.0, 4.2, 4.4):
        again, expect = law.step(force, 6.0), twin.step(force, 6.0)
        assert again == expect and again.fault is None


def test_a_fault_changes_nothing_it_does_not_report():
    config = config_from_parameters(sim_tvp(current_limits=[0.05, 0.4]))
    law = GainScheduledPI(config)
    law.step(3.0, 6.0)
    step = law.step(1e308, 6.0)
    assert step.fault and step.command == 0.0      # 0 A, not current_limits' min
    assert law.command == 0.05                     # the state restarts from the bottom
    assert law.step(3.0, 6.0).fault is None


def test_a_reconfigure_whose_held_feedforward_does_not_compute_holds_none():
    # The last reference (900 N) lies far outside the new range, where the new
    # a1 (bounded over 0 .. 18 N, y < 1) overflows: chi^400 at chi = 6.7.
    service = CoreController(sim_tvp(feedforward=True, reference_limits=[0.0, 1000.0],
                                     model__a1=[-0.9]))
    service.law.step(3.0, 900.0)
    narrow = {'reference_limits': [0.0, 12.0], 'model.force_scale': 20.0,
              'model.a1': [-0.9] + [0.0] * 399 + [1e5]}
    assert service.set(narrow) is None
    model = config_from_parameters(service.values).model
    assert not math.isfinite(model.steady_state_u(model.units.force_to_y(900.0)))
    step = service.law.step(3.0, 12.0)        # the reference clamped to the new limits
    assert step.fault is None and 0.0 <= step.command <= 0.4
