"""
A shape-memory-alloy wire held at (almost) constant length by a load cell.

Why a physical model and not a transfer function: the controller comparison
only means something if the plant has the wire's own nonlinearity
(heating power ~ I^2, a transformation band that saturates) and its thermal
hysteresis, with minor loops when the current reverses mid-way.

Per substep (fixed length ``dt / n``):

1. Heat balance per unit length, rho A c dT/dt = I^2 R'(xi) - h pi d (T - T_amb),
   integrated exactly for the substep (the power is frozen at the substep's
   start, so the update is unconditionally stable).
2. Latent heat and the martensite fraction are solved together, implicitly:
   xi = branch(T_pred + (dH/c)(xi - xi_old) - sigma(xi)/C), where the branch is
   Liang-Rogers cosine kinetics started at the last reversal point and sigma(xi)
   the tension of the constrained wire.  The residual is monotonic in xi, so a
   bracketed root search always converges.
3. Tension from sigma = E(xi)(eps - eps_L xi), E(xi) = E_A + xi (E_M - E_A), with the
   wire in series with the load-cell stiffness and the fixed total length set by
   the preload.

Everything is scalar ``math`` (no numpy per sample): the simulator must run far
faster than real time inside a ROS node and in tests.
"""
import math
import random

from sma_hw.plant.params import WireParams

_HEATING = 1
_COOLING = -1
_XI_TOL = 1e-10


class SmaWire:
    """One wire: step it with a current, read its load cell."""

    def __init__(self, params: WireParams, seed: int = 0) -> None:
        """Build the wire cold (ambient, fully martensite, preloaded, 0 A)."""
        self.params = params
        self.seed = int(seed)
        p = params
        self._area = p.area
        self._capacity = p.density * p.area * p.specific_heat      # J/(m K)
        self._loss = p.heat_transfer * math.pi * p.diameter         # W/(m K)
        self._r_mart = p.resistivity_martensite / p.area            # ohm/m
        self._r_aust = p.resistivity_austenite / p.area             # ohm/m
        self._latent = p.latent_heat / p.specific_heat              # K per unit of xi
        # Constrained mechanics: the wire and the series stiffness k share one
        # total length; eps0 is the wire strain that total length imposes at
        # zero tension, fixed so that the cold, fully martensitic wire carries
        # exactly the preload.
        self._compliance = p.area / (p.series_stiffness * p.length)   # 1/Pa
        e_m = p.modulus_martensite
        self._eps0 = (p.transformation_strain
                      + p.preload_stress * (1.0 + e_m * self._compliance) / e_m)
        self._a_width = math.pi / (p.austenite_finish - p.austenite_start)
        self._m_width = math.pi / (p.martensite_start - p.martensite_finish)
        self._lsb = p.load_cell_capacity / (2 ** int(p.adc_bits))
        self._max_code = 2 ** int(p.adc_bits) - 1
        self._decay_cache = {}
        self.reset()

    # --- state ----------------------------------------------------------------------
    def reset(self) -> None:
        """Return to cold, zero current; the noise sequence restarts from the seed."""
        self.temperature = self.params.ambient_temperature
        self.martensite = 1.0
        self.current = 0.0
        self.time = 0.0
        self._mode = _COOLING
        self._origin_xi = 1.0
        self._origin_progress = 1.0   # cooling progress m at the branch origin
        self._rng = random.Random(self.seed)
        self.tension = self._stress(self.martensite) * self._area

    @property
    def stress(self) -> float:
        """Axial stress in the wire [Pa]."""
        return self.tension / self._area

    @property
    def resistance(self) -> float:
        """Electrical resistance of the wire now [ohm]."""
        return self.params.resistance(self.martensite)

    # --- dynamics -------------------------------------------------------------------
    def clamp_current(self, current: float) -> float:
        """Return the current the driver can actually apply: [0, max_current]; NaN gives 0."""
        try:
            value = float(current)
        except (TypeError, ValueError):
            return 0.0
        if value != value or value <= 0.0:
            return 0.0
        return min(value, self.params.max_current)

    def step(self, current: float, dt: float) -> None:
        """Hold ``current`` [A] (clamped to [0, max_current]) for ``dt`` seconds."""
        dt = float(dt)
        if not dt >= 0.0 or math.isinf(dt):
            raise ValueError(f'dt must be a finite duration >= 0 s, got {dt!r}')
        self.current = self.clamp_current(current)
        if dt == 0.0:
            return
        n = max(1, int(math.ceil(dt / self.params.max_substep - 1e-9)))
        h = dt / n
        decay = self._decay_cache.get(h)
        if decay is None:
            decay = math.exp(-h * self._loss / self._capacity)
            if len(self._decay_cache) < 64:
                self._decay_cache[h] = decay
        i2 = self.current * self.current
        for _ in range(n):
            self._substep(i2, decay)
        self.time += dt
        self.tension = self._stress(self.martensite) * self._area

    def _substep(self, i2: float, decay: float) -> None:
        xi = self.martensite
        temp = self.temperature
        power = i2 * (self._r_aust + xi * (self._r_mart - self._r_aust))
        t_inf = self.params.ambient_temperature + power / self._loss
        t_pred = t_inf + (temp - t_inf) * decay
        if t_pred > temp:
            direction = _HEATING
        elif t_pred < temp:
            direction = _COOLING
        else:
            return
        if direction != self._mode:
            self._start_branch(direction, xi, temp)
        new_xi = self._solve_fraction(direction, xi, t_pred)
        self.martensite = new_xi
        self.temperature = t_pred + self._latent * (new_xi - xi)

    def _start_branch(self, direction: int, xi: float, temp: float) -> None:
        """Start a new branch at a reversal, from the fraction reached (minor loop)."""
        self._mode = direction
        self._origin_xi = xi
        sigma = self._stress(xi)
        p = self.params
        if direction == _HEATING:
            self._origin_progress = self._austenite_left(temp - sigma / p.stress_slope_austenite)
        else:
            self._origin_progress = self._martensite_made(temp - sigma / p.stress_slope_martensite)

    def _austenite_left(self, teff: float) -> float:
        """Major heating curve: martensite left at effective temperature ``teff`` (1 -> 0)."""
        p = self.params
        if teff <= p.austenite_start:
            return 1.0
        if teff >= p.austenite_finish:
            return 0.0
        return 0.5 * (1.0 + math.cos(self._a_width * (teff - p.austenite_start)))

    def _martensite_made(self, teff: float) -> float:
        """Major cooling curve: fraction of the way to martensite at ``teff`` (0 -> 1)."""
        p = self.params
        if teff >= p.martensite_start:
            return 0.0
        if teff <= p.martensite_finish:
            return 1.0
        return 0.5 * (1.0 + math.cos(self._m_width * (teff - p.martensite_finish)))

    def _branch(self, direction: int, teff: float) -> float:
        """Martensite fraction on the current branch at effective temperature ``teff``."""
        xi_r = self._origin_xi
        origin = self._origin_progress
        if direction == _HEATING:
            if origin <= 1e-12:
                return xi_r
            return xi_r * min(1.0, self._austenite_left(teff) / origin)
        if origin >= 1.0 - 1e-12:
            return xi_r
        made = self._martensite_made(teff)
        return xi_r + (1.0 - xi_r) * max(0.0, (made - origin) / (1.0 - origin))

    def _solve_fraction(self, direction: int, xi_old: float, t_pred: float) -> float:
        """Solve xi = branch(T(xi) - sigma(xi)/C) with T(xi) carrying the latent heat."""
        slope = (self.params.stress_slope_austenite if direction == _HEATING
                 else self.params.stress_slope_martensite)
        latent = self._latent

        def residual(xi: float) -> float:
            teff = t_pred + latent * (xi - xi_old) - self._stress(xi) / slope
            return xi - self._branch(direction, teff)

        r_old = residual(xi_old)
        if abs(r_old) <= _XI_TOL:
            return xi_old
        # residual is increasing in xi; heating moves xi down, cooling up.
        if direction == _HEATING:
            lo, hi, f_hi = 0.0, xi_old, r_old
            f_lo = residual(lo)
            if f_lo >= 0.0:
                return lo
        else:
            lo, hi, f_lo = xi_old, 1.0, r_old
            f_hi = residual(hi)
            if f_hi <= 0.0:
                return hi
        # Illinois false position: bracketed, superlinear.
        side = 0
        x = lo
        for _ in range(60):
            x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            f = residual(x)
            if abs(f) <= _XI_TOL or hi - lo <= _XI_TOL:
                break
            if f > 0.0:
                hi, f_hi = x, f
                if side == 1:
                    f_lo *= 0.5
                side = 1
            else:
                lo, f_lo = x, f
                if side == -1:
                    f_hi *= 0.5
                side = -1
        return min(1.0, max(0.0, x))

    def _stress(self, xi: float) -> float:
        """Stress of the constrained wire [Pa] at martensite fraction ``xi``."""
        p = self.params
        modulus = p.modulus_austenite + xi * (p.modulus_martensite - p.modulus_austenite)
        strain = self._eps0 - p.transformation_strain * xi
        return modulus * strain / (1.0 + modulus * self._compliance)

    # --- sensor ---------------------------------------------------------------------
    def measure(self) -> float:
        """Load-cell reading [N]: drift and noise, 2 g resolution, then 12-bit ADC codes."""
        return self.sense(self.tension)

    def sense(self, force: float) -> float:
        """Return what the load cell reads [N] when ``force`` pulls on it (the sensor chain)."""
        p = self.params
        value = force + p.drift_rate * self.time
        if p.noise_std > 0.0:
            value += self._rng.gauss(0.0, p.noise_std)
        value = round(value / p.load_cell_resolution) * p.load_cell_resolution
        code = min(self._max_code, max(0, int(round(value / self._lsb))))
        return code * self._lsb
