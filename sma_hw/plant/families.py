"""
Physics families of the simulated wire: which constitutive law, and its presets.

Why a registry: ``sim_plant -p physics:=...``, the in-process engine
(``sma_loop.engine.WirePlant``) and the bench all build a wire from a
(family, preset) pair, and must agree on which presets belong to which
family and on the error a wrong pair gets.  Every preset name belongs to
exactly one family, so a preset name alone also says its family.

* ``cosine`` (default): :class:`~sma_hw.plant.wire.SmaWire`, Liang-Rogers
  cosine kinetics, branches scaled from the last reversal.
* ``sublayer``: :class:`~sma_hw.plant.sublayer.SublayerWire`, Tanaka
  exponential kinetics, sublayer branches that rejoin the major loop.
"""
from typing import Dict, Tuple, Type

from sma_hw.plant.params import WireParams
from sma_hw.plant.presets import PRESETS, preset, SUBLAYER_PRESETS
from sma_hw.plant.sublayer import SublayerWire
from sma_hw.plant.wire import SmaWire

#: the families, the default first
FAMILIES = ('cosine', 'sublayer')
DEFAULT_FAMILY = 'cosine'
#: the presets of each family, its default first
FAMILY_PRESETS: Dict[str, Tuple[str, ...]] = {
    'cosine': tuple(PRESETS),
    'sublayer': tuple(SUBLAYER_PRESETS),
}
_WIRES: Dict[str, Type[SmaWire]] = {'cosine': SmaWire, 'sublayer': SublayerWire}


def check_family(physics: str) -> str:
    """Return ``physics`` if it is a family; ValueError names the known ones."""
    if physics not in _WIRES:
        raise ValueError(f'unknown physics {physics!r}; choose one of: {", ".join(FAMILIES)}')
    return physics


def family_of(preset_name: str) -> str:
    """Return the family a preset belongs to; ValueError lists every preset."""
    for family, names in FAMILY_PRESETS.items():
        if preset_name in names:
            return family
    every = [n for names in FAMILY_PRESETS.values() for n in names]
    raise ValueError(f'unknown plant preset {preset_name!r}; choose one of: {", ".join(every)}')


def default_preset(physics: str) -> str:
    """Return the preset a family uses when none is named."""
    return FAMILY_PRESETS[check_family(physics)][0]


def resolve_preset(physics: str, name: str) -> str:
    """
    Return the preset to use for ``physics``: ``name``, or the family's default if empty.

    ValueError if the preset is unknown or belongs to another family.
    """
    names = FAMILY_PRESETS[check_family(physics)]
    if not name:
        return names[0]
    if name in names:
        return name
    try:
        other = family_of(name)
    except ValueError:
        other = ''
    if other:
        return_hint = f' (it is a {other} preset: -p physics:={other})'
    else:
        return_hint = ''
    raise ValueError(f'unknown plant preset {name!r}; choose one of: {", ".join(names)}'
                     + return_hint)


def family_params(physics: str, name: str = '', **overrides: float) -> WireParams:
    """Return a family's preset (``name``, or its default) with WireParams fields overridden."""
    return preset(resolve_preset(physics, name), **overrides)


def make_wire(physics: str, params: WireParams, seed: int = 0) -> SmaWire:
    """Build a wire of the family ``physics`` on ``params``."""
    return _WIRES[check_family(physics)](params, seed=seed)
