"""
Find rig drivers by name: every module of ``sma_hw.drivers`` is looked at.

Adding a driver is adding one file: any :class:`RigDriver` subclass with a
``NAME`` in a module of this package is registered.  Modules must not
import vendor libraries at import time (the NI driver imports ``nidaqmx``
only in ``open``), so listing the drivers never needs them installed.
"""
import importlib
import pkgutil
from typing import Dict, Type

from sma_hw import drivers as _package
from sma_hw.drivers.base import RigDriver

_SKIP = {'base', 'registry'}


def available() -> Dict[str, Type[RigDriver]]:
    """Return ``{name: driver class}`` for every driver module of the package."""
    found: Dict[str, Type[RigDriver]] = {}
    for info in pkgutil.iter_modules(_package.__path__):
        if info.name in _SKIP or info.name.startswith('_'):
            continue
        module = importlib.import_module(f'{_package.__name__}.{info.name}')
        for obj in vars(module).values():
            if (isinstance(obj, type) and issubclass(obj, RigDriver)
                    and obj is not RigDriver and obj.NAME):
                found[obj.NAME] = obj
    return found


def driver_class(name: str) -> Type[RigDriver]:
    """Return the driver class called ``name`` (ValueError naming the choices)."""
    drivers = available()
    if name not in drivers:
        raise ValueError(f'unknown driver {name!r}; available: {", ".join(sorted(drivers))}')
    return drivers[name]
