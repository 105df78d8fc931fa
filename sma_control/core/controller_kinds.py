"""
One interface over the controller kinds, chosen by ``model.kind``: the one place that dispatches.

``tvp``: :class:`TvpModel` and :class:`GainScheduledPI`, the paper's law (a
linear PI is a tvp model with one a1 coefficient).  ``hysteresis``:
:class:`HysteresisModel` and :class:`HysteresisPI`, the model with memory.
``pi``: :class:`FixedPI`, fixed kp and ki set by hand, no model.
Each kind is one :class:`~sma_control.core.kind_schema.KindSchema`, declared
in the kind's own module (``controller.TVP``, ``hysteresis_control.HYSTERESIS``):
its parameter rows, config, law (a ``ControlLaw``) and state fields.  Every
law takes ``step(force, reference)`` and returns a :class:`ControlStep`;
the node, the demo and the closed-loop engine hold either through the
functions here, and a change of kind at run time is bumpless (the new law
continues from the old one's command and error).  A new kind is its module's
schema plus its name in ``REGISTRY``.
"""
from typing import Any, Dict, Mapping, Union

from sma_control.core.controller import ControllerConfig, TVP
from sma_control.core.hysteresis_control import HYSTERESIS, HysteresisControllerConfig
from sma_control.core.kind_schema import ControlLaw, KindSchema
from sma_control.core.pi_control import FixedPIConfig, PI
from sma_control.core.wire_model import ModelError, WireModel

#: the registry's row type (a kind's schema)
Kind = KindSchema

#: ``model.kind`` -> its schema
REGISTRY: Dict[str, KindSchema] = {schema.name: schema for schema in (TVP, HYSTERESIS, PI)}

#: the values of the ``model.kind`` parameter
KINDS = tuple(REGISTRY)

#: ``feedforward`` as a controller file of each of identify's model choices is written
#: (the kind's ``file_feedforward``; ``linear`` is a tvp model with one a1 coefficient)
FILE_FEEDFORWARD: Dict[str, bool] = {
    'linear': TVP.file_feedforward, **{k.name: k.file_feedforward for k in REGISTRY.values()}}

AnyConfig = Union[ControllerConfig, HysteresisControllerConfig, FixedPIConfig]
#: a law of any kind
Controller = ControlLaw


def kind_of(name: Any) -> KindSchema:
    """Return what ``model.kind`` ``name`` brings; ValueError names the kinds there are."""
    kind = REGISTRY.get(name) if isinstance(name, str) else None
    if kind is None:
        raise ModelError(f"model.kind must be one of {', '.join(KINDS)}, got {name!r}")
    return kind


def model_from_parameters(values: Mapping[str, Any]) -> WireModel:
    """Build the model of ``values['model.kind']`` (tvp when absent); ModelError says why not."""
    kind = kind_of(values.get('model.kind', 'tvp'))
    if kind.model is None:
        raise ModelError(f'model.kind {kind.name} has no model')
    return kind.model.from_parameters(values)


def validate_any_config(config: AnyConfig):
    """Return why ``config`` (of either kind) cannot be used, or None."""
    return kind_of(config.kind).validate(config)


def make_controller(config: AnyConfig) -> ControlLaw:
    """Return the controller of ``config``'s kind (raises ValueError if it is invalid)."""
    return kind_of(config.kind).law(config)


def reconfigure(controller: ControlLaw, config: AnyConfig) -> ControlLaw:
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
