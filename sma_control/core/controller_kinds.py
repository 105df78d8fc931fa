"""
One interface over the controller kinds, chosen by ``model.kind``: the one place that dispatches.

``tvp``: :class:`TvpModel` and :class:`GainScheduledPI`, the paper's law (a
linear PI is a tvp model with one a1 coefficient).  ``hysteresis``:
:class:`HysteresisModel` and :class:`HysteresisPI`, the model with memory.
Both laws take ``step(force, reference)`` and return a :class:`ControlStep`;
the node, the demo and the closed-loop engine hold either through the
functions here, and a change of kind at run time is bumpless (the new law
continues from the old one's command and error).  A new kind is one more
entry in ``REGISTRY``.
"""
from dataclasses import dataclass
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple, Union

from sma_control.core.controller import ControllerConfig, GainScheduledPI, validate_config
from sma_control.core.hysteresis import HysteresisModel
from sma_control.core.hysteresis import PARAMETERS as HYSTERESIS_PARAMETERS
from sma_control.core.hysteresis_control import gain_range as hysteresis_gain_range
from sma_control.core.hysteresis_control import (HysteresisControllerConfig, HysteresisPI,
                                                 kp_warning as hysteresis_kp_warning,
                                                 validate_hysteresis_config)
from sma_control.core.model import PARAMETERS as TVP_PARAMETERS, TvpModel
from sma_control.core.operating_range import (gain_range as tvp_gain_range,
                                              kp_warning_over as tvp_kp_warning,
                                              validate_operating_range)
from sma_control.core.wire_model import ModelError, WireModel


@dataclass(frozen=True)
class Kind:
    """
    What one ``model.kind`` brings: its model, its law and the law's own options and checks.

    The checks over the operating range take (configuration, reference_limits [N]).
    """

    model: type                                  # a WireModel class
    config: type                                 # the law's configuration
    controller: type                             # the law
    validate: Callable[[Any], Optional[str]]     # why a configuration is unusable, or None
    range_check: Callable[[Any, Sequence[float]], Optional[str]]   # why it could overflow
    kp_warning: Callable[[Any, Sequence[float]], Optional[str]]    # kp <= 0 somewhere
    gain_range: Callable[[Any, Sequence[float]], str]              # the gains, for the log
    options: Tuple[str, ...] = ()                # law parameters beyond the common ones
    required: Tuple[str, ...] = ()               # model entries without a usable default
    entries: Tuple[str, ...] = ()                # the model's parameters (model.kind first)


#: ``model.kind`` -> what it brings
REGISTRY: Dict[str, Kind] = {
    'tvp': Kind(TvpModel, ControllerConfig, GainScheduledPI, validate_config,
                range_check=validate_operating_range, kp_warning=tvp_kp_warning,
                gain_range=tvp_gain_range, entries=tuple(TVP_PARAMETERS)),
    'hysteresis': Kind(HysteresisModel, HysteresisControllerConfig, HysteresisPI,
                       validate_hysteresis_config,
                       range_check=lambda config, reference_limits: None,  # bounded by its own
                       kp_warning=hysteresis_kp_warning, gain_range=hysteresis_gain_range,
                       options=('feedforward_pole', 'reference_lead', 'lead_step',
                                'slope_floor', 'tracking_poles', 'tracking_rate'),
                       required=('model.sample_time', 'model.tau', 'model.thresholds',
                                 'model.weights', 'model.reversible_weights'),
                       entries=tuple(HYSTERESIS_PARAMETERS)),
}

#: the values of the ``model.kind`` parameter
KINDS = tuple(REGISTRY)

#: ``feedforward`` as a controller file of each model kind is written (``identify``):
#: the hysteresis law is its inverse feedforward plus the local PI, so it is on;
#: every other option of the kind is written with its default (``law_options``)
FILE_FEEDFORWARD: Dict[str, bool] = {'tvp': False, 'linear': False, 'hysteresis': True}

AnyConfig = Union[ControllerConfig, HysteresisControllerConfig]
Controller = Union[GainScheduledPI, HysteresisPI]


def kind_of(name: Any) -> Kind:
    """Return what ``model.kind`` ``name`` brings; ValueError names the kinds there are."""
    kind = REGISTRY.get(name) if isinstance(name, str) else None
    if kind is None:
        raise ModelError(f"model.kind must be one of {', '.join(KINDS)}, got {name!r}")
    return kind


def model_from_parameters(values: Mapping[str, Any]) -> WireModel:
    """Build the model of ``values['model.kind']`` (tvp when absent); ModelError says why not."""
    return kind_of(values.get('model.kind', 'tvp')).model.from_parameters(values)


def validate_any_config(config: AnyConfig) -> Optional[str]:
    """Return why ``config`` (of either kind) cannot be used, or None."""
    return kind_of(config.kind).validate(config)


def make_controller(config: AnyConfig) -> Controller:
    """Return the controller of ``config``'s kind (raises ValueError if it is invalid)."""
    return kind_of(config.kind).controller(config)


def reconfigure(controller: Controller, config: AnyConfig) -> Controller:
    """
    Return the controller that runs ``config`` from now on, bumplessly.

    The same kind: ``controller`` itself, reconfigured.  Another kind: a new
    controller that continues from the old one's command, last error and
    reference.  Raises ValueError (and changes nothing) if ``config`` is invalid.
    """
    if config.kind == controller.config.kind:
        controller.reconfigure(config)
        return controller
    successor = make_controller(config)
    successor.resume(controller.command, controller.last_error, controller.last_reference)
    return successor
