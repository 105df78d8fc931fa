"""
The rig's per-command and per-sample sequence (``sma_hw.rig_rules``), tested without ROS.

The order of the steps is what the rule is: the watchdog's 0 A goes out
before the load cell is read, a fault's 0 A after; a failed backend call is
counted and told, and the sequence goes on.  ``Recorder`` is a fake backend
(a load cell and current source that only write down what they are asked)
because the order of calls is what is under test; the simulated wire is
used where the physics matters.
"""
from typing import List, Optional, Tuple

import pytest

from sma_hw.backends import ForceSample, RigBackend, SimulatedRig
from sma_hw.drivers.base import DriverError
from sma_hw.plant.faults import FaultSpec
from sma_hw.plant.presets import preset
from sma_hw.rig_rules import fault_message, RigRules, watchdog_message
from sma_hw.safety import SafetyConfig
from sma_loop.engine import WirePlant

CONFIG = SafetyConfig(max_current=0.4, command_timeout=0.5, max_force=15.0)


class Recorder(RigBackend):
    """A fake rig: reads the next force of ``forces``, and logs every call in ``calls``."""

    def __init__(self, forces=(5.0,), fail: Tuple[str, ...] = ()) -> None:
        self.forces = list(forces)
        self.fail = set(fail)             # 'apply', 'sample': those calls raise DriverError
        self.calls: List[tuple] = []

    def open(self) -> str:
        """Nothing to open."""
        return 'recorder'

    def sample(self, t: float) -> ForceSample:
        """Log the read; raise if asked to."""
        self.calls.append(('sample', t))
        if 'sample' in self.fail:
            raise DriverError('read failed')
        force = self.forces.pop(0) if len(self.forces) > 1 else self.forces[0]
        return ForceSample(force, False, force)

    def apply(self, current: float, t: float) -> float:
        """Log the write; raise if asked to."""
        self.calls.append(('apply', current, t))
        if 'apply' in self.fail:
            raise DriverError('write failed')
        return current

    def close(self) -> None:
        """Nothing to close."""


class Host:
    """A host that writes down what it is told."""

    def __init__(self, rules: Optional[RigRules] = None) -> None:
        self.told: List[tuple] = []
        self.rules = rules

    def current_applied(self, current: float) -> None:
        """Log a published current."""
        self.told.append(('current', current))

    def rig_event(self, event: str, message: str) -> None:
        """Log an event."""
        self.told.append((event, message))

    def driver_failed(self, exc: DriverError) -> None:
        """Log a failure and the count in a row at that moment."""
        self.told.append(('driver', str(exc), self.rules.failures))


def rules_on(backend: RigBackend, config: SafetyConfig = CONFIG) -> Tuple[RigRules, Host]:
    host = Host()
    rules = RigRules(backend, config, host=host)
    host.rules = rules
    rules.activate()
    return rules, host


def test_a_command_is_limited_then_applied_and_published():
    rig = Recorder()
    rules, host = rules_on(rig)
    assert rules.command(0.3, 1.0) == 0.3 and rules.applied == 0.3
    assert rules.command(2.0, 1.1) == 0.4                     # clamped to max_current
    assert rules.command(float('nan'), 1.2) == 0.0            # rejected: 0 A
    assert [c for c in rig.calls] == [('apply', 0.3, 1.0), ('apply', 0.4, 1.1),
                                      ('apply', 0.0, 1.2)]
    assert host.told[0] == ('current', 0.3)
    assert host.told[1][0] == 'clamped' and 'clamped to 0.4 A' in host.told[1][1]
    assert host.told[2] == ('current', 0.4)
    assert host.told[3][0] == 'rejected' and host.told[4] == ('current', 0.0)
    assert rules.supervisor.events['clamped'] == 1 and rules.supervisor.events['rejected'] == 1


def test_the_watchdog_writes_0_a_before_the_load_cell_is_read():
    rig = Recorder()
    rules, host = rules_on(rig)
    rules.command(0.3, 0.0)
    assert rules.sample(0.4) is not None and rules.applied == 0.3     # not yet
    rig.calls.clear()
    host.told.clear()
    sample = rules.sample(0.5)
    assert sample.force == 5.0
    assert rig.calls == [('apply', 0.0, 0.5), ('sample', 0.5)]
    assert host.told == [('watchdog', watchdog_message(CONFIG)), ('current', 0.0)]
    assert watchdog_message(CONFIG) == 'watchdog: no current_command for 0.5 s: 0 A'
    rules.sample(0.6)                                     # once per silence, not every sample
    assert rules.supervisor.events['watchdog'] == 1 and rules.applied == 0.0


def test_an_inactive_rig_times_the_watchdog_but_writes_nothing():
    rig = Recorder()
    rules, host = rules_on(rig)
    rules.command(0.3, 0.0)
    rig.calls.clear()
    rules.sample(1.0, active=False)
    assert rig.calls == [('sample', 1.0)]
    assert rules.supervisor.events['watchdog'] == 1 and rules.supervisor.watchdog_tripped


def test_an_overload_latches_and_writes_0_a_after_the_sample():
    rig = Recorder(forces=(5.0, 16.0, 5.0))
    rules, host = rules_on(rig)
    rules.command(0.3, 0.0)
    rules.sample(0.05)
    rig.calls.clear()
    host.told.clear()
    sample = rules.sample(0.1)
    assert sample.force == 16.0 and rules.last_sample is sample
    assert rig.calls == [('sample', 0.1), ('apply', 0.0, 0.1)]
    fault = rules.supervisor.fault
    assert fault.startswith('overload: force 16.000 N > max_force 15.000 N')
    assert host.told == [('fault', fault_message(fault)), ('current', 0.0)]
    assert fault_message(fault) == f'{fault}: 0 A until ~/reset_fault'
    assert rules.supervisor.fault_time == 0.1
    assert rules.command(0.3, 0.15) == 0.0                 # latched: commands give 0 A
    host.told.clear()
    rules.sample(0.2)                                        # told once, not at every sample
    assert [t for t in host.told if t[0] == 'fault'] == []


def test_a_saturated_reading_is_a_fault():
    class Saturated(Recorder):
        def sample(self, t):
            super().sample(t)
            return ForceSample(20.0, True, 20.0)

    rules, host = rules_on(Saturated())
    rules.command(0.2, 0.0)
    rules.sample(0.05)
    assert rules.supervisor.fault.startswith('load-cell ADC saturated')
    assert rules.applied == 0.0 and rules.supervisor.events['saturation'] == 1


def test_driver_failures_are_counted_in_a_row_told_and_the_sequence_goes_on():
    rig = Recorder(fail=('apply',))
    rules, host = rules_on(rig)
    rules.command(0.3, 0.0)
    assert rules.applied == 0.0 and rules.failures == 1
    assert host.told == [('driver', 'write failed', 1)]
    host.told.clear()
    rig.calls.clear()
    sample = rules.sample(0.5)           # the watchdog's 0 A fails, the sample is still taken
    assert sample is not None and rig.calls == [('apply', 0.0, 0.5), ('sample', 0.5)]
    assert [t[0] for t in host.told] == ['watchdog', 'driver']
    assert rules.failures == 0           # the read that worked ends the run of failures
    rig.fail = {'sample'}
    assert rules.sample(0.55) is None and rules.failures == 1
    assert rules.sample(0.6) is None and rules.failures == 2
    assert rules.last_sample is sample
    rules.activate()
    assert rules.failures == 0


def test_without_a_host_a_driver_error_is_raised():
    rules = RigRules(Recorder(fail=('sample',)), CONFIG)
    with pytest.raises(DriverError, match='read failed'):
        rules.sample(0.0)


def test_the_acquisition_time_is_the_middle_of_the_read():
    ticks = iter([100, 300])
    rules, _ = rules_on(Recorder())
    rules.sample(0.0, clock=lambda: next(ticks))
    assert rules.acquired_ns == 200
    rules.sample(0.05)                   # no clock: nothing read, the last value stays
    assert rules.acquired_ns == 200


def test_zero_raises_what_the_backend_raises_and_a_new_rig_keeps_the_last_sample():
    rules, host = rules_on(Recorder(fail=('apply',)))
    with pytest.raises(DriverError):
        rules.zero(0.0)
    old = ForceSample(3.0, False, 3.0)
    fresh = RigRules(Recorder(), CONFIG, last_sample=old)
    assert fresh.last_sample is old and fresh.zero(0.0) == 0.0


def test_heating_without_effect_trips_on_the_simulated_wire():
    spec = FaultSpec('slack_wire', 1.0)
    rig = SimulatedRig(preset('paper_rig'), seed=0, fault=spec)
    rig.open()
    rules, host = rules_on(rig, SafetyConfig(heating_timeout=2.0))
    k = 0
    while not rules.supervisor.fault and k < 200:
        t = k * 0.05
        rules.command(0.4, t)
        rules.sample(t + 0.05)
        k += 1
    assert rules.supervisor.fault.startswith('heating without effect')
    assert rules.applied == 0.0 and 3.0 - 0.05 <= rules.supervisor.fault_time <= 3.1


def test_the_engine_runs_the_same_rules():
    plant = WirePlant('paper_rig', 0)
    plant.start()
    assert isinstance(plant.rules, RigRules) and plant.supervisor is plant.rules.supervisor
    assert plant.apply(1.0, 0.0) == pytest.approx(0.4)
    for k in range(1, 11):
        plant.sample(k * 0.05)
    assert plant.current == 0.0 and plant.supervisor.events['watchdog'] == 1
