"""
A wire the package was never tuned on, from recording to control, in one process.

Why: the presets are what the defaults were chosen on; a user's wire is not
one of them.  A trial draws a plausible hysteretic wire (``random_wire``:
the datasheet wire with its transformation temperatures, heat loss,
preload, length and stiffness drawn from ranges a bought wire and rig can
have), then does what a user does, with the package's own code and
defaults, only without DDS:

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
from dataclasses import dataclass, field
import math
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from sma_control.core.gains import PAPER_POLES
from sma_control.ident.experiment import Experiment, ExperimentPlan
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.model_fits import Comparison, compare
from sma_control.report import Score, score
from sma_control.trajectories import Trajectory, Waveform
from sma_hw.plant.characterize import settle
from sma_hw.plant.params import WireParams
from sma_hw.plant.presets import preset
from sma_hw.plant.wire import SmaWire
from sma_loop.engine import LoopController, run_loop, SAMPLE_RATE, WirePlant

#: the preset a trial wire is drawn around (the datasheet wire: wide hysteresis)
BASE_PRESET = 'flexinol_ht'
#: A, the rated current of every trial wire (the datasheet's for 0.008 in, as the presets)
MAX_CURRENT = 0.4
#: N, the least force a trial wire must add to its preload at MAX_CURRENT (else it is redrawn)
MIN_SPAN = 3.0
#: N, the most a trial wire may pull at MAX_CURRENT: 13 N leaves room under the rig's
#: default overload limit (``SafetyConfig.max_force``, 15 N) for noise and overshoot
MAX_TOP = 13.0
#: the share of the wire's span the references stay in: clear of the preload and the top
REFERENCE_SPAN = (0.2, 0.8)
#: closed-loop poles of every law: what identify writes unless told otherwise
POLES: Tuple[float, float] = PAPER_POLES
#: the kinds whose controllers a trial runs
CONTROLLERS = ('linear', 'tvp', 'hysteresis')


class TrialError(RuntimeError):
    """A trial could not be run to the end (the plant faulted, the design failed)."""


@dataclass(frozen=True)
class TrialWire:
    """One wire: WireParams overrides of the base preset, and the seed of its noise."""

    name: str
    overrides: Mapping[str, float]
    seed: int = 0

    @property
    def params(self) -> WireParams:
        """Return the wire's physical constants."""
        return preset(BASE_PRESET, **dict(self.overrides))


def random_wire(seed: int) -> TrialWire:
    """
    Draw a plausible hysteretic wire (seeded), redrawing until it is usable.

    Usable: a valid parameter set whose force at ``MAX_CURRENT`` (heating
    branch, settled) exceeds its preload by ``MIN_SPAN`` and stays below
    ``MAX_TOP``.
    """
    rng = np.random.default_rng(seed)
    for _ in range(100):
        a_s = rng.uniform(78.0, 95.0)
        m_s = a_s - rng.uniform(12.0, 30.0)
        m_f = m_s - rng.uniform(6.0, 16.0)
        overrides = {
            'austenite_start': a_s, 'austenite_finish': a_s + rng.uniform(6.0, 16.0),
            'martensite_start': m_s, 'martensite_finish': m_f,
            'heat_transfer': rng.uniform(50.0, 85.0), 'preload': rng.uniform(2.0, 4.0),
            'length': rng.uniform(0.12, 0.25), 'series_stiffness': rng.uniform(1.2e5, 4e5),
            'ambient_temperature': rng.uniform(20.0, 28.0),
            'noise_std': rng.uniform(0.003, 0.01),
        }
        overrides = {k: float(round(v, 4)) for k, v in overrides.items()}
        wire = TrialWire(f'wire_{seed}', overrides, seed)
        try:
            low, high = force_span(wire.params)
        except ValueError:
            continue
        if high - low >= MIN_SPAN and high <= MAX_TOP:
            return wire
    raise TrialError(f'no usable wire drawn in 100 tries from seed {seed}')


def force_span(params: WireParams) -> Tuple[float, float]:
    """Return the settled force [N] at 0 A and at ``MAX_CURRENT`` from cold (heating branch)."""
    wire = SmaWire(params)
    return settle(wire, 0.0, 10.0), settle(wire, MAX_CURRENT, 60.0)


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
    return {t.name: t for t in (
        Trajectory('steps', Waveform('steps', levels=levels, period=hold),
                   hold * len(levels), first),
        Trajectory('random_steps', Waveform('random_steps', offset=mid, amplitude=amp,
                                            period=hold, seed=3), hold * len(levels), first),
        Trajectory('sine_0.05Hz', Waveform('sine', offset=mid, amplitude=0.8 * amp,
                                           frequency=0.05), warm + 40.0, warm),
        Trajectory('triangle', Waveform('triangle', offset=mid, amplitude=0.8 * amp,
                                        frequency=0.05), warm + 40.0, warm),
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
                          max_current=MAX_CURRENT)
    experiment = Experiment(plan)
    plant = WirePlant(BASE_PRESET, seed=wire.seed * 1000 + seed, overrides=wire.overrides)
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


def trial_parameters(comparison: Comparison, kind: str,
                     span: Tuple[float, float]) -> Dict[str, object]:
    """Return a controller's parameters: identify's file for ``kind``, the rig's limits."""
    return {**comparison.results[kind].model.file_parameters(POLES),
            'max_current': MAX_CURRENT, 'current_limits': [0.0, MAX_CURRENT],
            'reference_limits': [0.0, math.ceil(span[1] + 1.0)]}


def run_trial(wire: TrialWire, controllers: Sequence[str] = CONTROLLERS,
              trajectories: Optional[Sequence[str]] = None,
              overrides: Optional[Mapping[str, Mapping[str, object]]] = None) -> TrialResult:
    """
    Record, identify and control ``wire``; a controller that fails is a result, not an error.

    ``overrides``: controller parameters per kind over identify's file (a variant to try).
    """
    span = force_span(wire.params)
    fit, validation = record(wire, seed=0), record(wire, seed=1)
    force, current = fit.main_part()
    v_force, v_current = validation.main_part()
    comparison = compare(force, current, fit.period, 'auto',
                         validation_bag=(v_force, v_current, f'{wire.name} seed 1'))
    chosen = wire_trajectories(*span)
    names = list(trajectories or chosen)
    scores: Dict[Tuple[str, str], Score] = {}
    failures: Dict[Tuple[str, str], str] = {}
    peak, faults = 0.0, 0
    for kind in controllers:
        try:
            controller = LoopController.from_parameters(
                {**trial_parameters(comparison, kind, span),
                 **(overrides or {}).get(kind, {})})
        except ValueError as exc:      # identify's model is unusable for this law
            failures.update({(kind, name): f'refused: {exc}' for name in names})
            continue
        for name in names:
            trajectory = chosen[name]
            plant = WirePlant(BASE_PRESET, seed=wire.seed * 1000 + 7, overrides=wire.overrides)
            run = run_loop(controller, plant, trajectory.waveform, trajectory.duration,
                           sample_rate=1.0 / fit.period)
            faults += run.control_faults
            if run.failure:
                failures[(kind, name)] = run.failure
            if len(run.trace):
                peak = max(peak, float(np.max(run.trace.current)))
                scores[(kind, name)] = score(run.trace, wire.name, name, kind,
                                             trajectory.warmup)
    return TrialResult(wire, span, comparison, scores, failures, peak, faults)
