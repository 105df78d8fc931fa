"""
Pure numpy control core: wire models, pole-placement gains, the PI laws, the supervisor.

The names below are the core's public face, loaded on first use (PEP 562):
importing one small module of the core (``sma_control.core.units`` from
the simulated wire, say) does not load the controller with it.
"""
from importlib import import_module
from typing import Any

#: public name -> the module that defines it
_HOMES = {
    'ControllerConfig': 'controller',
    'ControlStep': 'controller',
    'GainScheduledPI': 'controller',
    'validate_config': 'controller',
    'ModelUnits': 'model',
    'TvpModel': 'model',
    'WireModel': 'wire_model',
    'model_from_parameters': 'controller_kinds',
    'config_from_parameters': 'parameters',
    'load_params_file': 'parameters',
    'GRAM_FORCE': 'units',
}

__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    """Load a public name from its module the first time it is asked for."""
    if name not in _HOMES:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(import_module(f'{__name__}.{_HOMES[name]}'), name)
    globals()[name] = value
    return value


def __dir__():
    """List the public names with the module's own."""
    return sorted(set(globals()) | set(__all__))
