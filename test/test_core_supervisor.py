"""
InputSupervisor: what reaches the law, the force watchdog and the status, without ROS.

The node test (test_controller_node.py) checks the same behaviour over DDS;
here each rule is exercised directly, sample by sample and tick by tick.
"""
import dataclasses
import math

import numpy as np
import pytest

from sma_control.core.controller import GainScheduledPI
from sma_control.core.hysteresis_control import HysteresisPI
from sma_control.core.parameters import (config_from_parameters, supervisor_config_from_parameters,
                                         validate_parameters)
from sma_control.core.supervisor import (COMMAND, ERROR, InputSupervisor, OK, STATE_FIELDS,
                                         SupervisorConfig, validate_supervisor_config,
                                         PERIOD_WINDOW, WARN, WATCHDOG_TICKS)

from hysteresis_models import wire_model  # noqa: I100 - test helper

LAW = config_from_parameters({})                 # the paper's TVP model (node defaults)
LIMITS = SupervisorConfig(reference_limits=(0.0, 12.0), force_timeout=0.5)
FIELD = {name: i for i, name in enumerate(STATE_FIELDS)}
#: fields only the hysteresis kind fills (NaN with tvp)
HYSTERESIS_FIELDS = ('theta', 'slope', 'model_force')


def supervisor(**limits) -> InputSupervisor:
    """Return a fresh supervisor of the default law, its notes and status taken."""
    sup = InputSupervisor(LAW, dataclasses.replace(LIMITS, **limits), '/force')
    sup.drain_notes()
    sup.status()
    return sup


def texts(sup: InputSupervisor):
    """Return (level, text) of the notes since the last call."""
    return [(n.level, n.text) for n in sup.drain_notes()]


def run_ticks(sup: InputSupervisor, n: int):
    """Tick the watchdog n times; return the last (timed out, status)."""
    for _ in range(n):
        result = sup.tick()
    return result


# --- configuration ----------------------------------------------------------------------------
@pytest.mark.parametrize('limits, words', [
    (dict(reference_limits=(5.0, 1.0)), 'min < max'),
    (dict(reference_limits=(0.0, 1e308)), 'within [-1000, 1000] N'),
    (dict(reference_limits=(0.0,)), 'two finite numbers'),
    (dict(force_timeout=0.0), 'force_timeout must be > 0 s'),
    (dict(force_timeout=math.nan), 'force_timeout must be > 0 s'),
    (dict(sample_period_tolerance=0.5, sample_period_limit=0.5), '0 < tolerance < limit'),
    (dict(sample_period_tolerance=0.0), '0 < tolerance < limit'),
    (dict(sample_period_limit=math.inf), '0 < tolerance < limit'),
])
def test_unusable_limits_are_refused_with_their_reason_and_change_nothing(limits, words):
    bad = dataclasses.replace(LIMITS, **limits)
    reason = validate_supervisor_config(bad)
    assert reason and words in reason
    sup = supervisor()
    with pytest.raises(ValueError, match='.'):
        sup.configure(LAW, bad)
    assert sup.config == LIMITS


def test_limits_from_parameters_and_the_watchdog_period():
    config = supervisor_config_from_parameters({'reference_limits': [1.0, 9.0],
                                                'force_timeout': 2.0})
    assert config == SupervisorConfig((1.0, 9.0), 2.0)
    assert supervisor(force_timeout=2.0).watchdog_period == 2.0 / WATCHDOG_TICKS


# --- force samples ----------------------------------------------------------------------------
def test_zero_amperes_before_the_first_reference_then_the_law():
    sup, law = supervisor(), GainScheduledPI(LAW)
    row = sup.force_sample(5.0, 1.0)
    assert row[COMMAND] == 0.0 and math.isnan(row[FIELD['reference']])
    assert row[FIELD['enabled']] == 1.0 and len(row) == len(STATE_FIELDS)
    assert sup.status().message == 'waiting for the first reference: commanding 0 A'
    sup.reference(6.0)
    assert texts(sup) == [('info', 'first reference 6 N: control starts')]
    row = sup.force_sample(5.0, 2.0)
    step = law.step(5.0, 6.0)
    assert row == (2.0, 6.0, 5.0, step.error, step.chi, step.a1, step.kp, step.ki,
                   step.command, 0.0, 1.0, step.theta, step.slope, step.model_force, 0.0)
    assert sup.status().level == OK and sup.status().message == 'controlling'


def test_non_finite_force_samples_get_no_command_and_a_warning_for_one_tick():
    sup = supervisor()
    sup.reference(6.0)
    for bad in (math.nan, math.inf, -math.inf):
        assert sup.force_sample(bad, 1.0) is None
    notes = sup.drain_notes()
    assert [n.throttle for n in notes][-3:] == ['nan_force'] * 3
    assert notes[-1].text == 'ignored a non-finite force sample (-inf): no command for it'
    assert sup.counts['nan_force'] == 3 and sup.counts['samples'] == 0
    timed_out, status = sup.tick()
    assert not timed_out and status.level == WARN
    assert status.message == 'ignored non-finite inputs: 3 force, 0 reference samples so far'
    assert sup.force_sample(5.0, 1.0) is not None
    assert sup.tick()[1].message == 'controlling'        # one tick later: OK again


@pytest.mark.parametrize('bad', [1000.5, -1e308, 1e300, -2000.0])
def test_force_samples_no_wire_reads_get_no_command_and_a_warning(bad):
    sup = supervisor()
    sup.reference(6.0)
    assert sup.force_sample(bad, 1.0) is None
    note = sup.drain_notes()[-1]
    assert note.throttle == 'implausible_force' and note.level == 'warning'
    assert note.text.startswith(f'ignored a force sample of {bad:g} N, beyond +-1000 N')
    assert sup.counts['implausible_force'] == 1 and sup.counts['samples'] == 0
    status = sup.tick()[1]
    assert status.level == WARN and status.message.startswith('ignored force samples beyond')
    assert status.values['implausible force samples ignored'] == 1
    # the limit itself is still a force; the next plausible sample is answered
    assert sup.force_sample(1000.0, 2.0) is not None
    assert sup.force_sample(5.0, 3.0)[COMMAND] >= 0.0


def test_duplicated_and_older_stamps_are_ignored_unstamped_and_restarts_answered():
    sup = supervisor(force_timeout=0.5)
    sup.reference(6.0)
    assert sup.force_sample(5.0, 10.0) is not None
    assert sup.force_sample(5.0, 10.0) is None             # duplicate
    assert sup.force_sample(5.0, 9.8) is None              # older, within force_timeout
    note = sup.drain_notes()[-1]
    assert note.throttle == 'stale_force' and note.text.startswith(
        'ignored a force sample stamped 9.800000 s, not newer than the last one (10.000000 s)')
    assert sup.counts['stale_force'] == 2
    assert sup.tick()[1].message == 'ignored duplicated or out-of-order force samples: 2 so far'
    assert sup.force_sample(5.0, 0.0) is not None           # unstamped: arrival order
    assert sup.force_sample(5.0, 10.1) is not None
    assert sup.force_sample(5.0, 0.05) is not None          # back by 10 s: a restarted source
    assert ('info', 'force stamps went back 10.050 s (> force_timeout): a restarted source, '
            'new time base') in texts(sup)


# --- references -------------------------------------------------------------------------------
@pytest.mark.parametrize('value, used', [
    (1e308, 12.0), (-1e308, 0.0), (5e-324, 5e-324), (-0.0, 0.0), (1e-300, 1e-300),
    (12.0, 12.0), (20.0, 12.0),
])
def test_references_are_clamped_without_overflow(value, used):
    sup, law = supervisor(), GainScheduledPI(LAW)
    sup.reference(value)
    row = sup.force_sample(5.0, 1.0)
    assert row[FIELD['reference']] == used
    assert row[COMMAND] == law.step(5.0, used).command
    assert all(math.isfinite(row[FIELD[name]]) for name in STATE_FIELDS
               if name not in HYSTERESIS_FIELDS)


def test_a_clamped_reference_warns_while_it_is_outside_and_limits_reclamp_it():
    sup = supervisor()
    sup.reference(20.0)
    assert ('warning', 'reference 20 N outside reference_limits [0, 12] N: clamped to 12 N') \
        in texts(sup)
    assert sup.status_changed
    status = sup.status()
    assert status.level == WARN and status.message == \
        'reference 20 N clamped to 12 N (reference_limits)'
    assert status.values['references clamped'] == 1
    sup.configure(LAW, dataclasses.replace(LIMITS, reference_limits=(0.0, 30.0)))
    assert sup.status().message == 'controlling'           # 20 N is inside the new limits
    assert sup.force_sample(5.0, 1.0)[FIELD['reference']] == 20.0


def test_a_non_finite_reference_is_ignored_and_the_last_one_kept():
    sup = supervisor()
    sup.reference(6.0)
    sup.reference(math.nan)
    assert texts(sup)[-1] == ('warning', 'ignored a non-finite reference (nan): keeping 6.0')
    assert sup.force_sample(5.0, 1.0)[FIELD['reference']] == 6.0
    assert sup.counts['nan_reference'] == 1


# --- enable and the watchdog ------------------------------------------------------------------
def test_disable_gives_zero_amperes_and_enable_resumes_from_zero_without_a_kick():
    sup, law = supervisor(), GainScheduledPI(LAW)
    sup.reference(6.0)
    for t in (1.0, 2.0):
        sup.force_sample(5.0, t)
    assert sup.set_enabled(False) == (True, 'disabled: commanding 0 A, integrator reset')
    assert sup.set_enabled(False) == (False, 'already disabled')
    row = sup.force_sample(5.0, 3.0)
    assert row[COMMAND] == 0.0 and row[FIELD['enabled']] == 0.0
    assert sup.status().message == 'disabled (~/enable false): commanding 0 A'
    assert sup.set_enabled(True) == (True, 'enabled: control resumes from 0 A')
    assert sup.force_sample(5.0, 4.0)[COMMAND] == law.step(5.0, 6.0).command   # from reset


def test_silence_for_force_timeout_gives_zero_amperes_error_and_a_restart_from_zero():
    sup, law = supervisor(), GainScheduledPI(LAW)
    timed_out, status = run_ticks(sup, WATCHDOG_TICKS)
    assert timed_out and status.level == ERROR
    assert status.message == ("no force sample received yet on '/force' (force_timeout 0.5 s): "
                              'commanding 0 A')
    assert texts(sup)[-1][0] == 'warning'                  # at start-up: no alarm in the log
    sup.reference(6.0)
    sup.force_sample(5.0, 1.0)
    assert ('info', 'force samples are back: control resumes from 0 A') in texts(sup)
    law.step(5.0, 6.0)
    assert not sup.tick()[0]
    assert not run_ticks(sup, WATCHDOG_TICKS - 2)[0]       # 3 silent ticks: not yet
    timed_out, status = sup.tick()
    assert timed_out and status.message == \
        'no force sample for 0.5 s (force_timeout): commanding 0 A'
    assert texts(sup)[-1] == ('error', status.message)
    assert sup.tick()[0]                                   # every tick: 0 A again
    assert sup.counts['timeouts'] == 2
    law.reset(0.0)
    assert sup.force_sample(5.0, 2.0)[COMMAND] == law.step(5.0, 6.0).command


# --- the law's faults and warnings ------------------------------------------------------------
#: valid over reference_limits [0, 12] N, but a1 overflows at 900 N: chi^400 at chi = 6.7
FRAGILE_VALUES = {'model.force_offset': 0.0, 'model.force_scale': 20.0,
                  'model.a1': [-0.9] + [0.0] * 399 + [1e5]}
FRAGILE = config_from_parameters(FRAGILE_VALUES)


def test_a_sample_that_does_not_compute_gives_zero_error_and_control_resumes():
    assert validate_parameters(dict(FRAGILE_VALUES)) is None
    sup = InputSupervisor(FRAGILE, LIMITS, '/force')
    law = GainScheduledPI(FRAGILE)
    sup.reference(6.0)
    for t in (1.0, 2.0):
        assert sup.force_sample(5.0, t)[COMMAND] == law.step(5.0, 6.0).command
    row = sup.force_sample(900.0, 3.0)
    assert row[COMMAND] == 0.0 and sup.counts['faults'] == 1
    level, text = texts(sup)[-1]
    assert level == 'error' and text.startswith('non-finite control law at force 900 N')
    status = sup.status()
    assert status.level == ERROR and status.message == text
    assert status.values['last command [A]'] == '0'
    law.reset(0.0)
    assert sup.force_sample(5.0, 4.0)[COMMAND] == law.step(5.0, 6.0).command
    assert texts(sup) == [('info', 'the control law computes finitely again: '
                                   'control resumes from 0 A')]
    assert sup.status().level == ERROR                 # until the tick after the last fault
    sup.tick()
    assert sup.tick()[1].message == 'controlling'


def test_a_law_that_returns_a_non_finite_command_still_gives_zero_amperes():
    # no law of the package does (their own guard answers first); a future one might
    class NanLaw(GainScheduledPI):
        def step(self, force, reference):
            return super().step(force, reference)._replace(command=math.nan)

    sup = supervisor()
    sup._law = NanLaw(LAW)
    sup.reference(6.0)
    assert sup.force_sample(5.0, 1.0)[COMMAND] == 0.0
    assert sup.status().message == \
        'the law returned a non-finite command (nan): 0 A, state reset'


def test_kp_not_positive_over_the_reference_range_is_a_warning():
    fast = dataclasses.replace(LAW, poles=(0.99, 0.99))       # lambda1*lambda2 > -a1
    sup = InputSupervisor(fast, LIMITS)
    assert any(n.level == 'warning' and n.text.startswith('over reference_limits: kp <= 0')
               for n in sup.drain_notes())
    sup.reference(6.0)
    assert sup.status().message.startswith('kp <= 0 (down to')


def test_the_status_values_count_every_event():
    sup = supervisor()
    values = sup.status().values
    assert set(values) == {
        'force samples', 'non-finite force samples ignored',
        'implausible force samples ignored', 'stale force samples ignored',
        'non-finite references ignored', 'references clamped', 'saturated samples',
        'force timeouts', 'non-finite law samples (0 A)', 'heating without effect warnings',
        'hunting warnings', 'high command without force rise [s]', 'enabled', 'reference [N]',
        'last command [A]', 'last kp', 'last ki', 'model kind', 'force period [s]',
        'force period off model.sample_time (0 A)'}
    assert values['reference [N]'] == 'none' and values['last command [A]'] == 'none'


# --- a law with memory ------------------------------------------------------------------------
def test_a_hysteresis_law_follows_the_samples_answered_with_0_A_and_a_timeout_gap():
    model = wire_model()
    law = config_from_parameters(dict(model.to_parameters(), feedforward=True))
    sup = InputSupervisor(law, LIMITS, '/force')
    twin = HysteresisPI(law)
    dt = model.sample_time
    sup.reference(8.0)
    for k in range(1, 101):                       # heat the wire under control
        row = sup.force_sample(4.0, k * dt)
        assert row[COMMAND] == twin.step(4.0, 8.0).command
        assert row[FIELD['theta']] == pytest.approx(row[FIELD['chi']])
    sup.set_enabled(False)
    twin.reset(0.0)
    for k in range(101, 111):                     # disabled: 0 A, the memory cools
        assert sup.force_sample(4.0, k * dt)[COMMAND] == 0.0
        twin.idle()
    assert sup.law.state.theta == pytest.approx(twin.state.theta)
    sup.set_enabled(True)
    run_ticks(sup, WATCHDOG_TICKS)                # a force timeout: 40 samples missed
    row = sup.force_sample(4.0, 151 * dt)
    twin.reset(0.0)
    twin.idle(40)
    assert row[COMMAND] == pytest.approx(twin.step(4.0, 8.0).command, abs=1e-12)
    values = sup.status().values
    assert values['model kind'] == 'hysteresis'
    assert float(values['thermal state']) == pytest.approx(twin.state.theta, rel=1e-5)


def test_gain_range_over_the_reference_limits_of_the_papers_model():
    from sma_control.core.gains import pole_placement_gains
    from sma_control.core.parameters import DEFAULTS
    from sma_control.core.supervisor import gain_range
    config = config_from_parameters(DEFAULTS)
    model = config.model
    ends = model.a1_of_y(model.units.force_to_y(np.array([0.0, 12.0])))
    kp, ki = pole_placement_gains(ends, model.b1, config.poles)
    assert gain_range(config, (0.0, 12.0)) == \
        f'kp {min(kp):.4g} .. {max(kp):.4g}, kI {ki:.4g}'
    assert gain_range(config, (0.0, 12.0)).startswith('kp 1991 .. 2047, kI 243.9')


# --- the force period against the model's sample time -----------------------------------------
def hysteresis_supervisor() -> InputSupervisor:
    law = config_from_parameters(dict(wire_model().to_parameters(), feedforward=True))
    sup = InputSupervisor(law, LIMITS, '/force')
    sup.reference(8.0)
    sup.drain_notes()
    sup.status()
    return sup


def feed(sup: InputSupervisor, start: float, period: float, n: int):
    """Send n samples every ``period`` s after ``start``; return the rows and the last stamp."""
    rows = [sup.force_sample(4.0, start + k * period) for k in range(1, n + 1)]
    return rows, start + n * period


def test_force_samples_at_another_rate_than_the_models_warn_then_stop_the_current():
    sup = hysteresis_supervisor()
    dt = sup.law.sample_time
    rows, t = feed(sup, 100.0, dt, 3 * PERIOD_WINDOW)
    assert all(r[COMMAND] > 0.0 for r in rows[1:])           # heating towards 8 N
    assert sup.status().level == OK and sup.measured_period == pytest.approx(dt)
    assert texts(sup) == []
    # the rig's sample_rate raised by 25 %: WARN, control goes on
    rows, t = feed(sup, t, dt / 1.25, PERIOD_WINDOW)
    notes = texts(sup)
    assert [level for level, _ in notes] == ['warning'], notes
    assert 'more than sample_period_tolerance 10%' in notes[0][1]
    assert sup.status().level == WARN and rows[-1][COMMAND] > 0.0
    # 20 Hz -> 50 Hz: 60 % off, beyond sample_period_limit: 0 A and ERROR
    rows, t = feed(sup, t, 0.02, PERIOD_WINDOW)
    notes = texts(sup)
    assert [level for level, _ in notes] == ['error']
    assert ('force samples come every 0.02 s (50 Hz), the model was identified at 0.05 s '
            '(model.sample_time): 60% off, more than sample_period_limit 50%: commanding '
            '0 A') in notes[0][1]
    assert rows[-1][COMMAND] == 0.0 and sup.status().level == ERROR
    assert sup.status().values['force period off model.sample_time (0 A)'] == 1
    # back at the model's rate: control resumes
    rows, t = feed(sup, t, dt, PERIOD_WINDOW)
    assert ('info', "force samples every 0.05 s again, within sample_period_limit of the "
            "model's 0.05 s: control resumes from 0 A") in texts(sup)
    assert rows[-1][COMMAND] > 0.0 and sup.status().level == OK


def test_one_lost_sample_or_jitter_is_not_a_rate_change():
    sup = hysteresis_supervisor()
    dt = sup.law.sample_time
    rng = np.random.default_rng(3)
    for k in range(1, 5 * PERIOD_WINDOW):       # stamps jitter by up to 5 ms; every 15th lost
        if k % 15 == 7:
            continue
        row = sup.force_sample(4.0, 100.0 + k * dt + rng.uniform(-0.1, 0.1) * dt)
        assert row[COMMAND] > 0.0 or k == 1
    assert sup.status().level == OK and texts(sup) == []


def test_a_tvp_model_has_no_sample_time_and_no_period_check():
    sup = supervisor()
    sup.reference(6.0)
    sup.drain_notes()
    rows, _ = feed(sup, 100.0, 0.005, 3 * PERIOD_WINDOW)
    assert all(math.isfinite(r[COMMAND]) for r in rows) and rows[-1][COMMAND] > 0.0
    assert sup.status().level == OK and sup.measured_period == pytest.approx(0.005)
