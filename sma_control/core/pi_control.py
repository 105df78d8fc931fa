"""
The fixed-gain PI kind (``model.kind: pi``): gains set by hand, no model.

For users who tune by hand, as with ros2_controllers' pid_controller, and
a candidate ``tune`` can choose.  The law is the package's incremental PI
(``pi_law.py``) in amperes and newtons::

    I[k] = sat( I[k-1] + kp (e[k] - e[k-1]) + ki Ts e[k] )

with ``kp`` [A/N], ``ki`` [A/(N·s)] and Ts = ``model.sample_time`` [s], the
period the force samples come at: the supervisor holds the law to it as it
holds a hysteresis model to its own (``sample_period_tolerance``,
``sample_period_limit``), so ki means what it says.  Saturation in
amperes stores the clamped current (no windup); a reset, a switch of kind
or a change of gains continues from the last command (bumpless); an
increment that is not finite gives 0 A, a reset and the reason, as the
other kinds.  There is no model, so no feedforward and no poles.

A kind is this file (its config, rows, law and schema), its test, and its
name in ``controller_kinds.REGISTRY``.
"""
import math
from dataclasses import dataclass
from typing import Optional, Tuple

from sma_control.core.controller import ControlStep, validate_common_options
from sma_control.core.kind_schema import KindSchema, option_rows, ParamRow
from sma_control.core.model import INPUT_CURRENT, ModelUnits
from sma_control.core.pi_law import CurrentSaturation, IncrementalPI, PILawState

KIND = 'pi'
#: largest kp [A/N] and ki [A/(N·s)] accepted: 10 A for one newton of error is no wire's
MAX_KP = 10.0
MAX_KI = 1.0e3
#: longest sample time [s] accepted (as the hysteresis model's)
MAX_SAMPLE_TIME = 1.0e6
#: the spans ``tune`` searches kp [A/N] and ki [A/(N·s)] over, log-spaced
#: (docs/tune.md "Fixed-gain pi candidates"; bench/bench_tune_pi.py measured a wider grid):
#: kp 0.01 A/N is a 1 N error worth 2.5 % of a 0.4 A wire's current, 1 A/N saturates it at
#: 0.4 N; ki over the same two decades (integral times kp/ki from 0.01 s to 100 s)
TUNE_KP = (0.01, 1.0)
TUNE_KI = (0.01, 1.0)
#: the PI law's input is the current itself: u = I [A]
AMPERES = ModelUnits(current_offset=0.0, current_scale=1.0, input=INPUT_CURRENT)


@dataclass(frozen=True)
class FixedPIConfig:
    """The gains, the period they are meant at, and the options every kind shares."""

    kp: float = 0.0                                     # A/N
    ki: float = 0.0                                     # A/(N s)
    sample_time: float = 0.0                            # s: the force sample period
    current_limits: Tuple[float, float] = (0.0, 0.4)    # A
    error_deadband: float = 0.0                         # N: no integral increment inside
    feedforward: bool = False                           # no model: must stay false

    kind = KIND

    def __post_init__(self) -> None:
        object.__setattr__(self, 'current_limits',
                           tuple(float(c) for c in self.current_limits))


#: kp, ki and the period: the defaults are FixedPIConfig's (0: a file sets them)
OPTION_ROWS = option_rows(FixedPIConfig, {
    'kp': dict(meaning='proportional gain: amperes per newton of error change',
               unit='A/N', value_range=(0.0, MAX_KP), tune_span=TUNE_KP),
    'ki': dict(meaning='integral gain: amperes per newton of error per second',
               unit='A/(N s)', value_range=(0.0, MAX_KI), tune_span=TUNE_KI),
    'sample_time': dict(
        model=True, meaning='force sample period ki is integrated over (the force '
        'samples must come at this rate: sample_period_tolerance, sample_period_limit)',
        unit='s', constraints='> 0', value_range=(0.0, MAX_SAMPLE_TIME)),
})


def validate_pi_config(config: FixedPIConfig) -> Optional[str]:
    """Return why ``config`` cannot be used, or None."""
    for name, top, unit in (('kp', MAX_KP, 'A/N'), ('ki', MAX_KI, 'A/(N s)')):
        value = getattr(config, name)
        if not (_finite(value) and 0.0 <= value <= top):
            return f'{name} must be in [0, {top:g}] {unit}, got {value}'
    if config.kp == 0.0 and config.ki == 0.0:
        return 'model.kind is pi but kp and ki are both 0: set the gains (kp [A/N], ki [A/(N s)])'
    ts = config.sample_time
    if not (_finite(ts) and 0.0 < ts <= MAX_SAMPLE_TIME):
        return (f'model.sample_time must be in (0, {MAX_SAMPLE_TIME:g}] s for the pi kind '
                f'(the force sample period ki is integrated over), got {ts}')
    if config.feedforward is True:
        return 'feedforward needs a model: the pi kind has none (set feedforward:=false)'
    return validate_common_options(config)


def gain_range(config: FixedPIConfig, reference_limits=None) -> str:
    """Describe the fixed gains, for the log of a change."""
    return f'pi: kp {config.kp:g} A/N, ki {config.ki:g} A/(N s) at {config.sample_time:g} s'


class FixedPI(PILawState):
    """The law of the module docstring: a ``ControlLaw`` and ``SampleTimed``, no memory."""

    def __init__(self, config: FixedPIConfig) -> None:
        reason = validate_pi_config(config)
        if reason:
            raise ValueError(reason)
        self._install(config)
        self._pi = IncrementalPI(self._saturation, self._saturation.apply(0.0)[0])
        self._last_reference: Optional[float] = None

    def _install(self, config: FixedPIConfig) -> None:
        self._config = config
        self._saturation = CurrentSaturation(AMPERES, config.current_limits)
        self._kp = config.kp
        self._ki_step = config.ki * config.sample_time      # A/N per sample

    @property
    def config(self) -> FixedPIConfig:
        """Return the configuration in force."""
        return self._config

    @property
    def sample_time(self) -> float:
        """Return the force sample period [s] ki is integrated over."""
        return self._config.sample_time

    def step(self, force: float, reference: float) -> ControlStep:
        """Compute the command [A]; a non-finite increment gives 0 A, a reset and the reason."""
        if not (math.isfinite(force) and math.isfinite(reference)):
            raise ValueError(f'force and reference must be finite, got {force}, {reference}')
        error = reference - force
        config = self._config
        result = self._pi.step(error, self._kp, self._ki_step,
                               integrate=not abs(error) < config.error_deadband)
        if result is None:
            self.reset(0.0)
            reason = (f'non-finite control law at force {force:.6g} N, reference '
                      f'{reference:.6g} N (the PI increment overflows): 0 A, state reset')
            return ControlStep(0.0, error, math.nan, math.nan, config.kp, config.ki, False,
                               reason)
        self._last_reference = reference
        return ControlStep(result[1], error, math.nan, math.nan, config.kp, config.ki,
                           result[2])

    def reset(self, command: float = 0.0) -> None:
        """Restart from ``command`` [A] (clamped to the limits), forgetting the error."""
        self._pi.reset(self._saturation.apply(self._saturation.clamp_current(float(command)))[0])
        self._last_reference = None

    def resume(self, command: float, last_error: Optional[float],
               last_reference: Optional[float]) -> None:
        """Continue from another law's command [A] and last error [N] (a switch of kind)."""
        self.reset(command)
        self._pi.e_prev = last_error
        self._last_reference = last_reference

    def reconfigure(self, config: FixedPIConfig) -> None:
        """Switch to ``config`` from the present command (ValueError: invalid, nothing changed)."""
        reason = validate_pi_config(config)
        if reason:
            raise ValueError(reason)
        current = self.command
        self._install(config)
        self._pi.saturation = self._saturation
        self._pi.u = self._saturation.apply(current)[0]


def _finite(value) -> bool:
    try:
        return not isinstance(value, bool) and math.isfinite(value)
    except TypeError:
        return False


#: the pi kind (``controller_kinds.REGISTRY``)
PI = KindSchema(
    name=KIND, model=None, config=FixedPIConfig, law=FixedPI, validate=validate_pi_config,
    range_check=lambda config, reference_limits: None,   # bounded gains, saturated output
    kp_warning=lambda config, reference_limits: None, gain_range=gain_range,
    model_rows=(ParamRow('model.kind', KIND, "'pi': a PI with fixed kp [A/N] and ki "
                         '[A/(N s)], no model (docs/controller-kinds.md)'),),
    feedforward=ParamRow('feedforward', False, 'none (no model): must be false'),
    option_rows=OPTION_ROWS)
