"""The fixed-gain PI kind (model.kind: pi): its law, its refusals, its place in the controller."""
import math

import pytest

from sma_control.core.controller_kinds import make_controller, reconfigure
from sma_control.core.parameters import parse
from sma_control.core.pi_control import FixedPI, FixedPIConfig
from sma_control.core.supervisor import InputSupervisor, OK, WARN

PI_FILE = {'model.kind': 'pi', 'kp': 0.02, 'ki': 0.05, 'model.sample_time': 0.05}


def law(**changes) -> FixedPI:
    return FixedPI(FixedPIConfig(**{'kp': 0.02, 'ki': 0.05, 'sample_time': 0.05, **changes}))


def test_the_increments_are_kp_and_ki_times_the_sample_time():
    pi = law(kp=0.001)
    first = pi.step(4.0, 6.0)                       # e = 2 N, no e[k-1]: ki Ts e only
    assert first.command == pytest.approx(0.05 * 0.05 * 2.0)
    second = pi.step(5.0, 6.0)                      # e = 1 N: kp (1 - 2) + ki Ts 1
    assert second.command == pytest.approx(first.command - 0.001 + 0.05 * 0.05)
    assert (second.kp, second.ki) == (0.001, 0.05)
    assert math.isnan(second.chi) and math.isnan(second.a1)


def test_saturation_stores_the_limit_no_windup():
    pi = law(ki=100.0, current_limits=(0.0, 0.3))
    for _ in range(50):
        step = pi.step(0.0, 10.0)
    assert step.command == 0.3 and step.saturated
    assert pi.step(10.5, 10.0).command < 0.3        # leaves the limit at once


def test_the_deadband_skips_the_integral():
    pi = law(error_deadband=0.5)
    assert pi.step(5.8, 6.0).command == 0.0


def test_a_change_of_kind_and_of_gains_is_bumpless():
    tvp = make_controller(parse({}).law)
    for _ in range(3):
        tvp.step(5.9, 6.0)
    before = tvp.command
    assert 0.0 < before < 0.3
    pi = reconfigure(tvp, parse(PI_FILE).law)
    assert isinstance(pi, FixedPI) and pi.command == pytest.approx(before)
    assert pi.last_error == pytest.approx(0.1)
    pi.step(5.9, 6.0)                               # same error: only ki Ts e added
    assert pi.command == pytest.approx(before + 0.05 * 0.05 * 0.1)
    held = pi.command
    same = reconfigure(pi, parse({**PI_FILE, 'kp': 0.5}).law)
    assert same is pi and pi.command == held


def test_an_overflowing_increment_gives_0_a_and_a_reset():
    pi = law()
    pi.step(5.0, 6.0)
    step = pi.step(-1e308, 1e308)                   # error overflows to inf
    assert step.command == 0.0 and 'non-finite control law' in step.fault
    assert pi.command == 0.0 and pi.last_error is None


@pytest.mark.parametrize('change, reason', [
    ({'kp': 0.0, 'ki': 0.0}, 'kp and ki are both 0'),
    ({'kp': -0.1}, 'kp must be in [0, 10] A/N'),
    ({'ki': math.nan}, 'ki must be in [0, 1000] A/(N s)'),
    ({'model.sample_time': 0.0}, 'model.sample_time must be in (0, 1e+06] s for the pi kind'),
    ({'feedforward': True}, 'feedforward needs a model'),
    ({'current_limits': [0.0, 0.5]}, 'exceeds max_current 0.4 A'),
])
def test_the_controller_refuses_an_unusable_pi_set(change, reason):
    result = parse({**PI_FILE, **change})
    assert isinstance(result, str) and reason in result


def test_the_supervisor_holds_the_pi_to_its_sample_time():
    parsed = parse(PI_FILE)
    sup = InputSupervisor(parsed.law, parsed.limits)
    sup.reference(6.0)
    rows = [sup.force_sample(5.0, 1.0 + k * 0.05) for k in range(30)]
    assert rows[-1].command > 0.0 and sup.status().level == OK
    assert sup.status().values['model kind'] == 'pi'
    for k in range(30):                             # 15 % slower: WARN, still controlling
        row = sup.force_sample(5.0, 3.0 + k * 0.0575)
    assert sup.status().level == WARN and row.command > 0.0
    for k in range(30):                             # twice as slow: 0 A
        row = sup.force_sample(5.0, 5.0 + k * 0.1)
    assert row.command == 0.0
    # a non-finite force never reaches the law
    assert sup.force_sample(math.nan, 9.0) is None
