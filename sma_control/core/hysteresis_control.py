"""
Force control of a wire with memory: inverse feedforward plus a locally placed PI.

The paper schedules its PI on the frozen model at the measured force.  A
hysteretic wire has no such model (its force alone is not a state), but the
hysteresis model (``hysteresis.py``) has one at every sample: the thermal
state theta, the operator's memory and the branch it is on.  This law runs
that model alongside the wire, advanced every sample with the command this
law sent (the memory needs no extra topic), and uses it twice:

Feedback, gain scheduling generalised.  Near the present point the model is
``F[k+1] - F* = s (theta[k+1] - theta*)`` with theta[k+1] = alpha theta[k] +
(1 - alpha) p[k], i.e. the paper's first-order plant with a1 = -alpha and
b1 = s (1 - alpha) in newtons per unit of heating power p = v^2.  ``s`` is
the branch slope dF/dtheta in the direction of the error (a secant over
one grid interval, floored at ``slope_floor``: just after a reversal a
Preisach branch is flat, and 1/s would be an enormous gain).  kp and kI are
then placed as in ``gains.py``, every sample, and the incremental law of
``pi_law.py`` (saturation in amperes, no windup) advances in units of p.
While the reference moves (|dr/dt| above ``tracking_rate``) the poles are
``tracking_poles``, faster: tracking a moving reference on a hysteretic wire
is lost at the reversals, where the wire must cross its band, and a stiffer
loop starts the crossing sooner; after a step and during a hold the
reference is still and the poles are ``poles``, so steps and holds keep
their overshoot and ripple (docs/hysteresis-control.md).  The incremental
law makes the switch bumpless.

Feedforward through the inverse.  theta* is the thermal state at which the
model's branch from its present memory gives the target force, the
reference led by ``reference_lead`` seconds of its recent slope (a ramp is
followed, a step is not anticipated).  The power that takes theta a
fraction (1 - feedforward_pole) of the way to theta* in one sample, the
dynamic inverse of the thermal pole, is p_ff = theta + (1 -
feedforward_pole)(theta* - theta)/(1 - alpha); its change enters the
incremental law as the extra increment, as the tvp feedforward does.

Safety.  Every number of a sample is finite by construction for a valid
model (theta is a convex combination of bounded powers, theta* lies on the
grid), the gains are bounded by ``slope_floor`` and the validated poles,
and an increment that still overflows (an absurd force sample) is refused
by the PI law: 0 A, reset and the reason, as in ``controller.py``.
"""
import math
from collections import deque
from dataclasses import dataclass
from typing import Deque, Dict, Optional, Tuple

from sma_control.core.controller import ControlStep, validate_common_options
from sma_control.core.gains import PAPER_POLES, pole_placement_gains, validate_poles
from sma_control.core.hysteresis import HysteresisModel, HysteresisState, KIND
from sma_control.core.hysteresis import MODEL_ROWS
from sma_control.core.kind_schema import KindSchema, option_rows, ParamRow
from sma_control.core.model import INPUT_CURRENT_SQUARED, ModelUnits
from sma_control.core.pi_law import CurrentSaturation, IncrementalPI, PILawState

#: s: the reference slope for the lead is a secant over this window (robust to
#: a reference sample that arrives twice or late)
RATE_WINDOW = 0.25
#: largest reference_lead [s] and slope_floor [N per unit theta] accepted
MAX_LEAD = 60.0
MAX_SLOPE_FLOOR = 1.0e6
#: thermal time constants a reference must stand still before the gains are placed on
#: the model's steepest branch slope (docs/hysteresis-control.md#why-it-hunts)
HOLD_TAUS = 2.0
#: largest tracking_rate [N/s] accepted (a thousand newtons a second is no wire's)
MAX_TRACKING_RATE = 1.0e3


@dataclass(frozen=True)
class HysteresisControllerConfig:
    """The hysteresis model and the law's options; defaults as measured in docs/."""

    model: HysteresisModel
    poles: Tuple[float, float] = PAPER_POLES            # closed-loop lambda1, lambda2
    current_limits: Tuple[float, float] = (0.0, 0.4)    # A
    error_deadband: float = 0.0                         # N: no integral increment inside
    feedforward: bool = False                           # inverse feedforward on
    feedforward_pole: float = 0.95                      # theta -> theta* with this pole
    reference_lead: float = 1.0                         # s: target = r + lead * dr/dt
    lead_step: float = 0.1                              # N per sample: a larger change is a step
    slope_floor: float = 10.0                           # N per unit theta
    tracking_poles: Tuple[float, float] = (0.2, 0.3)    # poles while the reference moves
    tracking_rate: float = 0.02                         # N/s: |dr/dt| above this is moving

    kind = KIND

    def __post_init__(self) -> None:
        object.__setattr__(self, 'poles', tuple(float(p) for p in self.poles))
        object.__setattr__(self, 'tracking_poles', tuple(float(p) for p in self.tracking_poles))
        object.__setattr__(self, 'current_limits',
                           tuple(float(c) for c in self.current_limits))


def validate_hysteresis_config(config: HysteresisControllerConfig) -> Optional[str]:
    """Return why ``config`` cannot be used, or None."""
    model = config.model
    if not isinstance(model, HysteresisModel):
        return f'the hysteresis controller needs a hysteresis model, got {type(model).__name__}'
    reason = model.validate() or validate_poles(config.poles) or validate_common_options(config)
    if reason:
        return reason
    if not (_finite(config.feedforward_pole) and 0.0 <= config.feedforward_pole < 1.0):
        return f'feedforward_pole must be in [0, 1), got {config.feedforward_pole}'
    if not (_finite(config.reference_lead) and 0.0 <= config.reference_lead <= MAX_LEAD):
        return f'reference_lead must be in [0, {MAX_LEAD:g}] s, got {config.reference_lead}'
    if not (_finite(config.lead_step) and config.lead_step > 0.0):
        return f'lead_step must be a finite number > 0 N, got {config.lead_step}'
    if not (_finite(config.slope_floor) and 0.0 < config.slope_floor <= MAX_SLOPE_FLOOR):
        return (f'slope_floor must be in (0, {MAX_SLOPE_FLOOR:g}] N per unit of thermal '
                f'state, got {config.slope_floor}')
    reason = validate_poles(config.tracking_poles)
    if reason:
        return 'tracking_' + reason
    if not (_finite(config.tracking_rate) and 0.0 < config.tracking_rate <= MAX_TRACKING_RATE):
        return (f'tracking_rate must be in (0, {MAX_TRACKING_RATE:g}] N/s, '
                f'got {config.tracking_rate}')
    return None


#: the law's own options: the defaults are the fields of HysteresisControllerConfig, the
#: checks are validate_hysteresis_config's (its messages: docs/errors.md)
OPTION_ROWS = option_rows(HysteresisControllerConfig, {
    'feedforward_pole': dict(
        meaning='pole with which the feedforward moves the thermal state to the one the '
        'branch inverse asks for (0: in one sample)', constraints='0 <= pole < 1',
        value_range=(0.0, 1.0)),
    'reference_lead': dict(
        meaning='the feedforward aims at reference + lead * d(reference)/dt (a ramp is led, '
        'a step is not)', unit='s', value_range=(0.0, MAX_LEAD)),
    'lead_step': dict(
        meaning='a reference change larger than this in one sample is a step (no lead '
        'across it)', unit='N', constraints='> 0', value_range=(0.0, 1.0e3)),
    'slope_floor': dict(
        meaning='least branch slope dF/dtheta the gains are placed on (a branch is flat '
        'just after a reversal)', unit='N', constraints='> 0',
        value_range=(0.0, MAX_SLOPE_FLOOR)),
    'tracking_poles': dict(
        meaning='closed-loop poles while the reference moves (|d(reference)/dt| > '
        'tracking_rate); poles otherwise (steps, holds)', constraints='each in (0, 1)'),
    'tracking_rate': dict(
        meaning='a reference changing faster than this is moving (tracking_poles)',
        unit='N/s', constraints='> 0', value_range=(0.0, MAX_TRACKING_RATE)),
})


def power_scaling(model: HysteresisModel) -> ModelUnits:
    """
    Return the current <-> heating power map of ``model`` as the PI law's input scaling.

    p = ((I - current_offset) / current_scale)^2 is the tvp input map
    ``current_squared`` (written once, in ``model.py``).
    """
    return ModelUnits(current_offset=model.current_offset, current_scale=model.current_scale,
                      input=INPUT_CURRENT_SQUARED)


def kp_warning(config: HysteresisControllerConfig, reference_limits=None) -> Optional[str]:
    """Return a warning if kp <= 0 (poles faster than the thermal lag: at every reference)."""
    alpha = config.model.alpha
    l1, l2 = config.poles
    if alpha > l1 * l2:
        return None
    return (f'kp <= 0 at every operating point: the poles {list(config.poles)} are faster '
            f'than the thermal pole {alpha:.4g} (lambda1*lambda2 >= alpha)')


def gain_range(config: HysteresisControllerConfig, reference_limits=None) -> str:
    """Describe the law's gains: they follow the Preisach branch slope, so by its poles."""
    return (f'{config.kind} model: thermal pole {config.model.alpha:.4g}, poles '
            f'{list(config.poles)} (gains follow the branch slope)')


class HysteresisPI(PILawState):
    """
    The law of the module docstring: ``step(force, reference)`` once per force sample.

    Same interface as :class:`GainScheduledPI` (``step``, ``reset``,
    ``reconfigure``, ``command``), plus ``idle`` for samples answered
    without the law (the memory follows the current that flowed).
    """

    def __init__(self, config: HysteresisControllerConfig) -> None:
        reason = validate_hysteresis_config(config)
        if reason:
            raise ValueError(reason)
        self._install(config)
        self._state: HysteresisState = config.model.initial_state(0.0)
        self._pi = IncrementalPI(self._saturation, self._saturation.apply(0.0)[0])
        self._ff_prev = 0.0                          # feedforward already in the stored u
        self._references: Deque[float] = deque(maxlen=self._window + 1)
        self._last_reference: Optional[float] = None
        self._still = 0                              # samples the reference has stood still
        self._references_changed = False

    # -- configuration -------------------------------------------------------------
    def _install(self, config: HysteresisControllerConfig) -> None:
        self._config = config
        model = config.model
        self._model = model
        self._scaling = power_scaling(model)
        self._saturation = CurrentSaturation(self._scaling, config.current_limits)
        self._alpha = alpha = model.alpha
        self._ff_gain = (1.0 - config.feedforward_pole) / (1.0 - alpha)
        q = model.thresholds
        self._grid = (q[0], q[-1])
        self._delta = (q[-1] - q[0]) / (len(q) - 1)       # secant width: one interval
        self._ts = model.sample_time
        self._peak_slope = peak_branch_slope(model)
        self._hold_samples = max(1, int(round(HOLD_TAUS * model.tau / model.sample_time)))
        self._window = max(1, int(round(RATE_WINDOW / model.sample_time)))

    @property
    def peak_slope(self) -> float:
        """Return the steepest major-branch slope of the model [N per unit theta]."""
        return self._peak_slope

    @property
    def config(self) -> HysteresisControllerConfig:
        """Return the configuration in force."""
        return self._config

    @property
    def state(self) -> HysteresisState:
        """Return a copy of the model's memory (thermal state, turning points)."""
        return self._state.copy()

    @property
    def sample_time(self) -> float:
        """Return the model's sampling time [s] (one step of its memory per force sample)."""
        return self._ts

    # -- what the model says at the present memory ---------------------------------
    def model_force(self) -> float:
        """Return the model's force [N] at the present memory."""
        return self._model.force(self._state)

    def branch_slope(self, rising: bool, model_force: Optional[float] = None) -> float:
        """
        Return the secant slope dF/dtheta [N per unit] of the branch a move would follow.

        Over one grid interval from the present point, up if ``rising``, else
        down (0 where the grid ends); never negative, always finite.
        ``model_force``: the model's force now, if the caller has it.
        """
        model, state = self._model, self._state
        x = state.x
        lo, hi = self._grid
        to = min(x + self._delta, hi) if rising else max(x - self._delta, lo)
        width = abs(to - x)
        if not width > 0.0:
            return 0.0
        if model_force is None:
            model_force = model.force(state)
        change = model.branch_force(state, to) - model_force
        slope = (change if rising else -change) / width
        return slope if slope > 0.0 else 0.0

    def target_theta(self, force: float) -> float:
        """
        Return theta* where the branch from the memory reaches ``force`` [N].

        Beyond the grid's reach the answer is the grid end, or theta itself
        if it already lies further out (heating harder cannot be undone by
        the inverse).
        """
        model, state = self._model, self._state
        target = model.theta_for_force(state, force)
        theta = state.theta
        lo, hi = self._grid
        if target >= hi and theta > hi:
            return theta
        if target <= lo and theta < lo:
            return theta
        return target

    def feedforward_power(self, target_force: float) -> float:
        """Return p_ff: the power that moves theta toward theta* with ``feedforward_pole``."""
        theta = self._state.theta
        return theta + self._ff_gain * (self.target_theta(target_force) - theta)

    def _reference_rate(self, reference: float) -> float:
        """Return dr/dt [N/s]: a secant over RATE_WINDOW, 0 across a step."""
        refs = self._references
        self._references_changed = bool(refs) and reference != refs[-1]
        if refs and abs(reference - refs[-1]) > self._config.lead_step:
            refs.clear()
        refs.append(reference)
        if len(refs) < 2:
            return 0.0
        return (refs[-1] - refs[0]) / ((len(refs) - 1) * self._ts)

    # -- the per-sample path -------------------------------------------------------
    def step(self, force: float, reference: float) -> ControlStep:
        """
        Compute the command [A] from a force sample and the reference [N].

        The model's memory then advances with that command.  If the sample's
        arithmetic is not finite, return 0 A with ``fault`` saying why, and
        reset (the memory still advances, with the 0 A sent).
        """
        if not (math.isfinite(force) and math.isfinite(reference)):
            raise ValueError(f'force and reference must be finite, got {force}, {reference}')
        config = self._config
        state = self._state
        error = reference - force
        theta = state.theta
        model_force = self._model.force(state)
        slope = self.branch_slope(error >= 0.0, model_force)
        alpha = self._alpha
        rate = self._reference_rate(reference)
        moving = abs(rate) > config.tracking_rate
        poles = config.tracking_poles if moving else config.poles
        if moving or self._references_changed:
            self._still = 0
        elif self._still < self._hold_samples:
            self._still += 1
        floor = config.slope_floor
        if self._still >= self._hold_samples and self._peak_slope > floor:
            floor = self._peak_slope
        s = slope if slope > floor else floor
        kp, ki = pole_placement_gains(-alpha, s * (1.0 - alpha), poles)
        extra = ff = 0.0
        if config.feedforward:
            ff = self.feedforward_power(reference + config.reference_lead * rate)
            extra = ff - self._ff_prev
        result = self._pi.step(error, kp, ki, integrate=not abs(error) < config.error_deadband,
                               extra=extra)
        if result is None:
            return self._fault(force, reference, error, theta, kp, ki, slope, model_force, ff)
        self._ff_prev = ff
        self._last_reference = reference
        command = result[1]
        self._model.step(state, command)
        return ControlStep(command, error, theta, -alpha, kp, ki, result[2],
                           theta=theta, slope=slope, model_force=model_force)

    def _fault(self, force: float, reference: float, error: float, theta: float, kp: float,
               ki: float, slope: float, model_force: float, ff: float) -> ControlStep:
        """Reset, advance the memory with 0 A, and return the 0 A step of a faulty sample."""
        what = 'the PI increment overflows'
        for name, value in (('kp', kp), ('feedforward power', ff)):
            if not math.isfinite(value):
                what = f'{name} = {value}'
                break
        self.reset(0.0)
        self._model.step(self._state, 0.0)
        reason = (f'non-finite control law at force {force:.6g} N, reference '
                  f'{reference:.6g} N ({what}): 0 A, state reset')
        return ControlStep(0.0, error, theta, -self._alpha, kp, ki, False, reason,
                           theta=theta, slope=slope, model_force=model_force)

    def idle(self, samples: int = 1, current: float = 0.0) -> None:
        """
        Advance the memory over ``samples`` samples of ``current`` [A] sent without the law.

        The node calls it for samples it answers itself (0 A before the first
        reference, while disabled, after a force timeout), so the model
        cools as the wire does.  At most a settling time's worth is stepped:
        after that the thermal state has converged and more changes nothing.
        """
        current = self._saturation.clamp_current(float(current))
        settle = int(10.0 * self._model.tau / self._ts) + 1
        for _ in range(min(int(samples), settle)):
            self._model.step(self._state, current)

    def reset(self, command: float = 0.0) -> None:
        """
        Restart the PI from ``command`` [A] (clamped to the limits), forgetting the error.

        The model's memory is kept (the wire did not forget its history).
        With feedforward on, the next step adds the full feedforward power.
        """
        u = self._scaling.current_to_u(self._saturation.clamp_current(float(command)))
        self._pi.reset(self._saturation.apply(u)[0])
        self._ff_prev = 0.0
        self._references.clear()
        self._last_reference = None
        self._still = 0

    def resume(self, command: float, last_error: Optional[float],
               last_reference: Optional[float]) -> None:
        """
        Continue from another controller's state (a bumpless switch of kind).

        The PI continues from ``command`` [A] and ``last_error`` [N]; the
        memory is the model settled at ``command`` on its heating branch
        (what it last did is not known); the feedforward at
        ``last_reference`` counts as already applied.
        """
        self._state = self._model.initial_state(self._saturation.clamp_current(command))
        self.reset(command)
        self._pi.e_prev = last_error
        self._hold_feedforward(last_reference)

    def reconfigure(self, config: HysteresisControllerConfig) -> None:
        """
        Switch to ``config`` keeping the state: the command continues from where it is.

        A new model takes over the thermal state and the branch the old
        memory was on.  Raises ValueError (and changes nothing) if ``config``
        is invalid.
        """
        reason = validate_hysteresis_config(config)
        if reason:
            raise ValueError(reason)
        current = self.command
        old = self._config
        self._install(config)
        if config.model != old.model:
            self._state = carry_memory(old.model, self._state, config.model)
        self._pi.saturation = self._saturation
        self._pi.u = self._saturation.apply(self._scaling.current_to_u(current))[0]
        self._references = deque(self._references, maxlen=self._window + 1)
        if _feedforward_options(config) != _feedforward_options(old):
            self._hold_feedforward(self._last_reference)

    def _hold_feedforward(self, reference: Optional[float]) -> None:
        # The stored u already holds whatever feedforward was applied: count the
        # feedforward at the last reference as held, so a change of options moves
        # nothing and only later reference changes act through it.
        self._ff_prev = 0.0
        if self._config.feedforward and reference is not None:
            ff = self.feedforward_power(reference)
            self._ff_prev = ff if math.isfinite(ff) else 0.0
        self._last_reference = reference

    def model_status(self) -> Dict[str, str]:
        """Return the model's state for diagnostics (values as text)."""
        state = self._state
        return {
            'model kind': KIND,
            'thermal state': f'{state.theta:.6g}',
            'model force [N]': f'{self.model_force():.6g}',
            'branch': 'heating' if state.rising else 'cooling',
            'turning points': str(len(state.points) - 1),
        }


def peak_branch_slope(model: HysteresisModel) -> float:
    """
    Return the steepest secant slope [N per unit theta] of the model's major branches.

    Secants over one grid interval, as ``HysteresisPI.branch_slope``, along
    the heating branch from cold and the cooling branch from hot.  The law
    places its gains on at least this slope: the identified model says
    nothing about how steep the wire answers a reversal (a Preisach branch
    starts flat there), so the loop gain is bounded by the steepest
    response the data show (docs/hysteresis-control.md#why-it-hunts).
    """
    q = model.thresholds
    peak = 0.0
    for heating in (True, False):
        forces = [model.force(model.initial_state(model.steady_current(x), heating=heating))
                  for x in q]
        for i in range(len(q) - 1):
            slope = (forces[i + 1] - forces[i]) / (q[i + 1] - q[i])
            if math.isfinite(slope) and slope > peak:
                peak = slope
    return peak if peak <= MAX_SLOPE_FLOOR else MAX_SLOPE_FLOOR


def carry_memory(old: HysteresisModel, state: HysteresisState,
                 new: HysteresisModel) -> HysteresisState:
    """
    Return ``new``'s memory for a wire that ``old`` described as ``state``.

    A Preisach memory is its sequence of dominant extrema (wiping-out), so
    the new model replays them from rest: each turning point, then the
    present thermal state, carried through the current it stands for (the
    models may scale current differently).  The same model gets its own
    memory back; another grid gets the nearest it can hold.
    """
    def carried(theta: float) -> float:
        return new.power(old.steady_current(theta))

    memory = new.initial_state(0.0)
    for point in list(state.points[1:]) + [state.x]:
        new.move_to(memory, carried(point))
    new.move_to(memory, carried(state.theta))
    return memory


def _feedforward_options(config: HysteresisControllerConfig) -> tuple:
    """Return what the feedforward power depends on (besides the state and reference)."""
    return (config.model, config.feedforward, config.feedforward_pole, config.reference_lead,
            config.lead_step)


def _finite(value) -> bool:
    try:
        return math.isfinite(value)
    except TypeError:
        return False


#: the hysteresis kind (``controller_kinds.REGISTRY``)
HYSTERESIS = KindSchema(
    name=KIND, model=HysteresisModel, config=HysteresisControllerConfig, law=HysteresisPI,
    validate=validate_hysteresis_config,
    range_check=lambda config, reference_limits: None,     # bounded by its own construction
    kp_warning=kp_warning, gain_range=gain_range, model_rows=MODEL_ROWS,
    feedforward=ParamRow('feedforward', False,
                         "the inverse feedforward through the model's memory (inside the "
                         'saturation)'),
    option_rows=OPTION_ROWS, state_fields=('theta', 'slope', 'model_force'),
    # the law is its inverse feedforward plus the local PI: identify writes it on
    file_feedforward=True)
