"""
The main experiment of ``excite design:=auto``, designed from what the staircase found.

Two things decide whether an experiment identifies a hysteretic wire: its
levels must sit where the force moves (a level where it does not move only
repeats one point), and its holds must be long enough for the wire to get
near the branches (a hold much shorter than the settling time sees only the
start of each step).  So the levels are spread over the staircase's active
band, plus 0 A so that full cooling is excited too, and the holds run from
``holds[0]`` to ``holds[1]`` settling times (the staircase's 63 % time).  The
sequence itself is excite's PRS (:class:`PrsDesign`), so a design is
repeatable from its levels, holds and seed, and never leaves [0, max_current].
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from sma_control.ident.excitation import PrsDesign
from sma_control.ident.staircase import StaircaseFindings

#: a main sequence with fewer holds than this is too short for the wire's settling time
FEW_HOLDS = 30


@dataclass(frozen=True)
class AutoOptions:
    """How the findings become the main sequence; the defaults are ``excite``'s."""

    band_levels: int = 5                        # levels spread over the active band
    holds: Tuple[float, float] = (1.0, 3.0)     # shortest, longest hold [settling times]

    def validate(self) -> Optional[str]:
        """Return why these options cannot design an experiment, or None."""
        if self.band_levels < 2:
            return f'band_levels must be >= 2, got {self.band_levels}'
        if len(self.holds) != 2 or not 0.0 < self.holds[0] <= self.holds[1]:
            return (f'auto_holds must be two settling-time multiples 0 < min <= max, got '
                    f'{list(self.holds)}')
        return None


def design_from_findings(findings: StaircaseFindings, max_current: float, samples: int,
                         sample_rate: float, seed: int = 0,
                         options: AutoOptions = AutoOptions()) -> PrsDesign:
    """Return the main PRS: levels 0 A and over the band, holds of a few settling times."""
    reason = options.validate()
    if reason:
        raise ValueError(reason)
    lo, hi = findings.band
    hi = min(hi, max_current)
    if not 0.0 <= lo < hi:
        raise ValueError(f'the band {lo:g}-{hi:g} A does not fit inside 0-{max_current:g} A')
    band = np.round(np.linspace(lo, hi, options.band_levels), 4)
    levels = sorted({0.0, *(min(float(x), max_current) for x in band)})
    period = 1.0 / sample_rate
    tau = findings.settling_time
    hold_min = max(period, round(options.holds[0] * tau, 2))
    hold_max = max(hold_min, round(options.holds[1] * tau, 2))
    return PrsDesign(samples=samples, levels=tuple(levels), hold_min=hold_min,
                     hold_max=hold_max, sample_rate=sample_rate, seed=seed)


def describe_design(design: PrsDesign) -> str:
    """Return the main sequence in one line, with a hint if it is short for its holds."""
    seconds = design.samples / design.sample_rate
    holds = seconds / (0.5 * (design.hold_min + design.hold_max))
    text = (f'main sequence: levels {[round(x, 4) for x in design.levels]} A, holds '
            f'{design.hold_min:g}-{design.hold_max:g} s, {design.samples} samples '
            f'({seconds:.0f} s, about {holds:.0f} holds), seed {design.seed}')
    if holds < FEW_HOLDS:
        need = int(np.ceil(FEW_HOLDS * 0.5 * (design.hold_min + design.hold_max)
                           * design.sample_rate))
        text += (f'\nnote: only about {holds:.0f} holds for this wire; samples:={need} or more '
                 f'gives {FEW_HOLDS}')
    return text
