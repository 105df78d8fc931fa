"""Pure safety, timing and calibration logic shared by hardware and sim_plant."""
import math

import pytest

from sma_hw.calibration import Calibration
from sma_hw.safety import SafetyConfig, SafetySupervisor
from sma_hw.timing import RateMonitor


def supervisor(**kw) -> SafetySupervisor:
    return SafetySupervisor(SafetyConfig(**{'max_current': 0.4, 'command_timeout': 0.5,
                                            'max_force': 10.0, **kw}))


@pytest.mark.parametrize('value, expected, event', [
    (0.2, 0.2, None), (0.4, 0.4, None), (0.41, 0.4, 'clamped'), (1e9, 0.4, 'clamped'),
    (-0.1, 0.0, 'clamped'), (math.nan, 0.0, 'rejected'), (math.inf, 0.0, 'rejected'),
    (-math.inf, 0.0, 'rejected'), ('x', 0.0, 'rejected')])
def test_command_limits(value, expected, event):
    sup = supervisor()
    decision = sup.command(value, 0.0)
    assert decision.current == expected
    assert decision.event == event
    if event:
        assert sup.events[event] == 1


def test_nan_after_a_valid_command_gives_zero_not_the_previous_value():
    sup = supervisor()
    assert sup.command(0.3, 0.0).current == 0.3
    assert sup.command(math.nan, 0.05).current == 0.0


def test_watchdog_trips_once_after_timeout_and_a_command_rearms_it():
    sup = supervisor(command_timeout=0.5)
    assert not sup.watchdog_expired(100.0)          # never armed: no command yet
    sup.command(0.3, 1.0)
    assert not sup.watchdog_expired(1.49)
    assert sup.watchdog_expired(1.5)
    assert sup.watchdog_tripped
    assert not sup.watchdog_expired(2.0)            # reported once
    assert sup.events['watchdog'] == 1
    sup.command(0.3, 2.0)
    assert not sup.watchdog_tripped
    assert sup.watchdog_expired(2.6)
    sup.disarm_watchdog()
    assert not sup.watchdog_expired(100.0)


def test_overload_latches_until_reset_with_a_safe_sample():
    sup = supervisor(max_force=10.0)
    assert not sup.check_force(9.9, False)
    assert sup.check_force(10.1, False)
    assert 'overload' in sup.fault
    assert not sup.check_force(12.0, False)         # already latched: not counted again
    assert sup.events['overload'] == 1
    assert sup.command(0.3, 0.0).current == 0.0     # commands give 0 A while latched
    assert 'still above' in sup.reset_fault(10.5, False)
    assert sup.fault
    assert sup.reset_fault(5.0, False) is None
    assert not sup.fault
    assert sup.command(0.3, 0.1).current == 0.3


def test_saturated_reading_latches_a_fault_and_blocks_reset():
    sup = supervisor()
    assert sup.check_force(3.0, True)
    assert 'saturated' in sup.fault
    assert sup.reset_fault(3.0, True) == 'load-cell ADC still saturated'
    assert sup.reset_fault(3.0, False) is None


def test_non_finite_force_is_an_overload():
    sup = supervisor()
    assert sup.check_force(math.nan, False)


@pytest.mark.parametrize('field', ['max_current', 'command_timeout', 'max_force'])
@pytest.mark.parametrize('bad', [0.0, -1.0, math.nan, math.inf])
def test_unusable_limits_are_refused(field, bad):
    with pytest.raises(ValueError, match=field):
        supervisor(**{field: bad})


def test_rate_monitor_counts_misses_and_jitter():
    mon = RateMonitor(0.05)
    t = 0.0
    for dt in [0.05] * 10 + [0.2] + [0.05] * 9:
        t += dt
        mon.tick(t)
    st = mon.stats()
    assert st.samples == 20
    assert st.deadline_misses == 1
    assert st.jitter_max == pytest.approx(0.15)
    assert st.achieved_rate == pytest.approx(19 / (0.2 + 18 * 0.05))
    assert 0.0 < st.jitter_rms < st.jitter_max


def test_calibration_round_trip_and_problems():
    cal = Calibration(force_gain=0.002, force_offset=1000.0, current_gain=8190.0,
                      current_offset=5.0)
    assert cal.force(1500.0) == pytest.approx(1.0)
    assert cal.current(cal.command(0.3)) == pytest.approx(0.3)
    assert cal.validate() is None
    assert 'current_gain' in Calibration(current_gain=-1.0).validate()
    assert 'force_gain' in Calibration(force_gain=0.0).validate()
    assert 'finite' in Calibration(force_offset=math.nan).validate()
