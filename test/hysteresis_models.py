"""Hysteresis models for tests: random operators and one shaped like a wire's loop."""
import numpy as np

from sma_control.core.hysteresis import cell_count, HysteresisModel


def random_model(n: int = 10, seed: int = 0, tau: float = 2.0, sparse: bool = False,
                 lo: float = 0.0, hi: float = 1.0) -> HysteresisModel:
    """Return an operator with random cell masses (some zero if ``sparse``)."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.0, 1.0, cell_count(n))
    if sparse:
        w[rng.uniform(size=w.size) < 0.6] = 0.0
    return HysteresisModel(thresholds=tuple(np.linspace(lo, hi, n + 1)), weights=tuple(w),
                           reversible_weights=tuple(rng.uniform(0.0, 0.3, n)),
                           force_offset=2.9, tau=tau, sample_time=0.05, current_offset=0.0,
                           current_scale=0.4)


def wire_model(n: int = 12, tau: float = 3.0, width: float = 0.2) -> HysteresisModel:
    """
    Return a wire-like loop: 2.9 N at rest, about 10 N hot, heating ``width`` ahead of cooling.

    Relays switch on (up threshold) in 0.5..0.9 and off (down) ``width``
    lower, so the force moves only in a band and heating and cooling pass
    the same force at thermal states ``width`` apart, like a Flexinol wire.
    """
    q = np.linspace(0.0, 1.0, n + 1)
    mid = 0.5 * (q[:-1] + q[1:])
    w = np.zeros(cell_count(n))
    k = 0
    for i in range(n):
        for j in range(i + 1):
            up, down = mid[i], mid[j]
            if 0.5 <= up <= 0.9 and abs(up - down - width) < 0.75 / n:
                w[k] = 1.0
            k += 1
    w *= 6.5 / w.sum()
    rev = np.full(n, 0.6 / n)
    return HysteresisModel(thresholds=tuple(q), weights=tuple(w), reversible_weights=tuple(rev),
                           force_offset=2.9, tau=tau, sample_time=0.05, current_offset=0.0,
                           current_scale=0.4)
