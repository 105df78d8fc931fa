"""
The closed loop in one process: the controller's core around a plant, sample by sample.

Why: over DDS every sample is a round trip between two nodes (about a
millisecond here), while the control core takes microseconds and the
simulated wire some tens of them; in one process a sweep of a hundred
candidate controllers takes seconds.  Pure python (no rclpy): the
controller's core exactly as the ``controller`` node runs it (its
``InputSupervisor`` around the law of either kind), the simulated wire and
the safety rules ``sim_plant`` runs (``sma_hw``), the reference of
``sma_control.trajectories``.

Timing is the nodes' in a lockstep run (``sma_loop.lockstep``):

* sample k is taken at t_k = k·T (T = 1/sample_rate, counted in integer
  nanoseconds as ``sim_plant`` counts them), the controller answers it at
  once, and the plant applies that command from t_k until t_{k+1}: the
  command computed from y[k] acts on y[k+1];
* the reference node's timer ticks on simulated time every 1/reference_rate
  from one period after the start (its timer is created at 0 s), its
  trajectory time starts at its first tick, and the value of a tick at t_j
  reaches the controller for sample j+1 (the controller has answered sample
  j by the time the reference node takes the clock of t_j);
* every force sample, and every reference when it arrives, passes through
  the node's own ``InputSupervisor``: before the first reference 0 A (a
  model with memory follows that 0 A), the reference clamped to
  ``reference_limits``, a non-finite computation answered with 0 A.  The
  supervisor's force watchdog is not ticked: samples come every period, so
  it could never time out.

A run stops early, with the reason, when the plant faults (an overload,
heating without effect, a non-finite or runaway force: a candidate that
diverges) or the control law cannot compute; that is a result, not an
exception.
"""
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Mapping, Optional, Tuple, TYPE_CHECKING

from sma_control.core.controller_kinds import AnyConfig
from sma_control.core.parameters import parse
from sma_control.core.supervisor import InputSupervisor, SupervisorConfig
from sma_control.core.wire_model import WireModel
from sma_control.report import Trace
from sma_control.trajectories import Waveform
from sma_hw.backends import SimulatedRig
from sma_hw.plant.families import family_of
from sma_hw.plant.faults import FaultSpec
from sma_hw.plant.presets import preset
from sma_hw.rig_rules import RigRules
from sma_hw.safety import SafetyConfig, SafetySupervisor

if TYPE_CHECKING:                      # a run's bag, only when one is asked for
    from sma_loop.run_bag import RunBag

#: sim_plant's and reference's default rates [Hz]
SAMPLE_RATE = 20.0
REFERENCE_RATE = 20.0


class Plant(ABC):
    """What the loop drives: a force to sample and a current to apply, in SI units."""

    #: non-empty once the plant has faulted: the run cannot go on
    fault: str = ''

    @abstractmethod
    def start(self) -> None:
        """Begin at rest with 0 A applied at t = 0."""

    @abstractmethod
    def sample(self, t: float) -> float:
        """Return the force [N] at ``t`` [s], the held current applied since the last call."""

    @abstractmethod
    def apply(self, current: float, t: float) -> float:
        """Apply ``current`` [A] from ``t`` on; return the current that flows."""


class WirePlant(Plant):
    """
    The simulated wire as ``sim_plant`` runs it: its backend behind the rig's rules.

    The rules are the rig node's own (``sma_hw.rig_rules.RigRules``): 0 A
    at activation, then per sample the watchdog, the load cell and the
    supervisor's per-sample check (``check_sample``: overload, saturation,
    heating without effect), and per command the supervisor's limits before
    the backend.  The preset names the physics family
    (``sma_hw.plant.families``): ``WirePlant('bias_spring')`` is a sublayer
    wire.
    """

    def __init__(self, preset_name: str = 'paper_rig', seed: int = 0,
                 overrides: Optional[Mapping[str, float]] = None,
                 safety: SafetyConfig = SafetyConfig(),
                 fault: FaultSpec = FaultSpec()) -> None:
        self.params = preset(preset_name, **dict(overrides or {}))
        self.physics = family_of(preset_name)     # a preset names its physics family
        self.name = preset_name
        self.seed = int(seed)
        self.safety = safety
        self.injected = fault           # sim_plant's fault:=, fault_at:=
        self.fault = ''

    def start(self) -> None:
        """Open a cold wire and apply 0 A at t = 0 (the node's activation)."""
        self.rig = SimulatedRig(self.params, seed=self.seed, name=self.name,
                                fault=self.injected, physics=self.physics)
        self.rig.open()
        self.rules = RigRules(self.rig, self.safety)
        self.rules.zero(0.0)
        self.rules.activate()
        self.supervisor = self.rules.supervisor
        self._sample, self._command = self.rules.sample, self.rules.command
        self.fault = ''

    @property
    def current(self) -> float:
        """Return the current [A] the wire is held at."""
        return self.rules.applied

    def sample(self, t: float) -> float:
        """Integrate to ``t``, read the load cell; a fault (overload, heating) latches 0 A."""
        force = self._sample(t).force
        self.fault = self.supervisor.fault
        return force

    def apply(self, current: float, t: float) -> float:
        """Limit ``current`` as the rig does, then hold it from ``t``."""
        return self._command(current, t)


class ModelPlant(Plant):
    """
    A controller file's own model as the plant, one model step per sample.

    The model's sampling time must be the loop's (a file from ``identify``
    says its rate).  The rig's safety rules apply as on the wire: currents
    in [0, max_current]; a force above ``max_force``, at or below 0 N (the
    load cell's lower rail, a slack wire) or not finite is a fault: the
    model has left the range it was identified on; so is heating without
    effect (the rig's per-sample check, ``check_sample``).  The model is any
    ``WireModel`` (a tvp model's state is its output, a hysteresis model's
    its memory), started settled at 0 A.
    """

    def __init__(self, model: WireModel, safety: SafetyConfig = SafetyConfig()) -> None:
        self.model = model
        self.safety = safety
        self.fault = ''

    def start(self) -> None:
        """Rest state, 0 A."""
        self.supervisor = SafetySupervisor(self.safety)
        self.state = self.model.initial_state(0.0)
        self.current = 0.0
        self._stepped = False
        self.fault = ''

    def sample(self, t: float) -> float:
        """Advance one sample with the held current (none before the first) and read."""
        if self._stepped:
            force = self.model.step(self.state, self.current)
        else:
            force = self.model.force(self.state)
        self._stepped = True
        if not math.isfinite(force) or force <= 0.0:
            self.fault = f'the model diverged: force {force:.6g} N'
            self.current = 0.0
        elif self.supervisor.check_sample(force, False, self.current, t):
            self.fault = self.supervisor.fault
            self.current = 0.0
        return force

    def apply(self, current: float, t: float) -> float:
        """Limit ``current`` to [0, max_current] (0 A once faulted) and hold it."""
        self.current = self.supervisor.command(current, t).current
        return self.current


@dataclass(frozen=True)
class LoopController:
    """The controller side of a run: the law's configuration and the node's input limits."""

    config: AnyConfig
    supervisor: SupervisorConfig = SupervisorConfig()

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'LoopController':
        """Build from controller parameters (dotted names); ValueError gives the node's reason."""
        parsed = parse(values)
        if isinstance(parsed, str):
            raise ValueError(parsed)
        return cls(parsed.law, parsed.limits)

    @property
    def reference_limits(self) -> Tuple[float, float]:
        """Return the node's reference_limits [N]."""
        return self.supervisor.reference_limits


@dataclass
class LoopResult:
    """One run: the trace from the first reference on, and why it stopped early ('' if not)."""

    trace: Trace
    samples: int                 # samples simulated, including those before the first reference
    failure: str = ''
    control_faults: int = 0      # samples whose control law did not compute (0 A given)
    extra: Dict[str, Any] = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        """Return True if the run reached its duration."""
        return not self.failure


def run_loop(controller: LoopController, plant: Plant, waveform: Waveform, duration: float,
             sample_rate: float = SAMPLE_RATE,
             reference_rate: float = REFERENCE_RATE, bag: Optional['RunBag'] = None) -> LoopResult:
    """
    Run ``duration`` s of simulated time: samples up to the first stamped at or after it.

    ``bag`` (a ``sma_loop.run_bag.RunBag``) gets every sample and reference as
    the nodes would publish them.
    """
    if not (sample_rate > 0.0 and reference_rate > 0.0 and duration >= 0.0):
        raise ValueError(f'rates must be > 0 Hz and duration >= 0 s, got {sample_rate}, '
                         f'{reference_rate}, {duration}')
    period_ns = int(round(1e9 / sample_rate))            # as sim_plant counts
    tick_ns = int(float(1.0 / reference_rate) * 1e9)     # as rclpy's timer counts
    supervisor = InputSupervisor(controller.config, controller.supervisor)
    answer, take_reference = supervisor.force_sample, supervisor.reference
    value = waveform.value
    plant.start()
    sample, apply = plant.sample, plant.apply
    times: List[float] = []
    refs: List[float] = []
    forces: List[float] = []
    currents: List[float] = []
    published: Optional[float] = None      # the reference node's last tick, seen next sample
    next_tick = tick_ns
    start_ns: Optional[int] = None
    failure = ''
    current = 0.0
    k = 0
    while True:
        ns = k * period_ns
        t = ns * 1e-9
        if published is not None:                      # delivered before this sample
            take_reference(published)
            published = None
        force = sample(t)
        if plant.fault:
            failure = plant.fault
            break
        sec, nanosec = divmod(ns, 1_000_000_000)
        stamp = sec + nanosec * 1e-9                   # as the nodes read a stamp
        row = answer(force, stamp)
        if row is not None:                            # else no command: the current holds
            current = apply(row.command, t)
            reference = row.reference
            if reference == reference:                 # a reference: the trace's rows
                times.append(stamp)
                refs.append(reference)
                forces.append(force)
                currents.append(current)
        if bag is not None:
            bag.sample(ns, force, row, current)
        if supervisor.notes:
            supervisor.drain_notes()
        if ns >= next_tick:                            # the reference node's timer
            if start_ns is None:
                start_ns = ns
            published = value((ns - start_ns) * 1e-9)
            if bag is not None:
                bag.reference(ns, published)
            next_tick += tick_ns
            if next_tick < ns:
                next_tick += (1 + (ns - next_tick - 1) // tick_ns) * tick_ns
        k += 1
        if stamp >= duration:
            break
    faults = supervisor.counts['faults']
    return LoopResult(Trace(times, refs, forces, currents), k, failure, faults)
