"""
Data checks and model units for identification.

A model is only as good as its data: NaNs, a constant input or a handful of
samples give numbers that look like a model and are not, so they are refused
here with the reason.  ``Scaling`` records how newtons and amperes become the
model's units (the paper's eqs. (1)-(2) when normalising), with the same
field names the controller's ``model.*`` parameters use.
"""
from dataclasses import asdict, dataclass
from typing import Tuple

import numpy as np

from sma_control.core.model import INPUT_CURRENT, INPUT_CURRENT_SQUARED, INPUTS

__all__ = ['DataError', 'INPUTS', 'Scaling', 'check_series', 'scaling_for']


class DataError(ValueError):
    """The data cannot be identified from; the message says why."""


def check_series(force: np.ndarray, current: np.ndarray, min_samples: int) -> None:
    """Raise DataError unless force [N] and current [A] are finite, long enough and varying."""
    force = np.asarray(force, float)
    current = np.asarray(current, float)
    if force.shape != current.shape or force.ndim != 1:
        raise DataError(f'force and current must be 1-D of equal length, got '
                        f'{force.shape} and {current.shape}')
    for name, x in (('force', force), ('current', current)):
        bad = ~np.isfinite(x)
        if bad.any():
            raise DataError(f'{name} has {int(bad.sum())} NaN/inf values '
                            f'(first at sample {int(np.argmax(bad))})')
    if len(force) < min_samples:
        raise DataError(f'too few samples: {len(force)}, need at least {min_samples} '
                        f'for the structures searched')
    for name, x, unit in (('input current', current, 'A'), ('force', force, 'N')):
        span = float(np.ptp(x))
        if span <= 1e-9 * max(1.0, float(np.max(np.abs(x)))):
            raise DataError(f'{name} is constant ({float(x[0]):.6g} {unit} for all '
                            f'{len(x)} samples): nothing excites the dynamics')


@dataclass(frozen=True)
class Scaling:
    """y = (F - force_offset)/force_scale; v = (I - current_offset)/current_scale; u = v or v^2."""

    force_offset: float = 0.0
    force_scale: float = 1.0
    current_offset: float = 0.0
    current_scale: float = 1.0
    input: str = INPUT_CURRENT

    def to_model(self, force: np.ndarray, current: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return (y, u) in model units from force [N] and current [A]."""
        y = (np.asarray(force, float) - self.force_offset) / self.force_scale
        v = (np.asarray(current, float) - self.current_offset) / self.current_scale
        return y, (v * v if self.input == INPUT_CURRENT_SQUARED else v)

    def force_from_model(self, y: np.ndarray) -> np.ndarray:
        """Return newtons from model output units."""
        return np.asarray(y, float) * self.force_scale + self.force_offset

    def as_dict(self) -> dict:
        """Plain dict of the fields."""
        return asdict(self)


def scaling_for(force: np.ndarray, current: np.ndarray, normalize: bool,
                input_name: str) -> Scaling:
    """Return the scaling of eqs. (1)-(2) when ``normalize``, else identity (N and A)."""
    if input_name not in INPUTS:
        raise DataError(f'input must be one of {list(INPUTS)}, got {input_name!r}')
    if not normalize:
        return Scaling(input=input_name)
    fmin, fmax = float(np.min(force)), float(np.max(force))
    imin, imax = float(np.min(current)), float(np.max(current))
    return Scaling(force_offset=fmin, force_scale=fmax - fmin, current_offset=imin,
                   current_scale=imax - imin, input=input_name)
