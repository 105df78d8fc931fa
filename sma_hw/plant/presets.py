"""
Named wire configurations: the paper's rig, and the datasheet wire.

``flexinol_ht`` keeps the Dynalloy HT constants as they are (only h is
calibrated, so that 400 mA gives about 1200 gf); ``paper_rig`` changes a few
stated physical quantities so that the paper's own figures come out.
The reasons and the measured figures of each are in docs/readme/plant.md.
"""
from dataclasses import fields, replace
from typing import Dict

from sma_hw.plant.params import WireParams

PRESETS = ('paper_rig', 'flexinol_ht')

_CHANGES: Dict[str, Dict[str, float]] = {
    # Datasheet wire; h fitted so that 0.4 A holds about 1200 gf.
    'flexinol_ht': dict(
        heat_transfer=64.0,
    ),
    # Provisional calibration (refined in docs/readme/plant.md).
    'paper_rig': dict(
        heat_transfer=150.0,
        austenite_start=45.0,
        austenite_finish=75.0,
        martensite_start=45.0,
        martensite_finish=20.0,
        series_stiffness=2.0e4,
    ),
}


def preset(name: str, **overrides: float) -> WireParams:
    """Return the named preset, with any WireParams field overridden by keyword."""
    if name not in _CHANGES:
        raise ValueError(f'unknown plant preset {name!r}; choose one of: {", ".join(PRESETS)}')
    known = {f.name for f in fields(WireParams)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f'unknown WireParams field(s) {", ".join(unknown)}; '
                         f'known fields: {", ".join(sorted(known))}')
    return replace(WireParams(), **{**_CHANGES[name], **overrides})
