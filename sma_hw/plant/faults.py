"""
Injected rig faults of the simulated wire, for tests and rehearsals (pure python).

``sim_plant -p fault:=NAME -p fault_at:=SECONDS`` runs the wire as usual
until ``fault_at`` seconds of the wire's simulated time (in lockstep the
force stamps; in wall time the seconds since activation), then the load
cell reads something else:

* ``slack_wire``: the wire stops pulling on the load cell (slipped at a
  clamp, a broken crimp): the cell reads the rig's preload through its own
  sensor chain (drift, noise, resolution, ADC codes) whatever the wire does;
* ``stuck_load_cell``: the reading freezes at its first value at or after
  ``fault_at`` (a hung amplifier or converter);
* ``dead_load_cell``: the cell reads 0 N plus its noise (unpowered, a cut
  cable); on this rig's ADC, 0 N is the bottom of the range, so the rig
  sees a saturated reading.

The wire itself is integrated as before: heating goes on heating it.
"""
from dataclasses import dataclass
import math
from typing import Optional

from sma_hw.plant.wire import SmaWire

FAULTS = ('none', 'slack_wire', 'stuck_load_cell', 'dead_load_cell')


@dataclass(frozen=True)
class FaultSpec:
    """Which fault, and when it starts [s of the wire's simulated time]."""

    kind: str = 'none'
    at: float = 0.0

    def validate(self) -> Optional[str]:
        """Return why this fault cannot be injected, or None."""
        if self.kind not in FAULTS:
            return f'unknown fault {self.kind!r}; choose one of: {", ".join(FAULTS)}'
        if isinstance(self.at, bool) or not isinstance(self.at, (int, float)) \
                or not math.isfinite(self.at) or self.at < 0.0:
            return f'fault_at must be a finite time >= 0 s, got {self.at!r}'
        return None


class FaultyLoadCell:
    """The load cell of one wire, with the fault ``spec`` from its time on."""

    def __init__(self, spec: FaultSpec = FaultSpec()) -> None:
        problem = spec.validate()
        if problem:
            raise ValueError(problem)
        self.spec = spec
        self._frozen: Optional[float] = None

    def active(self, wire: SmaWire) -> bool:
        """Tell whether the fault acts at the wire's present time."""
        return self.spec.kind != 'none' and wire.time >= self.spec.at - 1e-9

    def measure(self, wire: SmaWire) -> float:
        """Return the reading [N] of ``wire``'s load cell now."""
        if not self.active(wire):
            return wire.measure()
        kind = self.spec.kind
        if kind == 'slack_wire':
            return wire.sense(wire.params.preload)
        if kind == 'dead_load_cell':
            return wire.sense(0.0)
        if self._frozen is None:             # stuck_load_cell
            self._frozen = wire.measure()
        return self._frozen
