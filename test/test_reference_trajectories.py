"""The waveforms of sma_control.trajectories, checked against hand-computed values."""
import math

import numpy as np
import pytest

from sma_control.trajectories import (PERIODIC, RIG_FORCE_RANGE, WAVEFORMS, Waveform,
                                      paper_trajectories, validate_waveform)


def test_constant_is_offset_at_every_time():
    w = Waveform('constant', offset=6.5, amplitude=3.0)
    assert w.sample([0.0, 1.0, 1e4]).tolist() == [6.5, 6.5, 6.5]


def test_step_jumps_at_period():
    w = Waveform('step', offset=4.0, amplitude=4.0, period=2.0)
    assert w.value(1.999) == 4.0
    assert w.value(2.0) == 8.0
    assert w.value(100.0) == 8.0


def test_steps_walk_through_levels_then_hold_the_last():
    w = Waveform('steps', levels=(5.0, 8.0, 4.0), period=10.0)
    assert w.sample([0.0, 9.99, 10.0, 25.0, 30.0, 500.0]).tolist() == [5, 5, 8, 4, 4, 4]


def test_sine_values():
    w = Waveform('sine', offset=7.0, amplitude=2.0, frequency=0.05)
    assert w.value(0.0) == pytest.approx(7.0)
    assert w.value(5.0) == pytest.approx(9.0)      # quarter period of 20 s
    assert w.value(15.0) == pytest.approx(5.0)
    assert w.value(20.0) == pytest.approx(7.0, abs=1e-12)


def test_triangle_is_piecewise_linear_and_rises_through_offset():
    w = Waveform('triangle', offset=7.0, amplitude=2.0, frequency=0.1)
    assert w.sample([0.0, 1.25, 2.5, 5.0, 7.5, 10.0]) == pytest.approx(
        [7.0, 8.0, 9.0, 7.0, 5.0, 7.0])
    # constant slope 4·A·f = 0.8 N/s on the rising part
    assert (w.value(1.0) - w.value(0.5)) / 0.5 == pytest.approx(0.8)


def test_square_half_periods():
    w = Waveform('square', offset=7.0, amplitude=1.5, frequency=0.25)
    assert w.sample([0.0, 1.9, 2.0, 3.9, 4.0]).tolist() == [8.5, 8.5, 5.5, 5.5, 8.5]


def test_random_steps_are_held_seeded_and_within_range():
    w = Waveform('random_steps', offset=7.0, amplitude=3.0, period=5.0, seed=11)
    levels = w.sample(np.arange(0.0, 500.0, 5.0))
    assert np.all((levels >= 4.0) & (levels <= 10.0))
    assert levels.std() > 1.0                  # uniform on ±3 N: std ≈ 1.73
    assert w.value(12.0) == w.value(10.0) == w.value(14.99)
    assert w.value(15.0) != w.value(14.99)
    # evaluation order does not matter, a seed fixes the trace, another seed changes it
    assert w.sample([60.0, 0.0]).tolist() == [levels[12], levels[0]]
    assert Waveform('random_steps', offset=7.0, amplitude=3.0, period=5.0,
                    seed=12).value(0.0) != levels[0]


def test_duration_holds_the_final_value():
    w = Waveform('sine', offset=7.0, amplitude=2.0, frequency=0.05, duration=5.0)
    assert w.value(5.0) == pytest.approx(9.0)
    assert w.value(12.0) == pytest.approx(9.0)


def test_negative_time_counts_as_start():
    w = Waveform('step', offset=4.0, amplitude=1.0, period=1.0)
    assert w.value(-3.0) == 4.0


@pytest.mark.parametrize('kind,expect', [
    ('constant', (6.0, 6.0)), ('step', (3.0, 6.0)), ('sine', (4.0, 8.0)),
    ('triangle', (4.0, 8.0)), ('square', (4.0, 8.0)), ('random_steps', (4.0, 8.0))])
def test_bounds(kind, expect):
    w = Waveform(kind, offset=6.0, amplitude=-3.0 if kind == 'step' else 2.0)
    if kind == 'constant':
        w = Waveform(kind, offset=6.0)
    assert w.bounds() == expect


@pytest.mark.parametrize('changes,fragment', [
    ({'kind': 'ramp'}, 'waveform must be one of'),
    ({'kind': 'sine', 'frequency': 0.0}, 'frequency must be > 0'),
    ({'kind': 'step', 'period': -1.0}, 'period must be > 0'),
    ({'kind': 'random_steps', 'period': 0.0}, 'period must be > 0'),
    ({'duration': -2.0}, 'duration must be >= 0'),
    ({'seed': -1}, 'seed must be >= 0'),
    ({'offset': math.nan}, 'offset must be a finite'),
    ({'kind': 'steps'}, 'non-empty levels'),
    ({'kind': 'steps', 'levels': (1.0, math.inf)}, 'levels must be finite'),
])
def test_invalid_waveforms_are_explained(changes, fragment):
    fields = dict(kind='constant', offset=5.0)
    fields.update(changes)
    reason = validate_waveform(Waveform(**fields))
    assert reason is not None and fragment in reason


def test_every_named_waveform_validates_with_sensible_values():
    for kind in WAVEFORMS:
        w = Waveform(kind, offset=6.0, amplitude=1.0, levels=(5.0, 6.0))
        assert validate_waveform(w) is None, kind
        assert math.isfinite(w.value(3.3))
    assert set(PERIODIC) <= set(WAVEFORMS)


@pytest.mark.parametrize('quick', [False, True])
def test_paper_set_has_the_figures_shapes_inside_the_rig_range(quick):
    trajectories = paper_trajectories(quick)
    assert list(trajectories) == ['steps', 'random_steps', 'sine_0.05Hz', 'sine_0.1Hz',
                                  'triangle']
    assert trajectories['sine_0.05Hz'].waveform.frequency == 0.05
    assert trajectories['sine_0.1Hz'].waveform.frequency == 0.1
    assert trajectories['triangle'].waveform.kind == 'triangle'
    for trajectory in trajectories.values():
        w = trajectory.waveform
        assert validate_waveform(w) is None
        lo, hi = w.bounds()
        assert RIG_FORCE_RANGE[0] < lo and hi < RIG_FORCE_RANGE[1], trajectory.name
        assert 0.0 < trajectory.warmup < trajectory.duration
        if w.kind in PERIODIC:   # at least one full period is scored
            assert trajectory.duration - trajectory.warmup >= 1.0 / w.frequency
        else:                    # at least two steps after the first level
            assert trajectory.duration >= 3 * w.period
    full, quick_set = paper_trajectories(False), paper_trajectories(True)
    assert sum(t.duration for t in quick_set.values()) < sum(
        t.duration for t in full.values())
