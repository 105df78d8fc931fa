"""
The incremental (velocity-form) PI law with saturation in amperes.

    u[k] = sat( u[k-1] + kp[k] (e[k] - e[k-1]) + kI[k] e[k] + d[k] )

Why the incremental form: the gains change every sample (gain scheduling),
and a positional PI (kp e + kI sum e) would jump whenever kp changes; here a
gain change only scales the next increment.  Why store the *saturated* u: the
law then cannot wind up, and it resumes from the limit as soon as the error
asks for less.  ``d`` is an extra increment (the feedforward's change).

Why a step can refuse: an increment that is not a finite number (an overflow
or a NaN upstream) would poison the stored u for every later sample, so the
law keeps its state and tells the caller, which decides what is safe.
"""
import math
from typing import Optional, Tuple

from sma_control.core.model import ModelUnits


class CurrentSaturation:
    """
    Clamp a model input u so that its current lies inside ``limits`` [A] (``units``: u <-> I).

    The map u -> I is non-decreasing (scales are > 0, sqrt is monotone), so
    clamping u to [u(I_min), u(I_max)] is clamping the current.  With
    ``current_squared`` no u below 0 exists, so the lowest current reachable
    is max(I_min, current_offset).
    """

    def __init__(self, units: ModelUnits, limits: Tuple[float, float]) -> None:
        self.units = units
        self.current_min, self.current_max = float(limits[0]), float(limits[1])
        self.u_min = units.current_to_u(self.current_min)
        self.u_max = units.current_to_u(self.current_max)
        self._current_at_u_min = self._clip(units.u_to_current(self.u_min))

    def _clip(self, current: float) -> float:
        # The final guard: never outside the limits, not even by a rounding error.
        if current > self.current_max:
            return self.current_max
        if current < self.current_min:
            return self.current_min
        return current

    def apply(self, u: float) -> Tuple[float, float, bool]:
        """Return (u inside the limits, its current [A], whether u was clamped)."""
        if u >= self.u_max:
            return self.u_max, self.current_max, u > self.u_max
        if u <= self.u_min:
            return self.u_min, self._current_at_u_min, u < self.u_min
        return u, self._clip(self.units.u_to_current(u)), False

    def clamp_current(self, current: float) -> float:
        """Return ``current`` [A] clamped to the current limits [A]."""
        return self._clip(current)


class IncrementalPI:
    """State and update of the incremental PI law, in model units."""

    def __init__(self, saturation: CurrentSaturation, u: float = 0.0) -> None:
        self.saturation = saturation
        self.u = u                          # last (saturated) model input
        self.e_prev: Optional[float] = None  # last error; None right after a reset

    def reset(self, u: float = 0.0) -> None:
        """
        Restart from input ``u``; the next step adds no proportional kick.

        With e[k-1] unknown the first increment is kI e only, so switching the
        loop on (or back on) starts from ``u`` instead of jumping by kp e.
        """
        self.u = u
        self.e_prev = None

    def step(self, e: float, kp: float, ki: float, integrate: bool = True,
             extra: float = 0.0) -> Optional[Tuple[float, float, bool]]:
        """
        Advance one sample; return (u, current [A], saturated).

        ``integrate`` False skips the kI e increment (the error deadband).
        Return None and change nothing if e, kp or the new u is not a finite
        number (one sum tests all: inf and NaN propagate through it).
        """
        e_prev = self.e_prev
        candidate = self.u + extra
        if e_prev is not None:
            candidate += kp * (e - e_prev)
        if integrate:
            candidate += ki * e
        if not math.isfinite(candidate + e + kp):
            return None
        u, current, saturated = self.saturation.apply(candidate)
        self.u = u
        self.e_prev = e
        return u, current, saturated


class PILawState:
    """
    What every law built on :class:`IncrementalPI` tells of its last step (a mixin).

    The law holds ``_saturation`` (a :class:`CurrentSaturation`), ``_pi`` (its
    :class:`IncrementalPI`, whose error is in N unless the law says otherwise
    by overriding ``last_error``) and ``_last_reference``.
    """

    _saturation: CurrentSaturation
    _pi: IncrementalPI
    _last_reference: Optional[float]

    @property
    def command(self) -> float:
        """Return the last command [A] (the current the next step continues from)."""
        return self._saturation.apply(self._pi.u)[1]

    @property
    def last_error(self) -> Optional[float]:
        """Return the last error [N], None right after a reset."""
        return self._pi.e_prev

    @property
    def last_reference(self) -> Optional[float]:
        """Return the last reference [N] stepped on, None after a reset."""
        return self._last_reference
