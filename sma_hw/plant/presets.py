"""
Named wire configurations: the paper's rig, the datasheet wire, and the sublayer family's.

``flexinol_ht`` keeps the Dynalloy HT constants as they are (only h is
calibrated, so that 400 mA gives about 1200 gf); ``paper_rig`` changes a few
stated physical quantities so that the paper's own figures come out.
The sublayer family (``sma_hw.plant.sublayer``, Tanaka kinetics) has presets of
its own (``SUBLAYER_PRESETS``): the same physical constants mean a steeper
wire there, so h is calibrated again.  ``PRESETS`` stays the cosine family's
(``sma_hw.plant.families`` says which preset is whose).
The reasons and the measured figures of each are in docs/simulated-wire.md.
"""
from dataclasses import fields, replace
from typing import Dict

from sma_hw.plant.params import WireParams

PRESETS = ('paper_rig', 'flexinol_ht')
#: the sublayer family's presets, its default first
SUBLAYER_PRESETS = ('sublayer_ht', 'bias_spring')
DEFAULT_PRESET = 'paper_rig'

#: W/(m^2 K), h of the sublayer presets: sublayer_ht holds about 1200 gf at 0.4 A;
#: bias_spring transforms fully below 0.36 A, so that excite's PRS levels at the rig's
#: heating watch (0.9 max_current) find the force moving (calibrated with characterize)
SUBLAYER_HT_H = 65.0
BIAS_SPRING_H = 64.0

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
    # --- sublayer family (Tanaka kinetics, sma_hw.plant.sublayer) -----------------------
    # The datasheet wire again; h calibrated so that 0.4 A holds about 1200 gf.
    'sublayer_ht': dict(
        heat_transfer=SUBLAYER_HT_H,
    ),
    # A bias-spring actuator: the same wire against a 1000 N/m spring instead of a stiff
    # load cell.  The spring barely loads the transformation (k eps_L L = 7.2 N at most),
    # so the wire transforms fully within about 30 mA: a steep, saturating rig.
    'bias_spring': dict(
        heat_transfer=BIAS_SPRING_H,
        series_stiffness=1.0e3,
        preload=3.0,
    ),
}


def preset(name: str = DEFAULT_PRESET, **overrides: float) -> WireParams:
    """Return the named preset, with any WireParams field overridden by keyword."""
    if name not in _CHANGES:
        every = ', '.join(tuple(PRESETS) + SUBLAYER_PRESETS)
        raise ValueError(f'unknown plant preset {name!r}; choose one of: {every}')
    known = {f.name for f in fields(WireParams)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f'unknown WireParams field(s) {", ".join(unknown)}; '
                         f'known fields: {", ".join(sorted(known))}')
    return replace(WireParams(), **{**_CHANGES[name], **overrides})
