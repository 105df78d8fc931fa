"""
One interface over the controller kinds, chosen by ``model.kind``.

``tvp``: :class:`GainScheduledPI`, the paper's law (a linear PI is a tvp
model with one a1 coefficient).  ``hysteresis``: :class:`HysteresisPI`, the
model with memory.  Both take ``step(force, reference)`` and return a
:class:`ControlStep`; the node, the demo and the closed-loop engine hold
either through the functions here, and a change of kind at run time is
bumpless (the new law continues from the old one's command and error).
"""
from typing import Dict, Optional, Union

from sma_control.core.controller import ControllerConfig, GainScheduledPI, validate_config
from sma_control.core.hysteresis_control import (HysteresisControllerConfig, HysteresisPI,
                                                 validate_hysteresis_config)

#: the values of the ``model.kind`` parameter
KINDS = ('tvp', 'hysteresis')

#: law options a controller file of each model kind is written with (``identify``):
#: the hysteresis law is its inverse feedforward plus the local PI, so it is on
FILE_OPTIONS: Dict[str, Dict[str, object]] = {'tvp': {}, 'linear': {},
                                              'hysteresis': {'feedforward': True}}

AnyConfig = Union[ControllerConfig, HysteresisControllerConfig]
Controller = Union[GainScheduledPI, HysteresisPI]


def validate_any_config(config: AnyConfig) -> Optional[str]:
    """Return why ``config`` (of either kind) cannot be used, or None."""
    if isinstance(config, HysteresisControllerConfig):
        return validate_hysteresis_config(config)
    return validate_config(config)


def make_controller(config: AnyConfig) -> Controller:
    """Return the controller of ``config``'s kind (raises ValueError if it is invalid)."""
    if isinstance(config, HysteresisControllerConfig):
        return HysteresisPI(config)
    return GainScheduledPI(config)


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
