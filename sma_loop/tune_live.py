"""
``tune -p plant:=live``: tune on the wire itself, through the running controller.

Each live trial costs wire time (a minute, and some wire life), so the
search spends few: the start parameters first (the baseline, and the check
that the wire answers), then the best ``live_candidates`` of the
``plant:=model`` sweep's ranking, then a local pattern search around the
best trial so far (both poles together, then each alone, the step halved
when nothing nearby is better), until ``max_trials`` or ``time_budget``.

A trial (:mod:`sma_loop.live_trial`): the candidate set on the controller
in one atomic call, then its reference published on the controller's
``reference`` and its ``~/state`` rows scored.  A force outside
``force_min`` .. ``force_max`` aborts it: the start parameters go back and
the loop rests at the base level before the next candidate.  Whatever ends
the run early -- an error, a refused set, the controller's ERROR on
``/diagnostics``, SIGINT or SIGTERM -- puts the start parameters back
(``restore``) before it is reported; a run that ends well leaves the best
trial's parameters applied.  Every row, every reference and one
``/tune/trial`` message per trial event (JSON: trial number, origin,
parameters, score) go into one bag as the trials run.
"""
from dataclasses import dataclass, field
import json
import math
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, String

from sma_control.core.pi_control import MAX_KI, MAX_KP
from sma_control.ident.rosbag_writer import BagWriter, BagWriterError
from sma_loop.live_trial import (limit_breach, no_force, score_trial, TrialScore, TrialShape,
                                 violations)
from sma_loop.live_wire import Interrupted, LiveController, LiveError, same
from sma_loop.sweep import Candidate, gain_span, ScoredRun
from sma_loop.tune_candidates import chosen_parameters, kind_of_candidate, start_candidate

#: the trial events' topic in the bag
TRIAL_TOPIC = '/tune/trial'
#: wall seconds without a ``~/state`` row before the wire counts as lost
STALL_TIMEOUT = 10.0
#: the smallest pole step of the local search
MIN_STEP = 0.01
#: a neighbour must lower the IAE by more than this fraction to move the search (a live
#: trial's IAE repeats only to about this: smaller gains are noise that costs trials)
MIN_GAIN = 0.01
#: how far inside (0, 1) a searched pole stays
POLE_MARGIN = 0.01
#: seconds of wire time (at least trial_rest) a sent level may take to reach the controller
REFERENCE_WAIT = 5.0
#: ... and of wall time: discovery of tune's publisher, and rows worked through late (on a
#: loaded machine tune falls behind a lockstep loop and reads rows older than its send)
REFERENCE_WAIT_WALL = 30.0
#: a gap between two rows' stamps longer than this [s] means rows were lost: not scored
MAX_GAP = 0.5

Log = Callable[[str], None]


@dataclass(frozen=True)
class LiveSettings:
    """What a live tuning run is allowed: its trial, its limits, its budget."""

    shape: TrialShape
    force_min: float = 0.0          # N
    force_max: float = 10.0         # N
    max_trials: int = 20
    time_budget: float = 1800.0     # s of wire time, rests included
    live_candidates: int = 3        # the model ranking's best tried live
    max_overshoot: float = 0.0      # %; 0 = none
    max_current_swing: float = 0.1  # A p-p in the holds' windows; 0 = none
    step: float = 0.05              # first step of the local pole search
    stall_timeout: float = STALL_TIMEOUT


@dataclass
class Trial(ScoredRun):
    """One live trial: the candidate, where it came from, its score or why it stopped."""

    number: int
    candidate: Candidate
    origin: str
    score: Optional[TrialScore] = None
    aborted: str = ''
    violations: Tuple[str, ...] = ()
    wire_time: float = 0.0                      # s, this trial and its return to rest
    model_iae: Optional[float] = None           # N s on plant:=model (the ranking)
    #: the whole set the trial set on the controller (``LiveTuner.trial_values``)
    parameters: Dict[str, Any] = field(default_factory=dict)
    time: List[float] = field(default_factory=list)       # s from the trial's start
    reference: List[float] = field(default_factory=list)  # N, as the controller used it
    force: List[float] = field(default_factory=list)      # N
    command: List[float] = field(default_factory=list)    # A

    def key(self) -> Tuple[bool, float]:
        """Return the ranking key: those meeting the constraints first, each by IAE."""
        return (not self.feasible, self.score.iae if self.ran else math.inf)


def better(trial: Trial, than: Trial) -> bool:
    """Return True if ``trial`` beats ``than`` clearly: feasible where it is not, or MIN_GAIN."""
    if trial.feasible != than.feasible:
        return trial.feasible
    return trial.score.iae < (1.0 - MIN_GAIN) * than.score.iae


def rank_trials(trials: Sequence[Trial]) -> List[Trial]:
    """Return the trials that ran, best first."""
    return sorted((t for t in trials if t.ran), key=Trial.key)


def neighbours(candidate: Candidate, step: float) -> List[Candidate]:
    """
    Return the local search's next points around ``candidate``: both together, then each.

    Poles move by ``step``; a pi candidate's gains by the factor
    ``(hi / lo) ** step`` of their ``tune_span`` (the same fraction of the
    searched span, in log), inside the pi kind's ``value_range``.
    """
    if candidate.is_pi:
        return _gain_neighbours(candidate, step)
    a, b = candidate.poles
    moves = [(step, step), (-step, -step), (step, 0.0), (-step, 0.0), (0.0, step),
             (0.0, -step)]
    found = []
    for da, db in moves:
        pa = min(1.0 - POLE_MARGIN, max(POLE_MARGIN, a + da))
        pb = min(1.0 - POLE_MARGIN, max(POLE_MARGIN, b + db))
        poles = (round(min(pa, pb), 6), round(max(pa, pb), 6))
        c = Candidate(poles, candidate.error_deadband, candidate.feedforward)
        if c.poles != tuple(sorted(candidate.poles)) and c not in found:
            found.append(c)
    return found


def _gain_neighbours(candidate: Candidate, step: float) -> List[Candidate]:
    kp, ki = candidate.gains
    fp = (gain_span('kp')[1] / gain_span('kp')[0]) ** step
    fi = (gain_span('ki')[1] / gain_span('ki')[0]) ** step
    found = []
    for mp, mi in ((fp, fi), (1 / fp, 1 / fi), (fp, 1.0), (1 / fp, 1.0), (1.0, fi),
                   (1.0, 1 / fi)):
        gains = (round(min(MAX_KP, kp * mp), 9), round(min(MAX_KI, ki * mi), 9))
        c = Candidate((), candidate.error_deadband, False, candidate.kind, gains)
        if gains != tuple(candidate.gains) and c not in found:
            found.append(c)
    return found


class TrialBag:
    """The one bag of a live run: the state rows, the references, the trial events."""

    def __init__(self, path: str, state_topic: str, reference_topic: str) -> None:
        try:
            self.writer = BagWriter(path)
            self.state = self.writer.add_connection(state_topic, 'std_msgs/msg/Float64MultiArray')
            self.reference = self.writer.add_connection(reference_topic, 'std_msgs/msg/Float64')
            self.trial = self.writer.add_connection(TRIAL_TOPIC, 'std_msgs/msg/String')
        except BagWriterError as exc:
            raise LiveError(f'bag: {exc}') from None
        self.path = path
        self.last_ns = 0

    def row(self, stamp_ns: int, raw: bytes) -> None:
        """Write one ``~/state`` row at its stamp."""
        self.last_ns = max(self.last_ns, stamp_ns)
        self.writer.write(self.state, stamp_ns, raw)

    def reference_sent(self, value: float) -> None:
        """Write a published reference at the newest row's stamp."""
        self.writer.write(self.reference, self.last_ns, serialize_message(Float64(data=value)))

    def event(self, data: Dict[str, Any]) -> None:
        """Write ``data``, one trial event, as JSON at the newest row's stamp."""
        text = json.dumps(data, allow_nan=False, default=str)
        self.writer.write(self.trial, self.last_ns, serialize_message(String(data=text)))
        self.writer.tick()

    def close(self) -> None:
        """Close the bag (metadata.yaml written)."""
        if self.writer.is_open:
            self.writer.close()


class LiveTuner:
    """Trials on ``live`` with ``settings``; ``start`` are the controller's values to restore."""

    def __init__(self, live: LiveController, settings: LiveSettings, start: Dict[str, Any],
                 bag: Optional[TrialBag] = None, log: Log = print,
                 period: float = 0.05, kinds: Optional[Sequence[str]] = None) -> None:
        self.live = live
        self.settings = settings
        self.start = dict(start)
        self.period = float(period)     # s, the force period a pi candidate's ki is meant at
        #: the kinds a trial may be chosen of (None: any); the start trial of another kind is
        #: the baseline only
        self.kinds = None if kinds is None else tuple(kinds)
        self.bag = bag
        self.log = log
        self.trials: List[Trial] = []
        self.wire_time = 0.0
        self._since_publish = 0

    # -- one trial -------------------------------------------------------------
    def budget_left(self) -> bool:
        """Return True if another whole trial fits max_trials and time_budget (rests in)."""
        s = self.settings
        return (len(self.trials) < s.max_trials
                and self.wire_time + s.shape.duration <= s.time_budget + 1e-9)

    def _event(self, trial: Trial, event: str, **extra: Any) -> None:
        if self.bag is not None:
            self.bag.event(dict({'trial': trial.number, 'event': event, 'origin': trial.origin,
                                 'parameters': trial.parameters}, **extra))

    def _next_rows(self):
        """Yield ``~/state`` rows as they come; LiveError when they stop."""
        live = self.live
        last = time.monotonic()
        while True:
            live.check_interrupt()
            if live.errors:
                raise LiveError(f'controller {live.name} reported ERROR: {live.errors[0]}')
            if not live.rows:
                live.spin(0.05)
                if not live.rows and time.monotonic() - last > self.settings.stall_timeout:
                    raise LiveError(f'no force: controller {live.name} sent no ~/state row for '
                                    f'{self.settings.stall_timeout:g} s of wall time (force '
                                    f'samples stopped: is the rig or sim_plant running?)')
                continue
            last = time.monotonic()
            row = live.rows.popleft()
            if self.bag is not None and live.raw_rows:
                self.bag.row(*live.raw_rows.popleft())
            yield row

    def _send(self, value: float) -> None:
        """Publish the reference when it changes, and every 20th row (a lost one is resent)."""
        self._since_publish += 1
        if value != self.live.last_reference or self._since_publish >= 20:
            self.live.publish_reference(value)
            self._since_publish = 0
            if self.bag is not None:
                self.bag.reference_sent(value)

    def rest(self, seconds: float) -> float:
        """Hold the base level ``seconds`` from when the controller took it; return wire time."""
        base = self.settings.shape.base
        t0 = since = None
        began_wall = time.monotonic()
        for row in self._next_rows():
            t0 = row.stamp if t0 is None else t0
            if since is None and math.isclose(row.reference, base, abs_tol=1e-9):
                since = row.stamp
            elif since is None and time.monotonic() - began_wall > REFERENCE_WAIT_WALL:
                raise LiveError(f'controller {self.live.name} does not take the references tune '
                                f'publishes on {self.live.reference_topic}: still '
                                f'{row.reference:g} N after {REFERENCE_WAIT_WALL:g} s of '
                                f'{base:g} N (another reference publisher? a remapped topic?)')
            self._send(base)
            if since is not None and row.stamp - since >= seconds:
                return row.stamp - t0

    def warm_up(self) -> None:
        """
        Rest at the base level once before the first trial (counted as wire time).

        A controller that had no reference yet starts from 0 A and its law
        (a hysteresis model's memory) from cold: the first trial would
        otherwise score that start-up rather than its candidate.
        """
        shape = self.settings.shape
        self.log(f'  warm-up: {shape.rest:g} s at {shape.base:g} N with the start parameters')
        self.wire_time += self.rest(shape.rest)

    def run(self, candidate: Candidate, origin: str, model_iae: Optional[float] = None,
            ) -> Trial:
        """Run one trial of ``candidate``; a refused set raises LiveError (nothing changed)."""
        s, shape = self.settings, self.settings.shape
        trial = Trial(len(self.trials) + 1, candidate, origin, model_iae=model_iae)
        self.trials.append(trial)
        trial.parameters = self.trial_values(candidate)
        refusal = self.live.set(trial.parameters)
        if refusal:
            trial.aborted = f'refused: {refusal}'
            self._event(trial, 'refused', reason=refusal)
            raise LiveError(f'controller {self.live.name} refused the parameters of trial '
                            f'{trial.number} ({candidate.label()}): {refusal}')
        self._event(trial, 'start')
        while self.live.rows:               # rows from before the set: the bag keeps them
            self.live.rows.popleft()
            if self.bag is not None and self.live.raw_rows:
                self.bag.row(*self.live.raw_rows.popleft())
        targets = (shape.base,) + tuple(shape.levels)
        lengths = (shape.rest,) + (shape.hold,) * len(shape.levels)
        phase, since = 0, None        # the phase, and when the controller took its level
        began, began_wall = 0.0, time.monotonic()   # when the phase's level was first sent
        spans: List[Tuple[float, float, float, float]] = []
        t0 = None
        for row in self._next_rows():
            t0 = row.stamp if t0 is None else t0
            t = row.stamp - t0
            if trial.time and t - trial.time[-1] > MAX_GAP:
                trial.aborted = (f'cut short at {t:.1f} s: {t - trial.time[-1]:.2f} s of '
                                 f'~/state rows lost (tune fell behind the loop)')
                break
            trial.time.append(t)
            trial.reference.append(row.reference)
            trial.force.append(row.force)
            trial.command.append(row.command)
            breach = limit_breach(row.force, s.force_min, s.force_max)
            if breach:
                trial.aborted = f'aborted at {t:.1f} s: {breach}'
                break
            # each phase is timed from the row whose reference is its level: a reference
            # that reached the controller late shortens no hold
            if since is None and math.isclose(row.reference, targets[phase], abs_tol=1e-9):
                since = t
            elif (since is None and t - began > max(REFERENCE_WAIT, shape.rest)
                  and time.monotonic() - began_wall > REFERENCE_WAIT_WALL):
                raise LiveError(f'controller {self.live.name} does not take the references tune '
                                f'publishes on {self.live.reference_topic}: still '
                                f'{row.reference:g} N after {t - began:.0f} s (wire time) of '
                                f'{targets[phase]:g} N (another reference publisher? a '
                                f'remapped topic?)')
            if since is not None and t - since >= lengths[phase]:
                if phase > 0:
                    spans.append((since, t, targets[phase - 1], targets[phase]))
                # the wait for the new level counts from the newest row already received:
                # a tune that fell behind a lockstep loop holds rows the controller made
                # before the new level was sent, and they must not count against it
                newest = self.live.newest_stamp()
                newest = t if newest is None else newest - t0
                phase, since, began, began_wall = phase + 1, None, newest, time.monotonic()
                if phase == len(targets):
                    break
            self._send(targets[phase])
        trial.wire_time = trial.time[-1] if trial.time else 0.0
        if trial.aborted:
            self._event(trial, 'aborted', reason=trial.aborted)
            self.log(f'  trial {trial.number} {trial.aborted}: start parameters back, '
                     f'resting at {shape.base:g} N')
            self.restore()
            trial.wire_time += self.rest(shape.rest)
        else:
            missing = no_force(trial.force, shape)
            if missing:
                self._event(trial, 'no force', reason=missing)
                raise LiveError(f'trial {trial.number} found no force: {missing} (is the wire '
                                f'attached and the load cell live?)')
            trial.score = score_trial(trial.time, trial.force, trial.command, shape, spans)
            trial.violations = violations(trial.score, s.max_overshoot, s.max_current_swing)
            sc = trial.score
            self._event(trial, 'end', iae=sc.iae, overshoot=sc.overshoot,
                        mean_abs_error=sc.mean_abs_error, ripple=sc.ripple, swing=sc.swing,
                        violations=list(trial.violations))
        self.wire_time += trial.wire_time
        self.log(describe(trial))
        return trial

    def ranked(self) -> List[Trial]:
        """Return the trials that ran and may be chosen (their kind in ``kinds``), best first."""
        return [t for t in rank_trials(self.trials)
                if self.kinds is None or kind_of_candidate(t.candidate, self.start) in self.kinds]

    def trial_values(self, candidate: Candidate) -> Dict[str, Any]:
        """
        Return the whole set a trial of ``candidate`` sets: the start values, the candidate's over.

        Every trial sets the same names (``start``'s: ``model.kind`` and the
        entries any candidate changes) in one atomic call, so a pi trial after
        a pole one, or the reverse, switches the kind whole and bumplessly,
        and nothing of an earlier trial survives into the next.
        """
        return dict(self.start, **chosen_parameters(candidate, self.start, self.period))

    def restore(self) -> None:
        """Set the start parameters back (read back to be sure); LiveError if it cannot be."""
        refusal = self.live.set(self.start)
        if refusal:
            raise LiveError(f'controller {self.live.name} refused its own start parameters '
                            f'back ({refusal})')
        held = self.live.get(list(self.start))
        wrong = [k for k, v in self.start.items() if not same(held[k], v)]
        if wrong:
            raise LiveError(f'controller {self.live.name} holds {wrong} other than the start '
                            f'values after the restore')

    # -- the search ---------------------------------------------------------------
    def search(self, start: Candidate, ranked: Sequence[Tuple[Candidate, float]]) -> List[Trial]:
        """Run the start trial, the model ranking's best, then the local search; return all."""
        s = self.settings
        self.warm_up()
        self.run(start, 'start parameters')
        for i, (candidate, iae) in enumerate(ranked[:s.live_candidates], start=1):
            if not self.budget_left():
                break
            if any(t.candidate == candidate for t in self.trials):
                continue
            self.run(candidate, f'model rank {i}', iae)
        step = s.step
        while self.budget_left() and step >= MIN_STEP:
            best = self.ranked()
            if not best:
                break
            centre = best[0]
            improved = False
            for candidate in neighbours(centre.candidate, step):
                if not self.budget_left():
                    break
                if any(t.candidate == candidate for t in self.trials):
                    continue
                trial = self.run(candidate, f'refine (step {step:g})')
                if trial.ran and better(trial, centre):
                    improved = True
                    break
            if not improved:
                step /= 2.0
        return self.trials


def describe(trial: Trial) -> str:
    """Return one line about a trial."""
    head = f'  trial {trial.number} ({trial.origin}) {trial.candidate.label()}: '
    if not trial.ran:
        return head + (trial.aborted or 'not run')
    s = trial.score
    return head + (f'IAE {s.iae:.3f} N*s, overshoot {s.overshoot:.1f} %, mean |e| '
                   f'{s.mean_abs_error:.3f} N, ripple {s.ripple:.3f} N, swing {s.swing:.3f} A; '
                   + ('; '.join(trial.violations) or 'constraints met')
                   + f' ({trial.wire_time:.0f} s of wire time)')


def model_ranking(outcomes: Sequence[Any], start: Candidate) -> List[Tuple[Candidate, float]]:
    """Return the model sweep's candidates that ran, best first, as (candidate, IAE)."""
    ran = [o for o in outcomes if o.ran and o.candidate != start]
    ran.sort(key=lambda o: (not o.feasible, o.score.iae))
    return [(o.candidate, o.score.iae) for o in ran]


__all__ = ['Interrupted', 'LiveController', 'LiveError', 'LiveSettings', 'LiveTuner',
           'Trial', 'TrialBag', 'describe', 'model_ranking', 'neighbours', 'rank_trials',
           'start_candidate']
