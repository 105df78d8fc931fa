"""
The sequence of ``excite``'s experiment, fed one force sample at a time.

``excite`` only translates: it hands every recorded force sample to an
:class:`Experiment` and sends the command it answers.  What the experiment
decides is here, pure and tested directly:

* ``design:=prs``: the PRS (:class:`PrsDesign`), ``samples`` commands;
* ``design:=auto``: the staircase (:class:`StaircaseDesign`) first; when its
  last command has been answered, :func:`analyse_staircase` finds where the
  force moves and how fast it settles from the force that answered every
  stair command, :func:`design_from_findings` designs the main PRS from that,
  and its commands follow;
* when every command has been sent the experiment is complete; the record
  (:class:`ExciteRecord`) says what ran, for the bag's ``custom_data``.

Pairing (the project's timing convention): force sample k + 1 answers
command k.  Paced by the force (excite's event mode) the sample that
arrives is the one that answers the last command; on a timer the newest
sample received when the next command is due stands for it.  Either way
:meth:`Experiment.next_command` takes the newest sample as the answer to
the previous command.
"""
from dataclasses import dataclass, replace
import math
from typing import List, Optional, Tuple

from sma_control.ident.auto_design import AutoOptions, describe_design, design_from_findings
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.excite_record import DESIGNS, ExciteRecord
from sma_control.ident.staircase import (StaircaseDesign, StaircaseError, analyse_staircase,
                                         format_findings)

#: wall time after the last command to wait for its answer before the run is complete [s]
FINISH_WAIT = 1.0
#: a measured sample rate this far (as a fraction) from sample_rate is worth a note
RATE_MISMATCH = 0.2

__all__ = ['DesignError', 'Experiment', 'ExperimentPlan', 'FINISH_WAIT', 'Step']


class DesignError(ValueError):
    """design:=auto found nothing to design the main part from; the message says why."""


@dataclass(frozen=True)
class ExperimentPlan:
    """What to run: the design and its parts, as excite's parameters say."""

    design: str = 'prs'                                   # 'prs' | 'auto'
    prs: PrsDesign = PrsDesign()        # prs: the experiment; auto: samples, seed of the main
    staircase: StaircaseDesign = StaircaseDesign()        # auto: the probe
    auto: AutoOptions = AutoOptions()                     # auto: findings -> main PRS
    max_current: float = 0.4                              # A: no level above it
    paced_by_force: bool = True       # one command per force sample (event mode): the
    #                                   stamps measure the plant's sample rate

    def validate(self) -> Optional[str]:
        """Return why this experiment cannot run (or would exceed max_current), or None."""
        if self.design not in DESIGNS:
            return f"design must be 'prs' or 'auto', got {self.design!r}"
        if self.design == 'auto':   # levels and holds come from the staircase
            return self.staircase.validate() or self.auto.validate()
        levels = self.prs.levels
        if len(set(levels)) < 2:
            return f'levels needs at least two different currents, got {list(levels)}'
        bad = [x for x in levels if not 0.0 <= x <= self.max_current]
        if bad:
            return (f'levels {bad} outside [0, max_current = {self.max_current:g}] A: the wire '
                    f'must never be driven above its rated current')
        if self.prs.hold_min > self.prs.hold_max:
            return f'hold_min {self.prs.hold_min:g} s exceeds hold_max {self.prs.hold_max:g} s'
        if round(self.prs.hold_min * self.prs.sample_rate) < 1:
            return 'hold_min must be at least one sample period'
        return None

    def describe(self) -> str:
        """Return the experiment in words, for the line excite prints at start."""
        if self.design == 'auto':
            s = self.staircase
            return (f'design auto: a staircase of {s.samples} samples (0-{s.max_current:g} A '
                    f'in {s.steps} stairs of {s.hold:g} s, up and down), then '
                    f'{self.prs.samples} samples designed from it')
        return f'{self.prs.samples} samples, levels {list(self.prs.levels)} A'


@dataclass(frozen=True)
class Step:
    """What to do now: send ``command`` [A] (None: the experiment is complete)."""

    command: Optional[float]
    log: Tuple[str, ...] = ()        # lines to print (design:=auto: findings and main design)


class Experiment:
    """One run of a plan: the commands so far, the samples counted, the record."""

    def __init__(self, plan: ExperimentPlan) -> None:
        """Lay out the commands known at start; raise ValueError on an invalid plan."""
        reason = plan.validate()
        if reason:
            raise ValueError(reason)
        self.plan = plan
        self.commands: List[float] = []   # in order; design:=auto appends the main part
        self.sent = 0                     # commands handed out
        self.forces = 0                   # force samples recorded
        self.currents = 0                 # current samples recorded
        self.record = ExciteRecord(design=plan.design, samples=plan.prs.samples,
                                   sample_rate=plan.prs.sample_rate, seed=plan.prs.seed)
        self._probe: List[float] = []     # design:=auto: the answer to each stair command
        self._latest_force = math.nan
        self._first_stamp_ns: Optional[int] = None
        self._latest_stamp_ns: Optional[int] = None
        self._complete_since: Optional[float] = None
        self._designing = plan.design == 'auto'   # the main part is still to be designed
        if self._designing:
            s = plan.staircase
            self.commands = s.sequence().tolist()
            self.record = replace(self.record, staircase_samples=s.samples,
                                  staircase={'steps': s.steps, 'hold': s.hold,
                                             'max_current': s.max_current})
        else:
            self._append_main(plan.prs)

    # -- what it is doing ---------------------------------------------------------------
    @property
    def phase(self) -> str:
        """Return 'staircase' while stair commands remain, else 'main'."""
        return 'staircase' if self.sent < self.record.staircase_samples else 'main'

    @property
    def designing(self) -> bool:
        """Tell whether design:=auto's main part is still to be designed."""
        return self._designing

    @property
    def complete(self) -> bool:
        """Tell whether every command has been sent (and the main part designed)."""
        return not self._designing and self.sent >= len(self.commands)

    @property
    def planned(self) -> int:
        """Return the commands the whole run will send (staircase and main)."""
        return self.record.staircase_samples + self.record.samples

    def parts(self) -> str:
        """Return ' (S staircase + M main)' of the commands sent; '' without a staircase."""
        stairs = self.record.staircase_samples
        if not stairs:
            return ''
        return f' ({min(self.sent, stairs)} staircase + {max(0, self.sent - stairs)} main)'

    # -- fed by the node ----------------------------------------------------------------
    def on_force(self, stamp_ns: int, force: float) -> None:
        """Count one recorded force sample (stamp [ns], force [N])."""
        self.forces += 1
        self._latest_stamp_ns = stamp_ns
        if self._first_stamp_ns is None:
            self._first_stamp_ns = stamp_ns
        self._latest_force = force

    def on_current(self) -> None:
        """Count one recorded current sample."""
        self.currents += 1

    def next_command(self) -> Step:
        """
        Return the command to send now, the newest force answering the previous one.

        design:=auto: the step after the last stair command designs the main
        part (raise DesignError, with the reason in the record, if it cannot).
        """
        if self._designing:
            if self.sent > 0:
                self._probe.append(self._latest_force)
            if self.sent == len(self.commands):
                log = self._design_main()
                return replace(self._send(), log=log)
        return self._send()

    def last_answer_overdue(self, now: float) -> bool:
        """Tell whether FINISH_WAIT [s of ``now``'s clock] passed since the run completed."""
        if not self.complete:
            return False
        if self._complete_since is None:
            self._complete_since = now
        return now - self._complete_since >= FINISH_WAIT

    def interrupt(self) -> None:
        """Say in the record that the run stopped before its main part, if it did."""
        if self._designing:
            self.record = replace(self.record, error='interrupted during the staircase')

    def measured_rate(self) -> Optional[float]:
        """Return force samples per second of the stamps so far (paced by force), or None."""
        if (not self.plan.paced_by_force or self._first_stamp_ns is None
                or self._latest_stamp_ns is None or self.forces < 3):
            return None
        span = (self._latest_stamp_ns - self._first_stamp_ns) * 1e-9
        return (self.forces - 1) / span if span > 0 else None

    # -- inside -------------------------------------------------------------------------
    def _send(self) -> Step:
        if self.sent >= len(self.commands):
            return Step(None)
        self.sent += 1
        return Step(self.commands[self.sent - 1])

    def _append_main(self, design: PrsDesign) -> None:
        self.commands.extend(design.sequence().tolist())
        self.record = replace(self.record, levels=tuple(design.levels),
                              hold_min=design.hold_min, hold_max=design.hold_max)

    def _design_main(self) -> Tuple[str, ...]:
        """Analyse the staircase, append the main PRS; return the lines to print."""
        plan = self.plan
        rate = plan.prs.sample_rate
        stairs = self.record.staircase_samples
        try:
            findings = analyse_staircase(self.commands[:stairs], self._probe, rate)
            main = design_from_findings(findings, plan.max_current, plan.prs.samples, rate,
                                        plan.prs.seed, plan.auto)
        except (StaircaseError, ValueError) as exc:
            self.record = replace(self.record, error=str(exc))
            raise DesignError(str(exc)) from None
        self._designing = False
        measured = self.measured_rate()
        if measured and abs(measured / rate - 1.0) > RATE_MISMATCH:
            findings.notes.append(
                f'the force samples came at {measured:.4g} Hz, not sample_rate = {rate:g} Hz: '
                f'every time here is off by that ratio (the holds in samples are consistent); '
                f'set sample_rate:={measured:.4g}')
        self.record = replace(self.record, main_start_ns=self._latest_stamp_ns,
                              findings=findings.as_dict())
        self._append_main(main)
        return tuple(f'{format_findings(findings)}\n{describe_design(main)}'.splitlines())
