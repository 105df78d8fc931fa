"""
excite design:=auto's pure core: the staircase, its analysis, the design from it, the record.

The analysis runs on the two simulated wires (sma_hw.plant, measured with its
load cell's noise and quantisation) and is checked against the simulator's own
characterisation (steady branches, 63 % rise times, computed independently in
sma_hw.plant.characterize), and on synthetic wires whose band and time
constant are known exactly.
"""
import math

import numpy as np
import pytest

from sma_control.ident.align import align
from sma_control.ident.auto_design import (AutoOptions, describe_design,
                                           design_from_findings)
from sma_control.ident.bag_io import read_bag
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.excite_record import (ExciteRecord, RecordError, main_part,
                                             main_start_index, read_record)
from sma_control.ident.staircase import (StaircaseDesign, StaircaseError, analyse_staircase,
                                         format_findings)
from sma_hw.plant import characterize
from sma_hw.plant.presets import preset

RATE = 20.0


def _simulated(name, hold=30.0):
    design = StaircaseDesign(hold=hold)
    current = design.sequence()
    # run_open_loop returns the force before each current acts: shift by one sample
    force = characterize.run_open_loop(preset(name), np.append(current, 0.0), seed=1)[1:]
    return current, force


@pytest.fixture(scope='module')
def paper():
    return analyse_staircase(*_simulated('paper_rig'), RATE)


@pytest.fixture(scope='module')
def flexinol():
    return analyse_staircase(*_simulated('flexinol_ht'), RATE)


def _first_order(current, tau, gain=25.0, dead_zone=0.2, noise=0.0, quantum=0.0, seed=0):
    """F = 3 N + gain * max(0, I - dead_zone), first-order lag tau [s], per the convention."""
    a = math.exp(-1.0 / (RATE * tau))
    target = 3.0 + gain * np.maximum(0.0, np.asarray(current) - dead_zone)
    force = np.empty(len(target))
    x = 3.0
    for k, u in enumerate(target):
        x = a * x + (1.0 - a) * u
        force[k] = x
    force += np.random.default_rng(seed).normal(0.0, noise, len(force)) if noise else 0.0
    return np.round(force / quantum) * quantum if quantum else force


# -- the staircase ---------------------------------------------------------------------
def test_staircase_goes_up_and_down_inside_max_current():
    d = StaircaseDesign(max_current=0.3, steps=3, hold=2.0)
    assert list(d.levels()) == pytest.approx([0, 0.1, 0.2, 0.3, 0.2, 0.1, 0])
    seq = d.sequence()
    assert len(seq) == d.samples == 7 * 40
    assert seq.max() == pytest.approx(0.3) and seq.min() == 0.0 and seq[-1] == 0.0


@pytest.mark.parametrize('kwargs, message', [
    (dict(max_current=0.0), 'max_current > 0'),
    (dict(steps=1), 'staircase_steps must be >= 2'),
    (dict(hold=0.2), 'needs at least 10'),
])
def test_unusable_staircase_refused(kwargs, message):
    d = StaircaseDesign(**kwargs)
    assert message in d.validate()
    with pytest.raises(StaircaseError, match=message):
        d.sequence()


# -- analysis on the simulated wires ------------------------------------------------------
def test_paper_rig_band_settling_and_branches_match_the_simulator(paper):
    heating, cooling = characterize.branch_sweep(preset('paper_rig'))    # 0.025 A apart
    assert heating[6] - heating[4] < 0.2 < heating[8] - heating[6]    # heating: from 0.15 A
    assert paper.band_heating == pytest.approx((0.15, 0.40))
    assert cooling[6] - cooling[4] > 0.3                               # cooling: from 0.1 A
    assert paper.band_cooling == pytest.approx((0.10, 0.40))
    assert paper.band == pytest.approx((0.10, 0.40))
    rise = characterize.rise_time(preset('paper_rig'), 0.3, 0.4)      # 2.2 s
    assert paper.settling_time == pytest.approx(rise, rel=0.15)
    assert paper.settling_time < paper.settling_time_95 < 4 * paper.settling_time
    assert paper.hysteresis < 0.6
    assert not paper.notes


def test_flexinol_band_is_the_top_of_the_range_and_it_is_slow(flexinol, paper):
    currents = tuple(s.current for s in flexinol.steps)
    heating, cooling = characterize.branch_sweep(preset('flexinol_ht'), sorted(set(currents)))
    up = {s.current: s.force for s in flexinol.steps if s.branch == 'heating'}
    down = {s.current: s.force for s in flexinol.steps if s.branch == 'cooling'}
    for i, h, c in zip(sorted(set(currents)), heating, cooling):
        assert up[i] == pytest.approx(h, abs=0.15), i    # settled forces = steady branches
        if i in down:
            assert down[i] == pytest.approx(c, abs=0.15), i
    assert flexinol.band_heating == pytest.approx((0.30, 0.40))
    assert flexinol.band_cooling == pytest.approx((0.25, 0.40))
    assert flexinol.band == pytest.approx((0.25, 0.40))
    assert 4.0 < flexinol.settling_time < 10.0
    assert flexinol.settling_time > 2 * paper.settling_time
    assert flexinol.settling_range[1] > 10.0                # the slow onset step at 0.35 A
    assert flexinol.hysteresis == pytest.approx(max(c - h for h, c in zip(heating, cooling)),
                                                abs=0.3)
    assert flexinol.hysteresis_at == pytest.approx(0.35)


def test_findings_print_and_serialise(flexinol):
    text = format_findings(flexinol)
    assert 'force moves in 0.250-0.400 A' in text and '63 % time' in text
    d = flexinol.as_dict()
    assert d['band'] == [0.25, 0.4] and len(d['steps']) == 17
    assert all(s['t63'] is None or s['t63'] > 0 for s in d['steps'])   # NaN -> None


def test_short_stairs_are_flagged_unsettled():
    f = analyse_staircase(*_simulated('flexinol_ht', hold=6.0), RATE)
    assert any('still moved' in n and 'raise staircase_hold' in n for n in f.notes)
    assert any(not s.settled for s in f.steps)


# -- analysis on synthetic wires -----------------------------------------------------
@pytest.mark.parametrize('noise, quantum', [(0.0, 0.0), (0.01, 0.0196), (0.1, 0.0196)])
def test_time_constant_and_dead_zone_recovered_through_noise(noise, quantum):
    current = StaircaseDesign(hold=20.0).sequence()
    force = _first_order(current, tau=3.0, noise=noise, quantum=quantum)
    f = analyse_staircase(current, force, RATE)
    assert f.settling_time == pytest.approx(3.0, rel=0.1)
    assert f.settling_time_95 == pytest.approx(3.0 * math.log(20.0), rel=0.15)
    assert f.band == pytest.approx((0.2, 0.4))
    assert f.hysteresis == pytest.approx(0.0, abs=0.1)
    assert f.noise == pytest.approx(noise, rel=0.3, abs=0.006)


def test_an_instant_noise_free_wire_moves_everywhere_within_a_sample():
    # no noise, no quantisation: the stair steps themselves must not pass for resolution
    current = StaircaseDesign(steps=4, hold=1.0).sequence()
    f = analyse_staircase(current, 10.0 * current, RATE)
    assert f.band == (0.0, 0.4) and f.noise == pytest.approx(0.0, abs=1e-12)
    assert 0.0 < f.settling_time <= 1.0 / RATE


def test_flat_response_is_refused_with_the_reason():
    current = StaircaseDesign(hold=5.0).sequence()
    force = 2.9 + np.random.default_rng(0).normal(0.0, 0.005, len(current))
    with pytest.raises(StaircaseError, match='the force did not move during the staircase'):
        analyse_staircase(current, force, RATE)
    quantised = np.full(len(current), 2.8930)
    with pytest.raises(StaircaseError, match='did not move'):
        analyse_staircase(current, quantised, RATE)


def test_a_few_nan_forces_are_bridged_many_are_refused():
    current = StaircaseDesign(hold=20.0).sequence()
    force = _first_order(current, tau=3.0)
    force[[0, 500, 501, 2000]] = np.nan
    assert analyse_staircase(current, force, RATE).settling_time == pytest.approx(3.0, rel=0.1)
    force[::5] = np.nan
    with pytest.raises(StaircaseError, match='NaN/inf'):
        analyse_staircase(current, force, RATE)


@pytest.mark.parametrize('current, message', [
    (np.repeat([0.0, 0.2, 0.1, 0.3, 0.0], 40), 'not a staircase'),
    (np.repeat([0.0, 0.4], 40), 'at least 3 stairs'),
    (np.repeat([0.0, 0.2, 0.4, 0.2], 5), 'only 5 samples'),
])
def test_not_a_staircase_refused(current, message):
    with pytest.raises(StaircaseError, match=message):
        analyse_staircase(current, _first_order(current, 1.0), RATE)


def test_mismatched_lengths_refused():
    with pytest.raises(StaircaseError, match='equal length'):
        analyse_staircase(np.zeros(50), np.zeros(49), RATE)


# -- the design --------------------------------------------------------------------------
def test_design_levels_in_the_band_plus_zero_holds_in_settling_times(flexinol):
    d = design_from_findings(flexinol, 0.4, 4047, RATE, seed=3)
    assert d.levels == pytest.approx((0.0, 0.25, 0.2875, 0.325, 0.3625, 0.4))
    assert d.hold_min == pytest.approx(flexinol.settling_time, abs=0.01)
    assert d.hold_max == pytest.approx(3 * flexinol.settling_time, abs=0.01)
    seq = d.sequence()
    assert len(seq) == 4047 and seq.max() <= 0.4 and seq.min() == 0.0
    # most of the experiment where the force moves, unlike the default spread
    assert np.mean(seq >= flexinol.band[0]) > 0.7
    assert np.mean(PrsDesign().sequence() >= flexinol.band[0]) < 0.5


def test_design_respects_a_lower_max_current_and_options(paper):
    d = design_from_findings(paper, 0.3, 500, RATE, options=AutoOptions(3, (2.0, 4.0)))
    assert max(d.levels) == 0.3 and d.levels[0] == 0.0 and len(d.levels) == 4
    assert d.hold_min == pytest.approx(2 * paper.settling_time, abs=0.01)
    assert d.sequence().max() <= 0.3
    with pytest.raises(ValueError, match='band_levels'):
        design_from_findings(paper, 0.4, 500, RATE, options=AutoOptions(1))
    with pytest.raises(ValueError, match='auto_holds'):
        design_from_findings(paper, 0.4, 500, RATE, options=AutoOptions(5, (3.0, 1.0)))


def test_describe_design_says_when_the_main_sequence_is_short(flexinol, paper):
    short = describe_design(design_from_findings(flexinol, 0.4, 4047, RATE))
    assert 'about 17 holds' in short and 'samples:=' in short
    ok = describe_design(design_from_findings(paper, 0.4, 4047, RATE))
    assert 'note' not in ok


# -- the record in the bag ------------------------------------------------------------------
def _record(**kw):
    base = dict(design='auto', samples=200, staircase_samples=100,
                main_start_ns=1_700_000_000_000_000_000 + 100 * 50_000_000, sample_rate=20.0,
                levels=(0.0, 0.3, 0.4), hold_min=5.0, hold_max=15.0, seed=2,
                staircase={'steps': 2, 'hold': 1.0, 'max_current': 0.4},
                findings={'band': [0.25, 0.4], 'settling_time': 5.0})
    base.update(kw)
    return ExciteRecord(**base)


def test_record_round_trip_through_a_bag(tmp_path):
    from bag_factory import write_project_bag

    record = _record()
    data = record.custom_data()
    assert data['excite.design'] == 'auto' and data['excite.staircase_samples'] == '100'
    bag = write_project_bag(tmp_path / 'bag', n=300, custom_data=data)
    assert read_record(str(bag)) == record
    assert read_record(str(next(bag.glob('*.mcap')))) == record   # the storage file too
    assert read_record(str(write_project_bag(tmp_path / 'plain', n=50))) is None


def test_main_part_starts_at_the_recorded_stamp(tmp_path):
    from bag_factory import write_project_bag

    bag = write_project_bag(tmp_path / 'bag', n=300, custom_data=_record().custom_data())
    series = read_bag(str(bag))
    aligned = align(series.force.stamp_ns, series.force.value, series.current.log_ns,
                    series.current.value)
    record = read_record(str(bag))
    assert main_start_index(aligned, record) == 100
    main = main_part(aligned, record)
    assert len(main.t) == 200 and main.t[0] == 0.0
    assert main.start_ns == record.main_start_ns
    assert np.array_equal(main.force, aligned.force[100:])
    assert 'staircase samples' in main.notes[-1]
    assert main_part(aligned, None) is aligned
    assert main_part(aligned, _record(design='prs', staircase_samples=0)) is aligned
    with pytest.raises(RecordError, match='no main part.*interrupted'):
        main_part(aligned, _record(main_start_ns=None, error='interrupted during the staircase'))
    with pytest.raises(RecordError, match='not a force sample'):
        main_start_index(aligned, _record(main_start_ns=record.main_start_ns + 10 ** 12))


def test_malformed_record_refused():
    with pytest.raises(RecordError, match='not JSON'):
        ExciteRecord.from_custom_data({'excite.samples': 'many'})
    with pytest.raises(RecordError, match='expected one of'):
        ExciteRecord.from_custom_data({'excite.design': 'magic'})
