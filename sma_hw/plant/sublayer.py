"""
The second physics family: Tanaka's exponential kinetics on a sublayer wire.

Why a second family: a controller designed and judged on one constitutive
law can fail on a wire whose transformation is steeper or whose branches
form otherwise (issue 19).  This wire keeps everything of
:class:`~sma_hw.plant.wire.SmaWire` that is not the constitutive law (the
heat balance, the latent heat solved together with the fraction, the
Clausius-Clapeyron shift, the constrained mechanics, the load cell) and
changes the two things the cosine family fixes:

* **steepness** -- Tanaka (1986) exponential kinetics, with effective
  temperature T* = T - sigma/C (the Clausius-Clapeyron shift):

  - heating (M -> A): xi_H(T*) = exp(-k_A (T* - A_s)) above A_s, 1 below,
    k_A = ln(100) / (A_f - A_s);
  - cooling (A -> M): xi_C(T*) = 1 - exp(-k_M (M_s - T*)) below M_s, 0 above,
    k_M = ln(100) / (M_s - M_f).

  (1 % of the transformation is left at A_f and M_f, the usual choice for
  Tanaka's constants a_A = ln(0.01)/(A_s - A_f), a_M = ln(0.01)/(M_s - M_f).)
  The branch starts at full slope k_A at A_s, where the cosine starts flat,
  and its steepest slope is ln(100)/(pi/2) = 2.93 times the cosine's.

* **how branches form** -- the wire as sublayers in the manner of Ikuta,
  Tsukamoto & Hirose (1991): each layer is martensite or austenite and
  changes phase at its own temperatures, the layers ordered so that the one
  that reverts last on heating is the first to re-form on cooling.  The
  state is then the share of layers reverted, and a branch after a reversal
  is flat until the effective temperature reaches the first layer that can
  change, then runs along the major curve itself:

  - heating: xi = min(xi_now, xi_H(T*));
  - cooling: xi = max(xi_now, xi_C(T*)).

  A minor loop therefore rejoins the major loop (and returns to its
  reversal point), where the cosine family's scaled branch runs inside it.
  The ordering of the layers and this continuous form are this package's
  reading of the sublayer idea, not equations from the paper.

Pure ``math`` per sample, as the cosine wire (same speed).
"""
import math

from sma_hw.plant.params import WireParams
from sma_hw.plant.wire import _HEATING, SmaWire

#: ln(100): Tanaka's constants leave 1 % of the transformation at A_f and M_f
LN_100 = math.log(100.0)


class SublayerWire(SmaWire):
    """A wire with Tanaka exponential kinetics and sublayer branches (same interface)."""

    def __init__(self, params: WireParams, seed: int = 0) -> None:
        """Build the wire cold (ambient, fully martensite, preloaded, 0 A)."""
        self._k_a = LN_100 / (params.austenite_finish - params.austenite_start)
        self._k_m = LN_100 / (params.martensite_start - params.martensite_finish)
        super().__init__(params, seed)

    def _start_branch(self, direction: int, xi: float, temp: float) -> None:
        """Turn round: a sublayer wire needs only the direction (its state is xi)."""
        self._mode = direction
        self._origin_xi = xi

    def _austenite_left(self, teff: float) -> float:
        """Major heating curve, Tanaka: martensite left at effective temperature ``teff``."""
        excess = teff - self.params.austenite_start
        if excess <= 0.0:
            return 1.0
        return math.exp(-self._k_a * excess)

    def _martensite_made(self, teff: float) -> float:
        """Major cooling curve, Tanaka: martensite formed at effective temperature ``teff``."""
        below = self.params.martensite_start - teff
        if below <= 0.0:
            return 0.0
        return 1.0 - math.exp(-self._k_m * below)

    def _branch(self, direction: int, teff: float) -> float:
        """Martensite fraction after a move to ``teff``: only layers past their threshold move."""
        if direction == _HEATING:
            return min(self.martensite, self._austenite_left(teff))
        return max(self.martensite, self._martensite_made(teff))
