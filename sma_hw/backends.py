"""
What a rig node samples and drives, in SI units (pure python, no ROS).

``hardware`` and ``sim_plant`` are the same node around different backends:
:class:`DriverRig` turns a raw :class:`~sma_hw.drivers.base.RigDriver` into
newtons and amperes through a :class:`~sma_hw.calibration.Calibration`;
:class:`SimulatedRig` runs the wire physics of ``sma_hw.plant``.  Both take
the time ``t`` [s] of every call, which only the simulation uses: it
integrates the wire from the previous call to ``t`` with the current that
was applied in between, so a command acts from the instant it arrives.
"""
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Dict, Optional

from sma_hw.calibration import Calibration
from sma_hw.drivers.base import RigDriver
from sma_hw.plant.families import check_family, DEFAULT_FAMILY, make_wire
from sma_hw.plant.faults import FaultSpec, FaultyLoadCell
from sma_hw.plant.params import WireParams
from sma_hw.plant.wire import SmaWire


#: longest stretch of simulated time integrated in one call [s]
MAX_CATCH_UP = 60.0


@dataclass(frozen=True)
class ForceSample:
    """One load-cell acquisition."""

    force: float       # N
    saturated: bool    # the converter was at a rail: the force is unknown
    signal: float      # raw reading in the backend's units (for calibration)


class RigBackend(ABC):
    """A load cell to sample and a current source to set."""

    @abstractmethod
    def open(self) -> str:
        """Start the rig at 0 A; return a one-line description (raise on failure)."""

    @abstractmethod
    def sample(self, t: float) -> ForceSample:
        """Take one force sample at time ``t``."""

    @abstractmethod
    def apply(self, current: float, t: float) -> float:
        """Apply ``current`` [A, already limited] from ``t``; return the current applied."""

    @abstractmethod
    def close(self) -> None:
        """Release the rig (0 A first); safe to call more than once."""

    def stats(self) -> Dict[str, object]:
        """Counters for /diagnostics."""
        return {}


class DriverRig(RigBackend):
    """A real rig: a driver plus its calibration."""

    def __init__(self, driver: RigDriver, calibration: Calibration,
                 max_current: float) -> None:
        self.driver = driver
        self.calibration = calibration
        self.max_current = max_current

    def open(self) -> str:
        """Open the driver and write the 0 A command."""
        identity = self.driver.open()
        self.apply(0.0, 0.0)
        return identity

    def sample(self, t: float) -> ForceSample:
        """Read the load cell and convert to newtons."""
        reading = self.driver.read()
        return ForceSample(self.calibration.force(reading.signal), reading.saturated,
                           reading.signal)

    def command_for(self, current: float) -> float:
        """Driver command for ``current``, never rounded above ``max_current``."""
        cal = self.calibration
        target = cal.command(min(max(current, 0.0), self.max_current))
        command = self.driver.quantize(target)
        if cal.current(command) > self.max_current + 1e-12:
            command = self.driver.quantize(command - self.driver.command_step)
        return command

    def apply(self, current: float, t: float) -> float:
        """Write the command; return the current it corresponds to (>= 0)."""
        written = self.driver.write(self.command_for(current))
        return max(0.0, self.calibration.current(written))

    def close(self) -> None:
        """Write 0 A, then release the driver even if that failed."""
        try:
            self.apply(0.0, 0.0)
        finally:
            self.driver.close()

    def stats(self) -> Dict[str, object]:
        """Return the driver's counters."""
        return self.driver.stats()


class SimulatedRig(RigBackend):
    """
    The simulated wire of ``sma_hw.plant`` on a simulated load cell (``fault``: injected).

    ``physics``: the wire's family (``sma_hw.plant.families``), the cosine one by default.
    """

    def __init__(self, params: WireParams, seed: int = 0, name: str = 'wire',
                 fault: FaultSpec = FaultSpec(), physics: str = DEFAULT_FAMILY) -> None:
        self.params = params
        self.physics = check_family(physics)
        self.seed = seed
        self.name = name
        self.fault = fault
        self.wire: Optional[SmaWire] = None
        self.load_cell = FaultyLoadCell(fault)
        self._current = 0.0
        self._time: Optional[float] = None
        self._full_scale = params.load_cell_capacity * (1.0 - 2.0 ** -params.adc_bits)

    def open(self) -> str:
        """Start a cold wire at 0 A."""
        self.wire = make_wire(self.physics, self.params, seed=self.seed)
        self.load_cell = FaultyLoadCell(self.fault)
        self._current = 0.0
        self._time = None
        fault = ('' if self.fault.kind == 'none'
                 else f', fault {self.fault.kind} at {self.fault.at:g} s')
        physics = '' if self.physics == DEFAULT_FAMILY else f'{self.physics} physics, '
        return (f'simulated {self.name} wire ({physics}seed {self.seed}, '
                f'max_current {self.params.max_current:g} A{fault})')

    def _advance(self, t: float) -> None:
        if self._time is not None and t > self._time:
            # after a long inactive gap (wall time) a minute at the held current is
            # already the steady state (time constants are seconds): integrate no more
            self.wire.step(self._current, min(t - self._time, MAX_CATCH_UP))
        if self._time is None or t > self._time:
            self._time = t

    def sample(self, t: float) -> ForceSample:
        """Integrate the wire up to ``t`` and read the simulated load cell."""
        self._advance(t)
        force = self.load_cell.measure(self.wire)
        saturated = force <= 0.0 or force >= self._full_scale
        return ForceSample(force, saturated, force)

    def apply(self, current: float, t: float) -> float:
        """Hold ``current`` from ``t`` on; the wire's own limit applies too."""
        self._advance(t)
        self._current = self.wire.clamp_current(current)
        return self._current

    def close(self) -> None:
        """Switch the simulated current off."""
        self._current = 0.0

    def stats(self) -> Dict[str, object]:
        """Return the true state of the simulated wire (a real rig has none)."""
        if self.wire is None:
            return {}
        return {'sim_tension_N': f'{self.wire.tension:.4f}',
                'sim_temperature_C': f'{self.wire.temperature:.2f}',
                'sim_martensite': f'{self.wire.martensite:.4f}',
                'sim_fault': (self.fault.kind if self.load_cell.active(self.wire)
                              else 'none')}
