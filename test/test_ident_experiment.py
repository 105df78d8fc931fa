"""
excite's sequencing, driven directly: a plant written here answers each command.

The plant follows the project's timing convention (force sample k + 1 is the
first to see command k), a first-order lag towards a force that moves only
between 0.1 and 0.3 A, with a little seeded noise, so a staircase finds a
band and a settling time that a wrong pairing or a wrong count would change.
"""
import math

import numpy as np
import pytest

from sma_control.ident.auto_design import AutoOptions, design_from_findings
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.experiment import (DesignError, Experiment, ExperimentPlan,
                                          FINISH_WAIT)
from sma_control.ident.staircase import analyse_staircase, StaircaseDesign

PERIOD_NS = 50_000_000
STAIRS = StaircaseDesign(max_current=0.4, steps=4, hold=2.0, sample_rate=20.0)   # 360
AUTO = ExperimentPlan(design='auto', prs=PrsDesign(samples=300, seed=3), staircase=STAIRS,
                      auto=AutoOptions(band_levels=3, holds=(1.0, 2.0)), max_current=0.4)


class LagPlant:
    """force -> 2 + 50 * clip(u - 0.1, 0, 0.2) N with a 0.25 s lag, sampled at 20 Hz."""

    def __init__(self, gain: float = 50.0, seed: int = 0) -> None:
        self.gain = gain
        self.force = 2.0
        self.k = 0
        self.rng = np.random.default_rng(seed)

    def sample(self, applied: float) -> tuple:
        """Return (stamp [ns], force [N]) of the next sample after ``applied`` [A] acted."""
        target = 2.0 + self.gain * min(max(applied - 0.1, 0.0), 0.2)
        self.force += (1.0 - math.exp(-0.05 / 0.25)) * (target - self.force)
        self.k += 1
        return self.k * PERIOD_NS, self.force + 0.002 * self.rng.standard_normal()


def run_paced(plan: ExperimentPlan, plant: LagPlant, stop_after: int = 10 ** 9):
    """Event mode: one command per force sample until complete; return the forces seen."""
    exp = Experiment(plan)
    stamp, force, applied = 0, plant.force, 0.0
    sent, forces, logs = [], [], []
    while not exp.complete and len(sent) < stop_after:
        exp.on_force(stamp, force)
        forces.append(force)
        step = exp.next_command()
        logs.extend(step.log)
        sent.append(step.command)
        applied = step.command
        stamp, force = plant.sample(applied)
    return exp, sent, forces, logs


def test_prs_sends_its_sequence_then_is_complete():
    plan = ExperimentPlan(prs=PrsDesign(samples=120, seed=7))
    exp, sent, forces, logs = run_paced(plan, LagPlant())
    assert sent == pytest.approx(list(PrsDesign(samples=120, seed=7).sequence()))
    assert (exp.sent, exp.forces, exp.planned, exp.parts(), logs) == (120, 120, 120, '', [])
    assert exp.next_command().command is None          # nothing after the last command
    assert exp.record.levels == PrsDesign().levels and exp.record.main_start_ns is None
    assert exp.phase == 'main' and not exp.designing


def test_auto_runs_the_staircase_then_the_prs_designed_from_its_answers():
    exp, sent, forces, logs = run_paced(AUTO, LagPlant())
    stairs = STAIRS.sequence()
    assert len(stairs) == 360 and sent[:360] == pytest.approx(list(stairs))
    # the design saw force k + 1 as the answer to stair command k
    findings = analyse_staircase(stairs, forces[1:361], 20.0)
    assert exp.record.findings == findings.as_dict()
    assert exp.record.findings['band'] == pytest.approx([0.1, 0.3])
    assert 0.15 < exp.record.findings['settling_time'] < 0.4          # tau = 0.25 s
    main = design_from_findings(findings, 0.4, 300, 20.0, 3, AutoOptions(3, (1.0, 2.0)))
    assert sent[360:] == pytest.approx(list(main.sequence())) and len(sent) == 660
    assert exp.record.levels == main.levels == (0.0, 0.1, 0.2, 0.3)
    assert exp.record.main_start_ns == 360 * PERIOD_NS    # the sample main[0] answers
    assert (exp.record.staircase_samples, exp.record.samples) == (360, 300)
    assert exp.parts() == ' (360 staircase + 300 main)' and exp.planned == 660
    assert any(line.startswith('force moves in 0.100-0.300 A') for line in logs), logs
    assert any(line.startswith('main sequence: levels [0.0, 0.1, 0.2, 0.3] A') for line in logs)
    assert exp.record.error == ''


def test_auto_phase_and_design_happen_at_the_step_after_the_last_stair():
    exp = Experiment(AUTO)
    plant = LagPlant()
    stamp, force = 0, 2.0
    for k in range(360):
        assert exp.phase == 'staircase' and exp.designing
        exp.on_force(stamp, force)
        step = exp.next_command()
        assert step.log == ()
        stamp, force = plant.sample(step.command)
    assert exp.designing and not exp.complete and len(exp.commands) == 360
    exp.on_force(stamp, force)
    step = exp.next_command()
    assert step.log and not exp.designing and exp.phase == 'main'
    assert step.command == exp.commands[360] and len(exp.commands) == 660


def test_a_flat_staircase_stops_with_the_reason_in_the_record():
    exp = Experiment(AUTO)
    for k in range(360):
        exp.on_force(k * PERIOD_NS, 2.0)
        exp.next_command()
    exp.on_force(360 * PERIOD_NS, 2.0)
    with pytest.raises(DesignError, match='did not move'):
        exp.next_command()
    assert 'did not move' in exp.record.error and exp.record.main_start_ns is None
    assert exp.sent == 360 and exp.parts() == ' (360 staircase + 0 main)'


def test_interrupted_during_the_staircase_says_so_and_not_after():
    exp, *_ = run_paced(AUTO, LagPlant(), stop_after=50)
    exp.interrupt()
    assert exp.record.error == 'interrupted during the staircase'
    exp, *_ = run_paced(AUTO, LagPlant(), stop_after=400)
    exp.interrupt()
    assert exp.record.error == '' and exp.record.main_start_ns is not None


def test_timer_pairing_takes_the_newest_force_when_the_next_command_is_due():
    # two force samples per tick: the newest one stands for the previous command
    plan = ExperimentPlan(design='auto', prs=PrsDesign(samples=40), staircase=STAIRS,
                          paced_by_force=False)
    exp = Experiment(plan)
    plant, applied, seen = LagPlant(), 0.0, []
    while not exp.complete:
        for _ in range(2):
            stamp, force = plant.sample(applied)
            exp.on_force(stamp, force)
        seen.append(force)
        applied = exp.next_command().command
    assert exp.record.findings == analyse_staircase(STAIRS.sequence(), seen[1:361],
                                                    20.0).as_dict()
    assert exp.forces == 2 * 400 and exp.measured_rate() is None   # no rate from a timer


def test_counts_and_the_wait_for_the_last_answer():
    exp = Experiment(ExperimentPlan(prs=PrsDesign(samples=3)))
    for k in range(3):
        assert not exp.last_answer_overdue(100.0)
        exp.on_force(k * PERIOD_NS, 0.0)
        exp.on_current()
        exp.next_command()
    assert exp.complete and (exp.forces, exp.currents, exp.sent) == (3, 3, 3)
    assert not exp.last_answer_overdue(200.0)                     # the wait starts now
    assert not exp.last_answer_overdue(200.0 + FINISH_WAIT - 0.01)
    assert exp.last_answer_overdue(200.0 + FINISH_WAIT)


def test_a_plant_at_another_rate_is_noted_in_the_findings():
    plan = ExperimentPlan(design='auto', prs=PrsDesign(samples=40, sample_rate=10.0),
                          staircase=StaircaseDesign(0.4, 4, 8.0, 10.0))   # plant: 20 Hz
    exp, sent, forces, logs = run_paced(plan, LagPlant())
    assert exp.measured_rate() == pytest.approx(20.0)
    assert any('the force samples came at 20 Hz, not sample_rate = 10 Hz' in n
               for n in exp.record.findings['notes'])
    assert any('set sample_rate:=20' in line for line in logs)


@pytest.mark.parametrize('plan, message', [
    (ExperimentPlan(design='magic'), "design must be 'prs' or 'auto'"),
    (ExperimentPlan(prs=PrsDesign(levels=(0.0, 0.5))), 'levels [0.5] outside [0, max_current'),
    (ExperimentPlan(prs=PrsDesign(levels=(0.1, 0.1))), 'at least two different currents'),
    (ExperimentPlan(prs=PrsDesign(hold_min=6.0)), 'hold_min 6 s exceeds hold_max 5 s'),
    (ExperimentPlan(prs=PrsDesign(hold_min=0.01)), 'at least one sample period'),
    (ExperimentPlan(design='auto', staircase=StaircaseDesign(hold=0.2)), 'at least 10'),
    (ExperimentPlan(design='auto', auto=AutoOptions(holds=(3.0, 1.0))), 'auto_holds'),
])
def test_an_invalid_plan_is_refused_with_the_reason(plan, message):
    assert message in plan.validate()
    with pytest.raises(ValueError, match='.'):
        Experiment(plan)


def test_auto_ignores_levels_beyond_max_current():
    plan = ExperimentPlan(design='auto', prs=PrsDesign(levels=(0.0, 5.0)))
    assert plan.validate() is None
    assert 'a staircase of 10200 samples (0-0.4 A in 8 stairs of 30 s' in plan.describe()
