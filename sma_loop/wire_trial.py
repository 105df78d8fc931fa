"""
A wire the package was never tuned on, from recording to control, in one process.

Why: the presets are what the defaults were chosen on; a user's wire is not
one of them.  A trial draws a plausible hysteretic wire (``random_wire``:
the datasheet wire of either physics family, ``cosine`` or ``sublayer``
(``sma_hw.plant.families``), with its transformation temperatures, heat
loss, preload, length and load-path stiffness drawn from ranges a bought
wire and rig can have -- the stiffness from a bias spring's 1e3 N/m to a
stiff load cell's 4e5 N/m, log-uniform), then does what a user does, with
the package's own code and defaults, only without DDS:

1. record ``excite -p design:=auto`` (the staircase, then the PRS designed
   from it) on the simulated wire, paced by its samples as in lockstep, and
   a second recording (another seed) to validate on;
2. identify ``model:=auto`` on the main part (``model_fits.compare``): the
   linear, TVP and hysteresis models, each validated on the second
   recording;
3. run each identified model's controller as identify writes it by default
   (the paper's poles [0.8, 0.8], the hysteresis law's feedforward) on
   references scaled to this wire's
   force range (``wire_trajectories``) and score them (``report.score``).

Everything is seeded: a trial is a function of its wire and its seed.
"""
from dataclasses import dataclass, field, replace
import math
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from sma_control.core.gains import PAPER_POLES
from sma_control.ident.experiment import Experiment, ExperimentPlan
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.model_fits import Comparison, compare
from sma_control.ident.staircase import StaircaseDesign
from sma_control.report import Score, score
from sma_control.trajectories import Trajectory, Waveform
from sma_hw.plant.characterize import settle
from sma_hw.plant.params import WireParams
from sma_hw.plant.presets import preset
from sma_hw.plant.families import family_of, make_wire
from sma_hw.safety import SafetyConfig
from sma_loop.engine import LoopController, run_loop, SAMPLE_RATE, WirePlant
from sma_loop.holds import Hold, holds

#: the preset a trial wire is drawn around (the datasheet wire: wide hysteresis)
BASE_PRESET = 'flexinol_ht'
#: the same per physics family (sma_hw.plant.families): the family's datasheet wire
BASE_PRESETS = {'cosine': BASE_PRESET, 'sublayer': 'sublayer_ht'}
#: N/m, the load-path stiffness a trial wire is drawn from (log-uniform): a soft bias
#: spring or compliant fixture (1e3) up to a stiff load cell (4e5)
STIFFNESS_RANGE = (1.0e3, 4.0e5)
#: N/m, the stiff load cells only (uniform), the draw before soft paths were added:
#: ``load_path='load_cell'`` draws the wires the earlier figures were measured on
LOAD_CELL_RANGE = (1.2e5, 4.0e5)
#: the staircase's stair below the heating watch's threshold, as a share of the rating
STAIR_BELOW = 0.875
#: what ``random_wire`` can draw the load path from
LOAD_PATHS = ('any', 'load_cell')
#: A, the datasheet's rated current for 0.008 in, as the presets: the least a trial wire
#: is rated (``wire_rating``), and the rating of every wire it heats enough
MAX_CURRENT = 0.4
#: A, the steps in which a wire's rating is raised above MAX_CURRENT, and the most it gets
#: (1.5 x the datasheet's; a wire needing more is redrawn)
RATING_STEP = 0.01
RATING_MAX = 0.6
#: the rig's derivation of heating_timeout (docs/safety.md): a healthy wire's rise from
#: cold at the watch's threshold current, with half as much again, fits inside the timeout
RISE_MARGIN = 1.5
#: N, the least force a trial wire must add to its preload at its rating (else it is redrawn)
MIN_SPAN = 3.0
#: N, the most a trial wire may pull at its rating: 13 N leaves room under the rig's
#: default overload limit (``SafetyConfig.max_force``, 15 N) for noise and overshoot
MAX_TOP = 13.0
#: the share of the wire's span the references stay in: clear of the preload and the top
REFERENCE_SPAN = (0.2, 0.8)
#: closed-loop poles of every law: what identify writes unless told otherwise
POLES: Tuple[float, float] = PAPER_POLES
#: the kinds whose controllers a trial runs
CONTROLLERS = ('linear', 'tvp', 'hysteresis')
#: the ``holds`` trajectory: levels (share of the reference span) and s per level, long
#: enough to see a loop hunt (sma_loop.holds scores its last 20 s)
HOLD_LEVELS = (0.1, 0.75, 0.35, 0.55)
HOLD_SECONDS = 60.0


class TrialError(RuntimeError):
    """A trial could not be run to the end (the plant faulted, the design failed)."""


@dataclass(frozen=True)
class TrialWire:
    """One wire: WireParams overrides of the base preset, and the seed of its noise."""

    name: str
    overrides: Mapping[str, float]
    seed: int = 0
    physics: str = 'cosine'
    preset_name: str = ''        # the preset the overrides apply to ('': the family's base)

    @classmethod
    def of_preset(cls, name: str, seed: int = 0) -> 'TrialWire':
        """Return a preset as it is (its own family), as a trial wire."""
        return cls(name, {}, seed, family_of(name), name)

    @property
    def base(self) -> str:
        """Return the preset the wire is drawn around (its physics family's)."""
        return self.preset_name or BASE_PRESETS[self.physics]

    @property
    def params(self) -> WireParams:
        """Return the wire's physical constants."""
        return preset(self.base, **dict(self.overrides))

    @property
    def max_current(self) -> float:
        """Return the wire's rated current [A]: the rig's, the excite's and the controller's."""
        return self.params.max_current

    @property
    def safety(self) -> SafetyConfig:
        """Return the rig's safety rules for this wire (the defaults at its rating)."""
        return SafetyConfig(max_current=self.max_current)

    def plant(self, seed: int) -> WirePlant:
        """Return the wire behind the rig's rules at its rating (not started)."""
        return WirePlant(self.base, seed=seed, overrides=self.overrides, safety=self.safety)


def random_wire(seed: int, physics: str = 'cosine', load_path: str = 'any') -> TrialWire:
    """
    Draw a plausible hysteretic wire (seeded) of the family ``physics``, redrawing until usable.

    ``load_path``: ``any`` draws the stiffness log-uniform over
    ``STIFFNESS_RANGE``; ``load_cell`` uniform over ``LOAD_CELL_RANGE`` (the
    earlier draw, all at MAX_CURRENT: with ``physics='cosine'`` the same wires
    as before, for the figures measured on them).

    Rated (``any``): every wire is rated ``wire_rating`` (the datasheet's
    0.4 A, or more for a wire that 0.4 A barely heats): the rig's heating watch
    assumes that its threshold current, ``heating_fraction`` of the rating,
    makes a healthy wire pull; a rig whose rating does not is one no user
    runs, and its own excite stops on its own safety rule.

    Usable: a valid parameter set with a rating at most ``RATING_MAX``, whose
    force at its rating (heating branch, settled) exceeds its preload by
    ``MIN_SPAN`` and stays below ``MAX_TOP``, and that answers the rig's
    heating watch (``answers``).  On a soft load path the force a
    transformation can make is about k eps_L L (1e3 N/m, 0.18 m: 7.2 N), so
    a soft wire is usable when it transforms far enough within its rating
    and stays under the top.
    """
    if physics not in BASE_PRESETS:
        raise ValueError(f'unknown physics {physics!r}; choose one of: '
                         f'{", ".join(BASE_PRESETS)}')
    if load_path not in LOAD_PATHS:
        raise ValueError(f'unknown load_path {load_path!r}; choose one of: '
                         f'{", ".join(LOAD_PATHS)}')
    low_k, high_k = (math.log10(k) for k in STIFFNESS_RANGE)
    rng = np.random.default_rng(seed)

    def stiffness() -> float:
        if load_path == 'load_cell':
            return rng.uniform(*LOAD_CELL_RANGE)
        return 10.0 ** rng.uniform(low_k, high_k)
    for _ in range(100):
        a_s = rng.uniform(78.0, 95.0)
        m_s = a_s - rng.uniform(12.0, 30.0)
        m_f = m_s - rng.uniform(6.0, 16.0)
        overrides = {
            'austenite_start': a_s, 'austenite_finish': a_s + rng.uniform(6.0, 16.0),
            'martensite_start': m_s, 'martensite_finish': m_f,
            'heat_transfer': rng.uniform(50.0, 85.0), 'preload': rng.uniform(2.0, 4.0),
            'length': rng.uniform(0.12, 0.25),
            'series_stiffness': stiffness(),
            'ambient_temperature': rng.uniform(20.0, 28.0),
            'noise_std': rng.uniform(0.003, 0.01),
        }
        overrides = {k: float(round(v, 4)) for k, v in overrides.items()}
        prefix = 'wire' if physics == 'cosine' else physics
        try:
            rating = (MAX_CURRENT if load_path == 'load_cell' else
                      wire_rating(preset(BASE_PRESETS[physics], **overrides), physics))
        except ValueError:
            continue
        if rating is None:
            continue
        if rating > MAX_CURRENT:          # else the overrides are as the draw made them
            overrides['max_current'] = rating
        wire = TrialWire(f'{prefix}_{seed}', overrides, seed, physics)
        try:
            low, high = force_span(wire.params, physics)
        except ValueError:
            continue
        if high - low >= MIN_SPAN and high <= MAX_TOP and answers(wire):
            return wire
    raise TrialError(f'no usable wire drawn in 100 tries from seed {seed}')


def rise_time(params: WireParams, physics: str, current: float, seconds: float,
              min_rise: float) -> float:
    """Return how long [s] a cold wire held at ``current`` takes to pull ``min_rise`` (inf)."""
    model = make_wire(physics, params)
    rest = settle(model, 0.0, 10.0)
    dt = 0.05
    for k in range(1, int(round(seconds / dt)) + 1):
        model.step(current, dt)
        if model.tension >= rest + min_rise:
            return k * dt
    return math.inf


def wire_rating(params: WireParams, physics: str = 'cosine',
                safety: SafetyConfig = SafetyConfig()) -> Optional[float]:
    """
    Return the wire's rated current [A]: MAX_CURRENT, or the least more that heats it enough.

    Enough is the premise of the rig's heating watch, as docs/safety.md
    derives its timeout: a cold wire held at the threshold
    (``heating_fraction`` of the rating) pulls ``heating_min_rise`` within
    ``heating_timeout / RISE_MARGIN`` (the datasheet wire ``flexinol_ht`` at
    0.4 A: 12.7 s of 13.3 s).  A real rig's rated current heats its wire well
    past A_f; a wire that 0.9 x 0.4 A leaves below its A_s under the preload
    (the force never moves, as on a slack wire) is rated higher, in
    ``RATING_STEP``.  None if even ``RATING_MAX`` is not enough.
    """
    fraction, bound = safety.heating_fraction, safety.heating_timeout / RISE_MARGIN
    steps = int(round((RATING_MAX - MAX_CURRENT) / RATING_STEP))
    for n in range(steps + 1):
        rating = round(MAX_CURRENT + n * RATING_STEP, 4)
        probe = replace(params, max_current=rating)
        if rise_time(probe, physics, fraction * rating, bound,
                     safety.heating_min_rise) <= bound:
            return rating
    return None


def answers(wire: TrialWire, safety: Optional[SafetyConfig] = None) -> bool:
    """
    Return whether the wire answers the rig's heating watch on excite's staircase.

    The watch (``sma_hw.safety``) runs from ``heating_fraction`` of the
    rated current; the staircase reaches it with its top stair, from the
    stair below (``STAIR_BELOW`` of the rating, 30 s).  Within
    ``heating_timeout`` of the top stair the force must rise more than
    ``heating_min_rise`` above the rest force, or the rig stops excite.  A
    wire can pass this and still be stopped later, by a PRS level that
    excite puts between the threshold and the top (``wire_rating`` rates a
    wire so that its threshold answers): ``run_trial`` raises ``TrialError``
    then.  ``safety``: the rig's rules, by default the defaults at the wire's
    rating.
    """
    safety = safety or wire.safety
    rating = safety.max_current
    model = make_wire(wire.physics, wire.params)
    rest = settle(model, 0.0, 10.0)
    settle(model, STAIR_BELOW * rating, 30.0)
    return settle(model, rating, safety.heating_timeout) > rest + safety.heating_min_rise


def force_span(params: WireParams, physics: str = 'cosine') -> Tuple[float, float]:
    """Return the settled force [N] at 0 A and at the rating (``params.max_current``) from cold."""
    wire = make_wire(physics, params)
    return settle(wire, 0.0, 10.0), settle(wire, params.max_current, 60.0)


def wire_trajectories(low: float, high: float) -> Dict[str, Trajectory]:
    """
    Return the demo's trajectory shapes inside this wire's range [low, high] N.

    The levels are the paper trajectories' (4..10 N on an 11.8 N rig) mapped
    onto ``REFERENCE_SPAN`` of this wire's span.
    """
    lo = low + REFERENCE_SPAN[0] * (high - low)
    hi = low + REFERENCE_SPAN[1] * (high - low)
    mid, amp = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def level(x: float) -> float:        # x in 0..1 across [lo, hi]
        return round(lo + x * (hi - lo), 3)
    hold, first, warm = 15.0, 8.0, 10.0
    levels = tuple(level(x) for x in (1 / 6, 2 / 3, 0.0, 1.0, 1 / 3, 5 / 6))
    # the 4 -> 8 -> 5 -> 6.5 N on an 11.8 N rig, 60 s each, mapped the same way
    long_holds = tuple(level(x) for x in HOLD_LEVELS)
    return {t.name: t for t in (
        Trajectory('steps', Waveform('steps', levels=levels, period=hold),
                   hold * len(levels), first),
        Trajectory('random_steps', Waveform('random_steps', offset=mid, amplitude=amp,
                                            period=hold, seed=3), hold * len(levels), first),
        Trajectory('sine_0.05Hz', Waveform('sine', offset=mid, amplitude=0.8 * amp,
                                           frequency=0.05), warm + 40.0, warm),
        Trajectory('triangle', Waveform('triangle', offset=mid, amplitude=0.8 * amp,
                                        frequency=0.05), warm + 40.0, warm),
        Trajectory('holds', Waveform('steps', levels=long_holds, period=HOLD_SECONDS),
                   HOLD_SECONDS * len(long_holds), first),
    )}


@dataclass
class Recording:
    """An experiment on the wire: force [N] and current [A] per sample, and its staircase."""

    force: np.ndarray
    current: np.ndarray      # current[k] is applied from sample k to k + 1
    period: float            # s
    staircase_samples: int
    log: List[str] = field(default_factory=list)

    def main_part(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the samples after the staircase (what identify's part:=auto keeps)."""
        k = self.staircase_samples
        return self.force[k:], self.current[k:]


def record(wire: TrialWire, seed: int, sample_rate: float = SAMPLE_RATE) -> Recording:
    """Run ``excite -p design:=auto`` (seed ``seed``) on the wire, paced by its samples."""
    plan = ExperimentPlan(design='auto', prs=PrsDesign(sample_rate=sample_rate, seed=seed),
                          staircase=StaircaseDesign(max_current=wire.max_current,
                                                    sample_rate=sample_rate),
                          max_current=wire.max_current)
    experiment = Experiment(plan)
    plant = wire.plant(seed=wire.seed * 1000 + seed)
    plant.start()
    period_ns = int(round(1e9 / sample_rate))
    forces: List[float] = []
    currents: List[float] = []
    log: List[str] = []
    k = 0
    while True:
        t = k * period_ns * 1e-9
        force = plant.sample(t)
        if plant.fault:
            raise TrialError(f'{wire.name}: the plant faulted while recording: {plant.fault}')
        experiment.on_force(k * period_ns, force)
        step = experiment.next_command()
        log += step.log
        if step.command is None:
            break
        forces.append(force)
        currents.append(plant.apply(step.command, t))
        experiment.on_current()
        k += 1
    return Recording(np.asarray(forces), np.asarray(currents), period_ns * 1e-9,
                     experiment.record.staircase_samples, log)


@dataclass
class TrialResult:
    """One wire: its range, the identification, and a score per controller and trajectory."""

    wire: TrialWire
    span: Tuple[float, float]
    comparison: Comparison
    scores: Dict[Tuple[str, str], Score]
    failures: Dict[Tuple[str, str], str]
    peak_current: float
    control_faults: int
    holds: Dict[str, List[Hold]] = field(default_factory=dict)   # per kind: the holds run


def trial_parameters(comparison: Comparison, kind: str, span: Tuple[float, float],
                     max_current: float = MAX_CURRENT) -> Dict[str, object]:
    """Return a controller's parameters: identify's file for ``kind``, the rig's limits."""
    return {**comparison.results[kind].model.file_parameters(POLES),
            'max_current': max_current, 'current_limits': [0.0, max_current],
            'reference_limits': [0.0, math.ceil(span[1] + 1.0)]}


def run_trial(wire: TrialWire, controllers: Sequence[str] = CONTROLLERS,
              trajectories: Optional[Sequence[str]] = None,
              overrides: Optional[Mapping[str, Mapping[str, object]]] = None) -> TrialResult:
    """
    Record, identify and control ``wire``; a controller that fails is a result, not an error.

    ``overrides``: controller parameters per kind over identify's file (a variant to try).
    """
    span = force_span(wire.params, wire.physics)
    fit, validation = record(wire, seed=0), record(wire, seed=1)
    force, current = fit.main_part()
    v_force, v_current = validation.main_part()
    comparison = compare(force, current, fit.period, 'auto',
                         validation_bag=(v_force, v_current, f'{wire.name} seed 1'))
    chosen = wire_trajectories(*span)
    names = list(trajectories or chosen)
    scores: Dict[Tuple[str, str], Score] = {}
    failures: Dict[Tuple[str, str], str] = {}
    hold_scores: Dict[str, List[Hold]] = {}
    peak, faults = 0.0, 0
    for kind in controllers:
        try:
            controller = LoopController.from_parameters(
                {**trial_parameters(comparison, kind, span, wire.max_current),
                 **(overrides or {}).get(kind, {})})
        except ValueError as exc:      # identify's model is unusable for this law
            failures.update({(kind, name): f'refused: {exc}' for name in names})
            continue
        for name in names:
            trajectory = chosen[name]
            plant = wire.plant(seed=wire.seed * 1000 + 7)
            run = run_loop(controller, plant, trajectory.waveform, trajectory.duration,
                           sample_rate=1.0 / fit.period)
            faults += run.control_faults
            if run.failure:
                failures[(kind, name)] = run.failure
            if len(run.trace):
                if name == 'holds':
                    hold_scores[kind] = holds(run.trace)
                peak = max(peak, float(np.max(run.trace.current)))
                scores[(kind, name)] = score(run.trace, wire.name, name, kind,
                                             trajectory.warmup)
    return TrialResult(wire, span, comparison, scores, failures, peak, faults, hold_scores)
