"""Step and tracking metrics of sma_control.metrics on traces with known answers."""
import math

import numpy as np
import pytest

from sma_control.metrics import (detect_steps, step_metrics, step_response,
                                 tracking_metrics)

DT = 0.05


def first_order(start, target, tau, seconds):
    """Return a sampled first-order lag response: its rise and settling times are known."""
    t = np.arange(0.0, seconds, DT)
    return t, target + (start - target) * np.exp(-t / tau)


def test_first_order_step_has_textbook_rise_and_settling_times():
    tau = 1.5
    t, y = first_order(4.0, 8.0, tau, 30.0)
    r = step_response(t, y, 4.0, 8.0)
    assert r.overshoot == 0.0
    assert r.rise_time == pytest.approx(tau * math.log(9.0), abs=2 * DT)   # 3.30 s
    assert r.settling_time == pytest.approx(tau * math.log(50.0), abs=2 * DT)  # 5.87 s
    assert r.settled


def test_downward_step_is_scored_in_its_own_direction():
    t, y = first_order(8.0, 4.0, 1.0, 20.0)
    r = step_response(t, y, 8.0, 4.0)
    assert r.overshoot == 0.0
    assert r.rise_time == pytest.approx(math.log(9.0), abs=2 * DT)


def test_overshoot_is_percent_of_step_size():
    t = np.arange(0.0, 10.0, DT)
    y = np.full_like(t, 8.0)
    y[:20] = np.linspace(4.0, 8.0, 20)
    y[20:30] = 8.6                      # 0.6 N past an 4 N step: 15 %
    r = step_response(t, y, 4.0, 8.0)
    assert r.overshoot == pytest.approx(15.0)
    assert r.settling_time == pytest.approx(t[30])


def test_a_step_that_never_gets_there_has_no_rise_or_settling_time():
    t, y = first_order(4.0, 6.0, 1.0, 20.0)      # aims at 6 N while asked for 8 N
    r = step_response(t, y, 4.0, 8.0)
    assert math.isnan(r.rise_time) and math.isnan(r.settling_time)
    assert not r.settled


def test_settling_needs_to_stay_inside_the_band():
    t = np.arange(0.0, 10.0, DT)
    y = np.full_like(t, 8.0)
    y[-1] = 8.2                          # outside ±0.08 N at the end: not settled
    assert math.isnan(step_response(t, y, 4.0, 8.0).settling_time)
    y[-1] = 8.07                         # inside the 2 % band (0.08 N)
    assert step_response(t, y, 4.0, 8.0).settling_time == 0.0


def test_detect_steps_ignores_small_changes():
    r = np.concatenate([np.full(5, 4.0), np.full(5, 8.0), np.linspace(8.0, 8.4, 5),
                        np.full(5, 5.0)])
    assert detect_steps(r) == [5, 15]
    assert detect_steps([4.0]) == []


def test_step_metrics_splits_a_staircase_into_segments():
    t = np.arange(0.0, 60.0, DT)
    r = np.where(t < 20.0, 4.0, np.where(t < 40.0, 8.0, 6.0))
    y = np.empty_like(t)
    y[t < 20.0] = 4.0
    seg = (t >= 20.0) & (t < 40.0)
    y[seg] = 8.0 - 4.0 * np.exp(-(t[seg] - 20.0) / 1.0)
    seg = t >= 40.0
    y[seg] = 6.0 + (y[~seg][-1] - 6.0) * np.exp(-(t[seg] - 40.0) / 2.0)
    steps = step_metrics(t, r, y)
    assert [(s.start, s.target) for s in steps] == [(4.0, 8.0), (8.0, 6.0)]
    assert steps[0].time == pytest.approx(20.0)
    assert steps[0].rise_time == pytest.approx(math.log(9.0), abs=2 * DT)
    assert steps[1].rise_time == pytest.approx(2.0 * math.log(9.0), abs=2 * DT)


def test_tracking_metrics_numbers():
    t = np.arange(0.0, 10.0, 0.5)                 # 20 samples
    r = np.full_like(t, 5.0)
    y = np.where(np.arange(len(t)) % 2 == 0, 4.0, 6.0)   # error ±1 N alternating
    current = np.linspace(0.0, 0.3, len(t))
    m = tracking_metrics(t, r, y, current)
    assert m.rms_error == pytest.approx(1.0)
    assert m.max_error == pytest.approx(1.0)
    assert m.mean_error == pytest.approx(0.0)
    assert m.iae == pytest.approx(9.5)            # |e| = 1 N over 9.5 s
    assert m.peak_current == pytest.approx(0.3)
    late = tracking_metrics(t, r, y + 0.5, current, start_time=5.0)
    assert late.samples == 10
    assert late.mean_error == pytest.approx(-0.5)
    assert late.max_error == pytest.approx(1.5)


@pytest.mark.parametrize('call', [
    lambda: tracking_metrics([0, 1], [1, 1], [1], [0, 0]),
    lambda: tracking_metrics([0, 0], [1, 1], [1, 1], [0, 0]),
    lambda: tracking_metrics([0, 1], [1, 1], [1, 1], [0, 0], start_time=5.0),
    lambda: step_response([0, 1], [1, 1], 2.0, 2.0),
])
def test_bad_input_is_refused(call):
    with pytest.raises(ValueError):
        call()


def test_a_small_reference_change_ends_the_segment_without_being_scored():
    t = np.arange(0.0, 30.0, DT)
    r = np.where(t < 10.0, 4.0, np.where(t < 20.0, 8.0, 8.1))   # 0.1 N: not a step
    y = np.where(t < 10.0, 4.0, np.where(t < 20.0, 8.0, 8.1))
    y[(t >= 20.0) & (t < 22.0)] = 8.0
    steps = step_metrics(t, r, y)
    assert len(steps) == 1
    # scored against 8 N only until the reference moved on: settled at once
    assert steps[0].settling_time == 0.0


def test_min_band_is_a_floor_under_the_settling_band():
    t = np.arange(0.0, 10.0, DT)
    y = np.full_like(t, 4.52)            # 0.02 N (one 2 g quantum) off a 0.5 N step
    assert not step_response(t, y, 4.0, 4.5).settled          # band ±0.01 N
    assert step_response(t, y, 4.0, 4.5, min_band=0.05).settling_time == 0.0
    y[-1] = 4.44                          # outside a ±0.05 N floor too
    assert not step_response(t, y, 4.0, 4.5, min_band=0.05).settled
