"""Synthetic identification data shared by the ident tests (known models, seeded noise)."""
import numpy as np
from scipy.signal import lfilter

from sma_control.core.model import TvpModel
from sma_control.ident.excitation import prs_levels

N = 4047
LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)


def prs(n: int = N, seed: int = 3) -> np.ndarray:
    """Multi-level PRS input in 0..1, held 20-100 samples (1-5 s at 20 Hz)."""
    return prs_levels(n, LEVELS, 20, 100, seed=seed)


def output_error(b: list, a: list, u: np.ndarray, noise: float, seed: int = 0) -> np.ndarray:
    """Noise-free B/A u plus white noise on the output."""
    x = lfilter(b, a, u)
    return x + np.random.default_rng(seed).normal(0.0, noise, len(u))


def tvp_data(model: TvpModel, u: np.ndarray, noise: float, seed: int = 0) -> np.ndarray:
    """Simulate the TVP model with white equation noise."""
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, noise, len(u))
    y = np.zeros(len(u))
    for k in range(1, len(u)):
        chi = np.sqrt(max(y[k - 1], 0.0))
        y[k] = -model.a1_of_chi(chi) * y[k - 1] + model.b1 * u[k - 1] + e[k]
    return y
