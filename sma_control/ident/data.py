"""
Data checks and model units for identification.

A model is only as good as its data: NaNs, a constant input or a handful of
samples give numbers that look like a model and are not, so they are refused
here with the reason.  ``units_for`` chooses the model's units (the paper's
eqs. (1)-(2) when normalising): the core's ``ModelUnits``, which the
identified ``TvpModel`` carries and which convert newtons and amperes.
"""
import numpy as np

from sma_control.core.model import INPUTS, ModelUnits

__all__ = ['DataError', 'INPUTS', 'check_series', 'units_for']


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


def units_for(force: np.ndarray, current: np.ndarray, normalize: bool,
              input_name: str) -> ModelUnits:
    """Return the model units of eqs. (1)-(2) when ``normalize``, else newtons and amperes."""
    if input_name not in INPUTS:
        raise DataError(f'input must be one of {list(INPUTS)}, got {input_name!r}')
    if not normalize:
        return ModelUnits(input=input_name)
    fmin, fmax = float(np.min(force)), float(np.max(force))
    imin, imax = float(np.min(current)), float(np.max(current))
    return ModelUnits(force_offset=fmin, force_scale=fmax - fmin, current_offset=imin,
                      current_scale=imax - imin, input=input_name)
