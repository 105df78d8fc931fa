"""
A sweep of controller candidates on the in-process closed loop: run, score, rank.

A candidate is the start file with other poles (and, where asked, another
``error_deadband`` or ``feedforward``); its model entries never change.  A
``pi`` candidate is the fixed-gain kind instead (``pi_control.py``): a
``kp`` x ``ki`` grid, log-spaced over the ``tune_span`` of the pi kind's own
schema rows, run on the same plant (with ``plant:=model`` the start file's
model: a pi law has none of its own).
Each candidate runs the whole trajectory on the engine
(:mod:`sma_loop.engine`) and is scored by :func:`sma_control.report.score`
(IAE from the end of the warm-up, step overshoot and settling) against the
constraints.  A candidate that cannot run (refused by the controller's
validation) or stops early (the plant faulted: a diverging loop) is skipped
and counted with its reason; it never ends the sweep.

The closed loop depends on the poles only through lambda1 lambda2 and
(1 - lambda1)(1 - lambda2) (``sma_control.core.gains``), so (a, b) and
(b, a) are the same controller: a grid runs each unordered pair once.

Pure python (no rclpy): workers of a ``multiprocessing`` pool import this
module and the engine only.
"""
from dataclasses import dataclass, field
import math
import multiprocessing
import os
import time
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from sma_control.core.parameters import parse
from sma_control.core.pi_control import KIND as PI_KIND, PI
from sma_control.report import Score, score, Trace
from sma_control.trajectories import paper_trajectories, Trajectory
from sma_hw.plant.presets import PRESETS, SUBLAYER_PRESETS
from sma_loop.engine import (LoopController, ModelPlant, Plant, run_loop,
                             SAMPLE_RATE, WirePlant)
from sma_loop.run_bag import RunBag

#: plant names: a simulator preset (of either physics family), or the controller file's own model
MODEL_PLANT = 'model'
PLANTS = tuple(PRESETS) + tuple(SUBLAYER_PRESETS) + (MODEL_PLANT,)
#: engine samples per second assumed before a sweep is timed (paper_rig, a busy core)
ASSUMED_RATE = 20000.0
#: below this many estimated seconds of work a sweep runs in this process
POOL_THRESHOLD = 2.0

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Candidate:
    """
    The controller options a sweep varies: poles of the start file's kind, or a pi law's gains.

    ``kind`` '' keeps the start file's kind (its model, these poles);
    ``PI_KIND`` is the fixed-gain kind with ``gains`` (kp [A/N], ki
    [A/(N s)]) and no poles.  The period ki is integrated over is the
    loop's, not the candidate's (``pi_sample_time``).
    """

    poles: Tuple[float, ...]
    error_deadband: float
    feedforward: bool
    kind: str = ''
    gains: Tuple[float, ...] = ()

    @property
    def is_pi(self) -> bool:
        """Return True for a fixed-gain pi candidate."""
        return self.kind == PI_KIND

    def parameters(self) -> Dict[str, Any]:
        """Return the controller parameters this candidate sets (a pi one: its kind too)."""
        if self.is_pi:
            return {'model.kind': PI_KIND, 'kp': float(self.gains[0]),
                    'ki': float(self.gains[1]), 'error_deadband': float(self.error_deadband),
                    'feedforward': False}
        return {'poles': [float(p) for p in self.poles],
                'error_deadband': float(self.error_deadband),
                'feedforward': bool(self.feedforward)}

    def setting(self) -> str:
        """Return the poles ``[a, b]``, or ``pi kp .. ki ..`` (the report's first column)."""
        if self.is_pi:
            return f'pi kp {self.gains[0]:.3g} ki {self.gains[1]:.3g}'
        return f'[{self.poles[0]:.3g}, {self.poles[1]:.3g}]'

    def label(self) -> str:
        """Return a short name: poles (or pi gains), deadband, feedforward."""
        if self.is_pi:
            return (f'pi kp {self.gains[0]:.3g} A/N ki {self.gains[1]:.3g} A/(N s) deadband '
                    f'{self.error_deadband:g} N')
        return (f'poles [{self.poles[0]:.3g}, {self.poles[1]:.3g}] deadband '
                f'{self.error_deadband:g} N' + (' feedforward' if self.feedforward else ''))


@dataclass(frozen=True)
class SweepSetup:
    """What every run of a sweep shares."""

    controller: Mapping[str, Any]   # the start file's controller parameters (dotted names)
    plant: str                      # one of PLANTS
    trajectory: Trajectory
    seed: int = 0                   # the simulated wire's noise
    max_overshoot: float = 0.0      # %, worst step; 0 = no constraint
    max_settling_time: float = 0.0  # s, slowest step; 0 = no constraint
    #: A, largest current swing p-p in the second half of any hold (hunting ages a wire;
    #: docs/hysteresis-control.md#why-it-hunts); 0 = no constraint (tune's
    #: ``max_current_swing`` sets it, on by default: docs/tune.md)
    max_current_swing: float = 0.0


class ScoredRun:
    """What a scored run tells (a mixin): whether it ran, and whether it met the constraints."""

    score: Optional[object]
    violations: Tuple[str, ...]

    @property
    def ran(self) -> bool:
        """Return True if the run completed and was scored."""
        return self.score is not None

    @property
    def feasible(self) -> bool:
        """Return True if it ran and meets every constraint."""
        return self.ran and not self.violations


@dataclass(frozen=True)
class Outcome(ScoredRun):
    """One candidate's result: its score, or why it was skipped."""

    candidate: Candidate
    score: Optional[Score] = None
    failure: str = ''
    violations: Tuple[str, ...] = ()
    samples: int = 0


def pole_grid(points: int) -> List[float]:
    """Return ``points`` pole locations evenly inside (0, 1): (i + 0.5) / points."""
    if points < 1:
        raise ValueError(f'a pole grid needs at least 1 point per axis, got {points}')
    return [(i + 0.5) / points for i in range(points)]


def candidates(points: int, deadbands: Sequence[float],
               feedforwards: Sequence[bool]) -> List[Candidate]:
    """Return every distinct candidate: unordered pole pairs x deadbands x feedforward."""
    grid = pole_grid(points)
    return [Candidate((a, b), d, f)
            for d in dict.fromkeys(float(d) for d in deadbands)
            for f in dict.fromkeys(bool(f) for f in feedforwards)
            for i, a in enumerate(grid) for b in grid[i:]]


def gain_span(name: str) -> Tuple[float, float]:
    """Return the span [lo, hi] tune searches gain ``name`` of the pi kind over (its row's)."""
    for row in PI.option_rows:
        if row.name == name and row.tune_span is not None:
            return row.tune_span
    raise KeyError(f'the pi kind has no searched gain {name!r}')


def gain_grid(name: str, points: int) -> List[float]:
    """
    Return ``points`` values of pi gain ``name`` log-spaced over its ``tune_span``, ends in.

    Log-spaced because a gain matters by its ratio: kp 0.01 and 0.02 A/N
    differ as much as 0.1 and 0.2.  One point: the span's geometric middle.
    """
    if points < 1:
        raise ValueError(f'a gain grid needs at least 1 point per axis, got {points}')
    lo, hi = gain_span(name)
    if points == 1:
        return [math.sqrt(lo * hi)]
    return [float(lo * (hi / lo) ** (i / (points - 1))) for i in range(points)]


def pi_candidates(points: int, deadbands: Sequence[float]) -> List[Candidate]:
    """Return the fixed-gain candidates: a ``points`` x ``points`` kp x ki grid x deadbands."""
    if points == 0:
        return []
    return [Candidate((), d, False, PI_KIND, (kp, ki))
            for d in dict.fromkeys(float(d) for d in deadbands)
            for kp in gain_grid('kp', points) for ki in gain_grid('ki', points)]


def pi_sample_time(values: Mapping[str, Any], period: float) -> float:
    """
    Return the period [s] a pi candidate integrates ki over: the file's, else ``period``.

    A hysteresis (or pi) file states its ``model.sample_time``; a tvp file
    does not (its comment says the rate), so the loop's own period is used:
    the engine's 1/SAMPLE_RATE, or the live controller's force period.
    """
    ts = values.get('model.sample_time', 0.0)
    return float(ts) if isinstance(ts, (int, float)) and ts > 0.0 else float(period)


def candidate_values(controller: Mapping[str, Any], candidate: Candidate,
                     period: float = 1.0 / SAMPLE_RATE) -> Dict[str, Any]:
    """Return the whole set a candidate runs: the start file's, the candidate's over it."""
    params = dict(controller, **candidate.parameters())
    if candidate.is_pi:
        params['model.sample_time'] = pi_sample_time(controller, period)
    return params


def validate_setup(setup: SweepSetup) -> Optional[str]:
    """Return why ``setup`` cannot be swept, or None."""
    if setup.plant not in PLANTS:
        return f'plant must be one of {", ".join(PLANTS)}, not {setup.plant!r}'
    for name, unit in (('max_overshoot', '%'), ('max_settling_time', 's'),
                       ('max_current_swing', 'A')):
        value = getattr(setup, name)
        if not (math.isfinite(value) and value >= 0.0):
            return f'{name} must be a finite number >= 0 {unit} (0 = none), not {value}'
    if setup.seed < 0:
        return f'seed must be >= 0, not {setup.seed}'
    return None


def trajectory_named(name: str) -> Trajectory:
    """Return the demo trajectory ``name``; ValueError lists the known ones."""
    known = paper_trajectories()
    if name not in known:
        raise ValueError(f'unknown trajectory {name!r}: choose from {", ".join(known)}')
    return known[name]


def make_plant(name: str, controller: Mapping[str, Any], seed: int) -> Plant:
    """
    Return the plant ``name``: a simulator preset, or the start file's own model.

    The start file's (``controller``), not the candidate's: a pi candidate
    has no model, and every candidate must meet the same plant.
    """
    if name == MODEL_PLANT:
        parsed = parse(controller)
        model = getattr(getattr(parsed, 'law', None), 'model', None)
        if model is None:
            raise ValueError(f"plant:=model runs the params_file's own model, and a "
                             f"{controller.get('model.kind')} file has none: choose a "
                             f'simulator preset')
        return ModelPlant(model)
    return WirePlant(name, seed)


#: s: a hold shorter than this is not judged for its current swing
MIN_HOLD = 2.0


def hold_current_swing(trace: Trace, warmup: float) -> float:
    """
    Return the largest current swing [A] p-p over the second half of any hold after ``warmup``.

    A hold is a stretch of constant reference at least ``MIN_HOLD`` long; its
    first half is the step's transient.  0 if the trace has no hold (a sine).
    """
    t = np.asarray(trace.time)
    r = np.asarray(trace.reference)
    i = np.asarray(trace.current)
    if len(t) == 0:
        return 0.0
    bounds = [0] + [int(k) + 1 for k in np.flatnonzero(np.diff(r) != 0.0)] + [len(t)]
    worst = 0.0
    start = t[0] + warmup
    for a, b in zip(bounds, bounds[1:]):
        if t[b - 1] < start or t[b - 1] - t[a] < MIN_HOLD:
            continue
        half = t[a] + 0.5 * (t[b - 1] - t[a])
        keep = (t[a:b] >= max(half, start))
        if np.any(keep):
            worst = max(worst, float(np.ptp(i[a:b][keep])))
    return worst


def violations(result: Score, setup: SweepSetup, swing: float = 0.0) -> Tuple[str, ...]:
    """
    Return the constraints ``result`` misses (steps only: a sine has none to miss).

    ``swing``: the run's ``hold_current_swing`` [A].
    """
    missed = []
    if setup.max_overshoot > 0.0 and result.overshoot > setup.max_overshoot:
        missed.append(f'overshoot {result.overshoot:.1f} % > {setup.max_overshoot:g} %')
    if setup.max_settling_time > 0.0 and result.worst_settling_time > setup.max_settling_time:
        worst = ('a step did not settle' if math.isinf(result.worst_settling_time)
                 else f'settling {result.worst_settling_time:.2f} s')
        missed.append(f'{worst} > {setup.max_settling_time:g} s')
    if setup.max_current_swing > 0.0 and swing > setup.max_current_swing:
        missed.append(f'current swing in a hold {swing:.3f} A > {setup.max_current_swing:g} A')
    return tuple(missed)


def run_candidate(setup: SweepSetup, candidate: Candidate,
                  bag: Optional[str] = None) -> Tuple[Outcome, Optional[Trace]]:
    """
    Run and score one candidate; a refused or diverging one comes back with its reason.

    ``bag``: also write the run there as a rosbag2 bag (``sma_loop.run_bag``).
    """
    params = candidate_values(setup.controller, candidate)
    try:
        loop = LoopController.from_parameters(params)
    except ValueError as exc:
        return Outcome(candidate, failure=f'refused: {exc}'), None
    trajectory = setup.trajectory
    plant = make_plant(setup.plant, setup.controller, setup.seed)
    run_bag = RunBag(bag) if bag else None
    try:
        result = run_loop(loop, plant, trajectory.waveform,
                          trajectory.duration, bag=run_bag)
    finally:
        if run_bag is not None:
            run_bag.close()
    if result.failure:
        t = (result.samples - 1) / SAMPLE_RATE
        return Outcome(candidate, failure=f'diverged at {t:.1f} s: {result.failure}',
                       samples=result.samples), result.trace
    if result.control_faults:
        return Outcome(candidate, failure=f'the control law did not compute at '
                                          f'{result.control_faults} samples',
                       samples=result.samples), result.trace
    scored = score(result.trace, setup.plant, trajectory.name, candidate.label(),
                   trajectory.warmup)
    if not math.isfinite(scored.iae):
        return Outcome(candidate, failure=f'IAE is {scored.iae}', samples=result.samples), \
            result.trace
    swing = hold_current_swing(result.trace, trajectory.warmup)
    return Outcome(candidate, scored, violations=violations(scored, setup, swing),
                   samples=result.samples), result.trace


# --- the pool: one setup per worker, candidates as tasks ----------------------------------
_WORKER_SETUP: Optional[SweepSetup] = None


def _init_worker(setup: SweepSetup) -> None:
    global _WORKER_SETUP
    _WORKER_SETUP = setup


def _run_in_worker(candidate: Candidate) -> Outcome:
    return run_candidate(_WORKER_SETUP, candidate)[0]


def available_cores() -> int:
    """Return the number of CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not Linux
        return os.cpu_count() or 1


@dataclass
class SweepResult:
    """All outcomes in candidate order, and how the sweep ran."""

    outcomes: List[Outcome]
    seconds: float
    workers: int
    samples: int = 0
    notes: List[str] = field(default_factory=list)

    @property
    def failed(self) -> List[Outcome]:
        """Return the skipped candidates (refused or diverged)."""
        return [o for o in self.outcomes if not o.ran]


def sweep(setup: SweepSetup, todo: Sequence[Candidate], workers: int = 0,
          progress: Optional[Progress] = None,
          pool_threshold: float = POOL_THRESHOLD) -> SweepResult:
    """
    Run every candidate; ``workers`` processes (0: one per available core).

    Work estimated under ``pool_threshold`` seconds runs in this process:
    starting a pool costs more than it saves.  Workers are spawned (fresh
    interpreters), never forked, so a caller with DDS threads is safe.
    """
    reason = validate_setup(setup)
    if reason:
        raise ValueError(reason)
    workers = workers or available_cores()
    samples_each = setup.trajectory.duration * SAMPLE_RATE
    estimate = len(todo) * samples_each / ASSUMED_RATE
    workers = max(1, min(workers, len(todo)))
    if workers == 1 or estimate < pool_threshold:
        workers = 1
    started = time.monotonic()
    outcomes: List[Optional[Outcome]] = [None] * len(todo)
    if workers == 1:
        for i, candidate in enumerate(todo):
            outcomes[i] = run_candidate(setup, candidate)[0]
            if progress is not None:
                progress(i + 1, len(todo))
    else:
        index = {c: i for i, c in enumerate(todo)}
        context = multiprocessing.get_context('spawn')
        with context.Pool(workers, initializer=_init_worker, initargs=(setup,)) as pool:
            chunk = max(1, len(todo) // (workers * 8))
            for done, outcome in enumerate(pool.imap_unordered(_run_in_worker, todo, chunk),
                                           start=1):
                outcomes[index[outcome.candidate]] = outcome
                if progress is not None:
                    progress(done, len(todo))
    seconds = time.monotonic() - started
    final = [o for o in outcomes if o is not None]
    return SweepResult(final, seconds, workers, sum(o.samples for o in final))


def rank(outcomes: Iterable[Outcome]) -> List[Outcome]:
    """Return the candidates that ran: those meeting the constraints first, each by IAE."""
    ran = [o for o in outcomes if o.ran]
    return sorted(ran, key=lambda o: (not o.feasible, o.score.iae))
