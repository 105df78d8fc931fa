"""
Physical constants of one SMA wire on its load cell, all in SI units.

One frozen dataclass holds every number the simulator uses, so a preset is
just a set of values and every override is visible in one place.  Each
field carries its unit and meaning (``metadata``, shown by ``sim_plant
--help``); the section comments say where the values come from.
Temperatures are in degrees Celsius because transformation temperatures
are quoted that way everywhere.
"""
from dataclasses import asdict, dataclass, field, fields
import math
from typing import Any, Dict, Optional

from sma_control.core.units import GRAM_FORCE


def _field(default: float, unit: str, doc: str):
    """Return a WireParams field with its default, ``metadata['unit']`` and ``['doc']``."""
    return field(default=default, metadata={'unit': unit, 'doc': doc})


@dataclass(frozen=True)
class WireParams:
    """A Flexinol-type NiTi wire, fixed at one end and held by a load cell at the other."""

    # --- geometry (paper, section II: 0.008 in Flexinol, 180 mm) -------------------
    diameter: float = _field(0.203e-3, 'm', 'wire diameter')
    length: float = _field(0.180, 'm', 'free length between the clamps')

    # --- thermal (Dynalloy datasheet) --------------------------------------------
    density: float = _field(6450.0, 'kg/m^3', 'density')
    specific_heat: float = _field(837.0, 'J/(kg K)', 'specific heat')
    latent_heat: float = _field(24.2e3, 'J/kg', 'latent heat, absorbed M->A, released A->M')
    resistivity_martensite: float = _field(80e-8, 'ohm m',
                                           'electrical resistivity, martensite (80 uohm cm)')
    resistivity_austenite: float = _field(100e-8, 'ohm m',
                                          'electrical resistivity, austenite (100 uohm cm)')
    heat_transfer: float = _field(64.0, 'W/(m^2 K)',
                                  'heat transfer coefficient, convection + radiation, lumped')
    ambient_temperature: float = _field(25.0, 'degC', 'ambient temperature')

    # --- transformation (Liang-Rogers cosine kinetics), at zero stress ---------------
    austenite_start: float = _field(88.0, 'degC', 'austenite start temperature A_s at zero stress')
    austenite_finish: float = _field(98.0, 'degC',
                                     'austenite finish temperature A_f at zero stress')
    martensite_start: float = _field(72.0, 'degC',
                                     'martensite start temperature M_s at zero stress')
    martensite_finish: float = _field(62.0, 'degC',
                                      'martensite finish temperature M_f at zero stress')
    stress_slope_austenite: float = _field(10e6, 'Pa/K', 'Clausius-Clapeyron stress slope C_A')
    stress_slope_martensite: float = _field(10e6, 'Pa/K', 'Clausius-Clapeyron stress slope C_M')

    # --- mechanics: sigma = E(xi) (eps - eps_L xi) -------------------------------------
    modulus_austenite: float = _field(75e9, 'Pa', 'Young modulus E_A of austenite')
    modulus_martensite: float = _field(28e9, 'Pa', 'Young modulus E_M of martensite')
    transformation_strain: float = _field(0.04, '', 'recoverable transformation strain eps_L')
    series_stiffness: float = _field(2.0e5, 'N/m',
                                     'stiffness of load cell + fixture in series with the wire')
    preload: float = _field(295 * GRAM_FORCE, 'N', 'tension at ambient, 0 A, fully martensite')

    # --- actuator limit (paper: maximum operating current 400 mA) ----------------------
    max_current: float = _field(0.4, 'A', 'actuator limit: the simulator never applies more')

    # --- sensor (paper: 5 kg NBC load cell, 2 g resolution, NI USB-6008 12-bit) ----------
    load_cell_capacity: float = _field(5000 * GRAM_FORCE, 'N',
                                       'full scale of the load-cell ADC range')
    load_cell_resolution: float = _field(2 * GRAM_FORCE, 'N', "the load cell's own resolution")
    adc_bits: int = _field(12, 'bits', 'load-cell ADC resolution')
    noise_std: float = _field(0.005, 'N',
                              'additive white noise before quantisation (standard deviation)')
    drift_rate: float = _field(0.0, 'N/s', 'slow zero drift of the load cell')

    # --- integration -------------------------------------------------------------------
    max_substep: float = _field(0.0125, 's',
                                'longest internal integration step (4 per 20 Hz sample)')

    def __post_init__(self) -> None:
        """Refuse parameter sets the physics cannot run, naming the field."""
        problem = self.validate()
        if problem is not None:
            raise ValueError('invalid WireParams: ' + problem)

    def validate(self) -> Optional[str]:
        """Return why these parameters are unusable, or None if they are fine."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'{f.name} must be a number, got {value!r}'
            if not math.isfinite(value):
                return f'{f.name} must be finite, got {value!r}'
        positive = ('diameter', 'length', 'density', 'specific_heat', 'resistivity_martensite',
                    'resistivity_austenite', 'heat_transfer', 'stress_slope_austenite',
                    'stress_slope_martensite', 'modulus_austenite', 'modulus_martensite',
                    'transformation_strain', 'series_stiffness', 'preload', 'max_current',
                    'load_cell_capacity', 'load_cell_resolution', 'max_substep')
        for name in positive:
            if getattr(self, name) <= 0.0:
                return f'{name} must be > 0, got {getattr(self, name)!r}'
        for name in ('latent_heat', 'noise_std'):
            if getattr(self, name) < 0.0:
                return f'{name} must be >= 0, got {getattr(self, name)!r}'
        if int(self.adc_bits) != self.adc_bits or not 1 <= self.adc_bits <= 32:
            return f'adc_bits must be an integer in 1..32, got {self.adc_bits!r}'
        if self.austenite_finish <= self.austenite_start:
            return 'austenite_finish must be above austenite_start'
        if self.martensite_start <= self.martensite_finish:
            return 'martensite_start must be above martensite_finish'
        if self.preload >= self.load_cell_capacity:
            return 'preload must be below load_cell_capacity'
        cold = self.martensite_finish + self.preload_stress / self.stress_slope_martensite
        if self.ambient_temperature >= cold:
            return (f'ambient_temperature {self.ambient_temperature} degC must be below the '
                    f'martensite finish under preload ({cold:.1f} degC), or the wire is not '
                    'martensite at rest')
        return None

    # --- derived quantities ------------------------------------------------------------
    @property
    def area(self) -> float:
        """Cross-section [m^2]."""
        return math.pi * self.diameter ** 2 / 4.0

    @property
    def preload_stress(self) -> float:
        """Stress at rest [Pa]."""
        return self.preload / self.area

    @property
    def thermal_time_constant(self) -> float:
        """Return rho A c / (h pi d) [s], the convective time constant without latent heat."""
        return self.density * self.specific_heat * self.diameter / (4.0 * self.heat_transfer)

    def resistance(self, martensite: float) -> float:
        """Electrical resistance of the whole wire [ohm] at a martensite fraction."""
        rho = self.resistivity_austenite + martensite * (
            self.resistivity_martensite - self.resistivity_austenite)
        return rho * self.length / self.area

    def as_dict(self) -> Dict[str, Any]:
        """All fields by name (for printing and for ROS parameter declaration)."""
        return asdict(self)
