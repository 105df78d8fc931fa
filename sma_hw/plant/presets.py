"""
Named wire configurations: the paper's rig, and the datasheet wire.

``flexinol_ht`` keeps the Dynalloy HT constants as they are (only h is
calibrated, so that 400 mA gives about 1200 gf); ``paper_rig`` changes a few
stated physical quantities so that the paper's own figures come out.
The reasons and the measured figures of each are in docs/simulated-wire.md.
"""
from dataclasses import fields, replace
from typing import Dict

from sma_hw.plant.params import WireParams

PRESETS = ('paper_rig', 'flexinol_ht')
DEFAULT_PRESET = 'paper_rig'

_CHANGES: Dict[str, Dict[str, float]] = {
    # Datasheet wire; h fitted so that 0.4 A holds about 1200 gf.
    'flexinol_ht': dict(
        heat_transfer=64.0,
    ),
    # The paper's rig.  Its three figures fix two things (docs/simulated-wire.md):
    # a 1.5 s time constant needs h ~ 150 (natural convection alone gives
    # 60-90), and at that h 400 mA heats the wire only to ~70 degC, so the
    # 9 N of force the rig makes (275 MPa, i.e. 27 K of Clausius-Clapeyron
    # shift) must start near room temperature under the preload.  Hence:
    'paper_rig': dict(
        heat_transfer=152.0,       # calibrated: 400 mA -> ~1200 gf at steady state
        austenite_start=20.0,      # under the 89 MPa preload: 28.9 degC, 3.9 K above ambient
        austenite_finish=60.0,     # a broad, 40 K transformation (datasheet: 10 K)
        martensite_start=57.0,     # hysteresis 3 K (datasheet: 26 K), R-phase-like
        martensite_finish=17.0,    # under preload 25.9 degC: cools back to full martensite
    ),
}


def preset(name: str = DEFAULT_PRESET, **overrides: float) -> WireParams:
    """Return the named preset, with any WireParams field overridden by keyword."""
    if name not in _CHANGES:
        raise ValueError(f'unknown plant preset {name!r}; choose one of: {", ".join(PRESETS)}')
    known = {f.name for f in fields(WireParams)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f'unknown WireParams field(s) {", ".join(unknown)}; '
                         f'known fields: {", ".join(sorted(known))}')
    return replace(WireParams(), **{**_CHANGES[name], **overrides})
