"""
Open-loop excitation for identification: a multi-level pseudo-random sequence (PRS).

The paper excites the wire with a pseudo-random signal at several current
levels so that the data cover the whole operating range, on both the heating
and the cooling branch.  Here the command holds a level for a random time
between ``hold_min`` and ``hold_max`` samples and then jumps to another level
drawn at random (never the same one twice in a row): every level is left
upward and downward many times, with steps of every size, and the seed makes
the sequence repeatable.
"""
from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np


def prs_levels(samples: int, levels: Sequence[float], hold_min: int, hold_max: int,
               seed: int = 0) -> np.ndarray:
    """Return ``samples`` commands [A] among ``levels`` [A], held hold_min..hold_max samples."""
    levels = np.asarray(sorted(set(float(v) for v in levels)))
    if samples < 1:
        raise ValueError('samples must be >= 1')
    if len(levels) < 2:
        raise ValueError('levels needs at least two different values')
    if not 1 <= hold_min <= hold_max:
        raise ValueError(f'need 1 <= hold_min <= hold_max, got {hold_min}, {hold_max}')
    rng = np.random.default_rng(seed)
    out = np.empty(samples)
    k = 0
    idx = int(rng.integers(len(levels)))
    while k < samples:
        hold = int(rng.integers(hold_min, hold_max + 1))
        out[k:k + hold] = levels[idx]
        k += hold
        step = int(rng.integers(1, len(levels)))   # any other level
        idx = (idx + step) % len(levels)
    return out


@dataclass(frozen=True)
class PrsDesign:
    """The experiment ``excite`` runs; its defaults are excite's (the paper's 4047 samples)."""

    samples: int = 4047
    levels: Tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4)   # A
    hold_min: float = 1.0                                    # s
    hold_max: float = 5.0                                    # s
    sample_rate: float = 20.0                                # Hz: converts holds to samples
    seed: int = 0

    def sequence(self) -> np.ndarray:
        """Return the current commands [A], one per sample."""
        return prs_levels(self.samples, self.levels, int(round(self.hold_min * self.sample_rate)),
                          int(round(self.hold_max * self.sample_rate)), self.seed)
