"""
Gain-scheduled PI: the paper's controller, one force sample in, one current out.

Every sample the model is frozen at the newest measured output (chi = sqrt(y)),
the PI gains are placed for that frozen model (``gains``), and the
incremental law (``pi_law``) advances one step with saturation in amperes.
A linear (fixed-gain) PI is the same class with ``model.a1`` of length one.

A sample whose arithmetic is not finite (a force far outside the operating
range, which validation cannot bound) gives 0 A, a reset, and the reason:
the next sample that computes finitely resumes from 0 A (docs/safety.md).
"""
import math
from dataclasses import dataclass
from typing import NamedTuple, Optional, Tuple

from sma_control.core.gains import PAPER_POLES, pole_placement_gains, validate_design
from sma_control.core.kind_schema import KindSchema, ParamRow
from sma_control.core.model import MODEL_ROWS, polyval, TvpModel
from sma_control.core.operating_range import (gain_range, kp_warning_over,
                                              validate_operating_range)
from sma_control.core.pi_law import CurrentSaturation, IncrementalPI, PILawState


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the control law needs; the defaults are the paper's choices."""

    model: TvpModel
    poles: Tuple[float, float] = PAPER_POLES            # closed-loop lambda1, lambda2
    current_limits: Tuple[float, float] = (0.0, 0.4)    # A
    error_deadband: float = 0.0                         # N; 0: the paper's law exactly
    feedforward: bool = False                           # model steady-state current

    kind = 'tvp'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'poles', tuple(float(p) for p in self.poles))
        object.__setattr__(self, 'current_limits',
                           tuple(float(c) for c in self.current_limits))


class ControlStep(NamedTuple):
    """
    The result of one sample (gains in model units, see ``model.py``).

    A named tuple, not a frozen dataclass: one is built every sample, and
    this costs a quarter as much (0.3 against 1.3 us).
    """

    command: float    # A, inside current_limits (0 A exactly on a fault)
    error: float      # N, reference - force
    chi: float        # scheduling variable sqrt(max(y, 0))
    a1: float         # frozen-model a1(chi)
    kp: float
    ki: float
    saturated: bool   # the law asked for a current outside current_limits
    fault: Optional[str] = None   # why this sample's arithmetic was not finite (state reset)
    theta: float = math.nan        # hysteresis kind: thermal state of the model
    slope: float = math.nan        # hysteresis kind: branch slope dF/dtheta [N per unit]
    model_force: float = math.nan  # hysteresis kind: the model's force [N] at its memory


def validate_config(config: ControllerConfig) -> Optional[str]:
    """Return why ``config`` cannot be used, or None."""
    reason = config.model.validate()
    if reason:
        return reason
    reason = validate_design(config.model.b1, config.poles)
    if reason:
        return reason
    return validate_common_options(config)


def validate_common_options(config) -> Optional[str]:
    """Return why the options every controller kind shares are unusable, or None."""
    limits = config.current_limits
    if len(limits) != 2 or not all(math.isfinite(c) for c in limits):
        return f'current_limits must be two finite numbers [min, max] A, got {list(limits)}'
    if not limits[0] < limits[1]:
        return f'current_limits must have min < max, got {list(limits)}'
    if not math.isfinite(config.error_deadband) or config.error_deadband < 0.0:
        return f'error_deadband must be a finite number >= 0 N, got {config.error_deadband}'
    if not isinstance(config.feedforward, bool):
        return f'feedforward must be true or false, got {config.feedforward!r}'
    return None


class GainScheduledPI(PILawState):
    """
    The controller: ``step(force, reference)`` once per force sample.

    State is kept across ``reconfigure`` (new gains, model, limits) so that a
    change at run time is bumpless: the next command continues from the last.
    """

    def __init__(self, config: ControllerConfig) -> None:
        reason = validate_config(config)
        if reason:
            raise ValueError(reason)
        self._install(config)
        self._pi = IncrementalPI(self._saturation, self._saturation.apply(0.0)[0])
        self._ff_prev = 0.0                          # feedforward already in the stored u
        self._last_reference: Optional[float] = None  # N, since the last reset

    @property
    def config(self) -> ControllerConfig:
        """Return the configuration in force."""
        return self._config

    def _install(self, config: ControllerConfig) -> None:
        # Cache everything the per-sample path needs as plain floats.
        self._config = config
        model = config.model
        self._model = model
        self._units = model.units
        self._saturation = CurrentSaturation(model.units, config.current_limits)
        self._force_offset = model.units.force_offset
        self._force_scale = model.units.force_scale
        self._a1 = model.a1
        self._b1 = model.b1
        self._poles = config.poles
        self._deadband = config.error_deadband
        self._feedforward = config.feedforward

    def step(self, force: float, reference: float) -> ControlStep:
        """
        Compute the command [A] from a force sample and the reference [N].

        If the sample's arithmetic is not finite, return 0 A with ``fault``
        saying why, and reset (the next step starts from 0 A).
        """
        if not (math.isfinite(force) and math.isfinite(reference)):
            raise ValueError(f'force and reference must be finite, got {force}, {reference}')
        scale = self._force_scale
        y = (force - self._force_offset) / scale
        error = reference - force
        e = error / scale
        chi = math.sqrt(y) if y > 0.0 else 0.0
        a1 = polyval(self._a1, chi)
        kp, ki = pole_placement_gains(a1, self._b1, self._poles)
        extra = ff = 0.0
        if self._feedforward:
            ff = self._model.steady_state_u((reference - self._force_offset) / scale)
            extra = ff - self._ff_prev
        result = self._pi.step(e, kp, ki, integrate=not abs(error) < self._deadband,
                               extra=extra)
        if result is None:
            return self._fault(force, reference, error, chi, a1, kp, ki, y, e, ff)
        self._ff_prev = ff
        self._last_reference = reference
        return ControlStep(result[1], error, chi, a1, kp, ki, result[2])

    def _fault(self, force: float, reference: float, error: float, chi: float, a1: float,
               kp: float, ki: float, y: float, e: float, ff: float) -> ControlStep:
        """Reset and return the 0 A step of a sample whose arithmetic is not finite."""
        what = 'the PI increment overflows'
        for name, value in (('model output y', y), ('error e', e), ('a1(chi)', a1),
                            ('kp', kp), ('feedforward input', ff)):
            if not math.isfinite(value):
                what = f'{name} = {value}'
                break
        self.reset(0.0)
        reason = (f'non-finite control law at force {force:.6g} N, reference '
                  f'{reference:.6g} N ({what}): 0 A, state reset')
        return ControlStep(0.0, error, chi, a1, kp, ki, False, reason)

    def reset(self, command: float = 0.0) -> None:
        """
        Restart from ``command`` [A] (clamped to the limits), forgetting the error.

        With feedforward on, the next step adds the full feedforward current
        on top of ``command``.
        """
        u = self._units.current_to_u(self._saturation.clamp_current(float(command)))
        self._pi.reset(self._saturation.apply(u)[0])
        self._ff_prev = 0.0
        self._last_reference = None

    @property
    def last_error(self) -> Optional[float]:
        """Return the last error [N], None right after a reset."""
        e_prev = self._pi.e_prev
        return None if e_prev is None else e_prev * self._force_scale

    def resume(self, command: float, last_error: Optional[float],
               last_reference: Optional[float]) -> None:
        """
        Continue from another controller's state (a bumpless switch of kind).

        The PI continues from ``command`` [A] and ``last_error`` [N]; the
        feedforward at ``last_reference`` counts as already applied.
        """
        self.reset(command)
        if last_error is not None:
            self._pi.e_prev = last_error / self._force_scale
        self._last_reference = last_reference
        if self._feedforward and last_reference is not None:
            ff = self._model.steady_state_u(self._units.force_to_y(last_reference))
            self._ff_prev = ff if math.isfinite(ff) else 0.0

    def reconfigure(self, config: ControllerConfig) -> None:
        """
        Switch to ``config`` keeping the state: the command continues from where it is.

        Raises ValueError (and changes nothing) if ``config`` is invalid.
        """
        reason = validate_config(config)
        if reason:
            raise ValueError(reason)
        old = self._model
        new = config.model
        current = self.command
        e_prev = self._pi.e_prev
        self._install(config)
        self._pi.saturation = self._saturation
        if old.units == new.units:
            u = self._pi.u
        else:
            # Re-express the state in the new units: the same amperes and newtons.
            u = new.units.current_to_u(current)
            if e_prev is not None:
                e_prev = e_prev * old.units.force_scale / new.units.force_scale
        self._pi.u = self._saturation.apply(u)[0]
        self._pi.e_prev = e_prev
        # The stored u already holds whatever feedforward was applied; count the
        # new feedforward at the last reference as held, so that switching it
        # on or changing the model moves nothing and only later reference
        # changes act through it.
        self._ff_prev = 0.0
        if config.feedforward and self._last_reference is not None:
            ff = new.steady_state_u(new.units.force_to_y(self._last_reference))
            # a last reference outside the new operating range may not compute:
            # count no feedforward as held then (the next step adds it in full)
            self._ff_prev = ff if math.isfinite(ff) else 0.0


#: the tvp kind (``controller_kinds.REGISTRY``): no options beyond the common ones, no
#: model memory (no sample time, nothing to follow while idle), no state fields of its own
TVP = KindSchema(
    name='tvp', model=TvpModel, config=ControllerConfig, law=GainScheduledPI,
    validate=validate_config, range_check=validate_operating_range,
    kp_warning=kp_warning_over, gain_range=gain_range, model_rows=MODEL_ROWS,
    feedforward=ParamRow('feedforward', False,
                         'add the model steady-state current for the reference'))
