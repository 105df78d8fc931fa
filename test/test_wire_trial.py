"""
Wires the package was never tuned on: recorded, identified and controlled in one process.

``sma_loop.wire_trial`` draws plausible hysteretic wires and runs what a user
runs (excite design:=auto, identify model:=auto with a validation
recording, each identified controller); these tests hold the package to
what it must do on any such wire, whatever the presets say: identify a model
that predicts a second recording, never command more than the rated
current, and with the hysteresis law settle every step with little
overshoot.  The figures over eight wires: bench/bench_unseen_wires.py.
"""
import math

import numpy as np
import pytest

from sma_hw.plant.presets import preset
from sma_hw.safety import SafetyConfig
from sma_loop import wire_trial
from sma_loop.wire_trial import (MAX_CURRENT, MAX_TOP, MIN_SPAN, random_wire, record,
                                 run_trial, TrialError, TrialWire, wire_trajectories)

#: wires drawn for the tests (physics, seed): a load cell's (1.15e5 N/m, rated 0.4 A; wire_7's
#: linear fit has b1 < 0: the controller refuses it) and a compliant fixture's of the sublayer
#: family (4.61e4 N/m, rated 0.42 A)
WIRES = (('cosine', 7), ('sublayer', 1))


@pytest.fixture(scope='module', params=WIRES, ids=lambda w: f'{w[0]}_{w[1]}')
def trial(request):
    physics, seed = request.param
    return run_trial(random_wire(seed, physics))


def test_wires_are_drawn_reproducibly_inside_their_bounds():
    stiffness = []
    for physics in ('cosine', 'sublayer'):
        for seed in range(1, 8):
            wire = random_wire(seed, physics)
            assert wire == random_wire(seed, physics) and wire.physics == physics
            low, high = wire_trial.force_span(wire.params, physics)
            assert high - low >= MIN_SPAN and high <= MAX_TOP
            assert wire_trial.answers(wire)
            stiffness.append(wire.overrides['series_stiffness'])
    assert random_wire(1).overrides != random_wire(2).overrides
    # soft load paths (bias springs, compliant fixtures) and stiff load cells both
    low, high = wire_trial.STIFFNESS_RANGE
    assert all(low <= k <= high for k in stiffness)
    assert min(stiffness) < 5e3 and max(stiffness) > 1e5
    with pytest.raises(ValueError, match="unknown physics 'brinson'; choose one of: cosine"):
        random_wire(1, 'brinson')
    # the draw before soft load paths, for the figures measured on it
    assert random_wire(2, load_path='load_cell').overrides['series_stiffness'] == 135441.0557


def test_every_drawn_wire_is_rated_so_that_the_rigs_heating_watch_sees_it_answer():
    # the watch's premise (docs/safety.md): a cold healthy wire held at the threshold,
    # heating_fraction of the rating, pulls heating_min_rise within heating_timeout / 1.5
    safety = SafetyConfig()
    bound = safety.heating_timeout / wire_trial.RISE_MARGIN
    for physics in ('cosine', 'sublayer'):
        for seed in range(1, 9):
            wire = random_wire(seed, physics)
            assert MAX_CURRENT <= wire.max_current <= wire_trial.RATING_MAX
            assert wire.safety.max_current == wire.max_current
            rise = wire_trial.rise_time(wire.params, physics,
                                        safety.heating_fraction * wire.max_current, bound,
                                        safety.heating_min_rise)
            assert rise <= bound, (wire.name, wire.max_current, rise)
    # the datasheet wire keeps the datasheet's rating (12.7 s of 13.3 s at 0.36 A) ...
    assert wire_trial.wire_rating(preset('flexinol_ht')) == MAX_CURRENT
    assert wire_trial.wire_rating(preset('sublayer_ht'), 'sublayer') == MAX_CURRENT
    # ... and the load-cell draw stays the earlier one, all at the datasheet's rating
    for seed in range(1, 9):
        wire = random_wire(seed, load_path='load_cell')
        assert 'max_current' not in wire.overrides and wire.max_current == MAX_CURRENT


def test_excite_runs_on_a_soft_wire_that_0_4_a_barely_heats_at_its_rating():
    wire = random_wire(2)
    assert wire.overrides['series_stiffness'] < 2e3 and wire_trial.answers(wire)
    assert wire.max_current == pytest.approx(0.42)
    rec = record(wire, seed=0)
    force, current = rec.main_part()
    assert len(force) > 1000 and force.max() - force.min() > 3.0
    assert rec.current.max() == pytest.approx(0.42)
    # the same wire rated 0.4 A: 0.36 A leaves it below A_s under its preload (the force
    # never moves, as on a slack wire), and the rig's watch stops excite at a PRS level there
    at_datasheet = TrialWire(wire.name, {k: v for k, v in wire.overrides.items()
                                         if k != 'max_current'}, wire.seed, wire.physics)
    assert at_datasheet.max_current == MAX_CURRENT
    with pytest.raises(TrialError, match=r'heating without effect: 0\.36 A for 20\.0 s'):
        record(at_datasheet, seed=0)


def test_excite_runs_on_the_bias_spring_preset():
    # the shipped soft preset is one the walk-through can record (its band ends below the
    # heating watch's threshold; at h 70 it did not)
    rec = record(TrialWire.of_preset('bias_spring'), seed=0)
    force, current = rec.main_part()
    assert len(force) > 1000 and force.max() - force.min() > 1.0


def test_the_recording_is_a_staircase_then_the_main_sequence_within_the_rating():
    rec = record(random_wire(7), seed=0)
    assert rec.staircase_samples > 0
    force, current = rec.main_part()
    assert len(force) == len(rec.force) - rec.staircase_samples > 1000
    assert np.all((rec.current >= 0.0) & (rec.current <= MAX_CURRENT))
    assert np.all(np.isfinite(rec.force))
    # the staircase climbs to the rated current and back down
    stairs = rec.current[:rec.staircase_samples]
    assert stairs.max() == pytest.approx(MAX_CURRENT) and stairs[-1] == 0.0


def test_references_stay_inside_the_wires_range():
    for name, t in wire_trajectories(3.0, 9.0).items():
        values = [t.waveform.value(x) for x in np.arange(0.0, t.duration, 0.05)]
        assert 3.0 + 0.2 * 6.0 - 1e-9 <= min(values) and max(values) <= 3.0 + 0.8 * 6.0 + 1e-9


def test_auto_writes_the_hysteresis_model_and_it_predicts_a_second_recording(trial):
    comp = trial.comparison
    assert comp.chosen == 'hysteresis'
    assert comp.written.validation_rt2 >= 0.98
    # the one-state models cannot describe these wires: that is why the kind exists
    assert all(not comp.results[k].validation_rt2 > 0.5 for k in ('tvp', 'linear'))


def test_no_run_commands_more_than_the_rated_current_or_faults(trial):
    assert trial.peak_current <= trial.wire.max_current
    assert trial.control_faults == 0
    assert not [why for why in trial.failures.values() if not why.startswith('refused')]


def test_an_unusable_identified_model_is_refused_with_its_reason_not_run(trial):
    for (kind, _), why in trial.failures.items():
        assert kind == 'linear' and 'b1 must be > 0' in why
    if trial.wire.name == 'wire_7':
        assert ('linear', 'steps') in trial.failures


def test_the_hysteresis_law_settles_every_step_with_little_overshoot(trial):
    for name in ('steps', 'random_steps'):
        s = trial.scores[('hysteresis', name)]
        done, total = (int(x) for x in s.settled.split('/'))
        assert done == total >= 2, (name, s)
        assert s.overshoot <= 5.0, (name, s)
        assert math.isfinite(s.rms_error)
