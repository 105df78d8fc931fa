"""
Heating without effect, pure: the rig's rule, the injected plant faults, the controller's watch.

The rule on the rig (``sma_hw/heating.py`` through ``SafetySupervisor.check_sample``),
the faults of ``sma_hw/plant/faults.py`` on the simulated wire, the in-process
engine that runs the rig's rule on every demo trajectory, and the controller's
WARN (``sma_control/core/heating_watch.py`` in the ``InputSupervisor``).
"""
import math

import pytest

from sma_control.core.parameters import read_controller_file
from sma_control.core.parameters import config_from_parameters, validate_parameters
from sma_control.core.supervisor import InputSupervisor, OK, SupervisorConfig, WARN
from sma_control.trajectories import paper_trajectories, Waveform
from sma_hw.backends import SimulatedRig
from sma_hw.plant.faults import FaultSpec, FaultyLoadCell
from sma_hw.plant.presets import preset
from sma_hw.plant.wire import SmaWire
from sma_hw.safety import SafetyConfig, SafetySupervisor
from sma_loop.engine import LoopController, run_loop, WirePlant
from sma_loop.model_files import CONTROLLERS, model_file, PRESETS

T = 0.05   # s, the default sample period


def supervisor(**kw) -> SafetySupervisor:
    return SafetySupervisor(SafetyConfig(**kw))


def feed(sup: SafetySupervisor, forces, currents, start: float = 0.0):
    """Feed samples at 20 Hz; return the time of the first one that latched a fault, or None."""
    for k, (force, current) in enumerate(zip(forces, currents)):
        t = start + k * T
        if sup.check_sample(force, False, current, t):
            return t
    return None


# --- the rig's rule ------------------------------------------------------------------------
def test_full_current_on_a_force_at_rest_trips_after_the_timeout_and_latches():
    sup = supervisor()                                 # defaults: 0.9 x 0.4 A, 20 s, 0.5 N
    n = int(30 / T)
    tripped = feed(sup, [2.9] + [2.9 + 0.01 * (k % 3) for k in range(n)], [0.0] + [0.4] * n)
    assert tripped == pytest.approx(T + 20.0)          # the first high sample starts the clock
    assert sup.fault.startswith('heating without effect: 0.40 A for 20.0 s, force 2.9')
    assert '(< 0.5 N)' in sup.fault
    assert sup.events['heating'] == 1
    assert sup.fault_time == pytest.approx(T + 20.0)
    assert sup.command(0.3, 31.0).current == 0.0       # latched: commands give 0 A
    assert not sup.check_sample(2.9, False, 0.4, 31.05)  # counted once
    assert sup.events['heating'] == 1


def test_a_force_that_rises_and_stays_up_never_trips_even_held_for_long():
    sup = supervisor()
    rise = [2.9 + min(k * 0.02, 8.0) for k in range(int(600 / T))]   # 8 N above rest, held
    assert feed(sup, rise, [0.4] * len(rise)) is None
    assert not sup.fault


def test_a_rise_just_short_of_min_rise_trips_and_one_at_it_does_not():
    short = supervisor()
    assert feed(short, [2.9] + [3.39] * 500, [0.0] + [0.4] * 500) is not None
    enough = supervisor()
    assert feed(enough, [2.9] + [3.4] * 500, [0.0] + [0.4] * 500) is None


def test_below_the_threshold_current_is_not_watched():
    sup = supervisor()
    n = int(100 / T)
    assert feed(sup, [2.9] * n, [0.359] * n) is None   # 0.9 x 0.4 A = 0.36 A
    assert feed(supervisor(), [2.9] * n, [0.36] * n) is not None


def test_a_dip_below_the_threshold_restarts_the_clock():
    sup = supervisor()
    currents = ([0.4] * int(15 / T) + [0.2] + [0.4] * int(15 / T))
    assert feed(sup, [2.9] * len(currents), currents) is None
    assert sup.heating.unanswered(30.0) == pytest.approx(15.0 - T, abs=1e-6)


def test_the_force_falling_back_to_rest_under_full_current_trips_a_timeout_later():
    """A slack wire during a hold: the wire had answered, then stops."""
    sup = supervisor()
    held = [2.9] + [9.0] * int(60 / T)
    slack = [2.9] * int(30 / T)
    tripped = feed(sup, held + slack, [0.0] + [0.4] * (len(held) - 1 + len(slack)))
    last_answer = (len(held) - 1) * T
    assert tripped == pytest.approx(last_answer + 20.0)   # a timeout after the last answer


def test_reset_fault_clears_the_latch_and_the_clock_restarts():
    sup = supervisor(heating_timeout=5.0)
    t = feed(sup, [2.9] * 200, [0.4] * 200)
    assert t == pytest.approx(5.0)
    assert sup.reset_fault(2.9, False) is None
    assert not sup.fault and sup.fault_time is None
    again = feed(sup, [2.9] * 200, [0.4] * 200, start=t + T)
    assert again == pytest.approx(t + T + 5.0)         # a whole timeout again
    assert sup.events['heating'] == 2


def test_the_rest_force_is_the_lowest_force_and_restart_forgets_it():
    sup = supervisor(heating_timeout=1.0)
    feed(sup, [5.0, 3.0, 4.0], [0.0] * 3)
    assert sup.heating.rest == 3.0
    assert feed(sup, [3.6] * 100, [0.4] * 100, start=1.0) is None   # 0.6 N above the rest
    sup.heating.restart()
    assert sup.heating.rest is None
    assert feed(sup, [3.6] * 100, [0.4] * 100, start=10.0) is not None   # rest now 3.6 N


def test_overload_is_checked_first_and_non_finite_forces_are_left_to_it():
    sup = supervisor(max_force=10.0)
    assert sup.check_sample(math.nan, False, 0.4, 0.0)
    assert 'overload' in sup.fault
    assert sup.heating.rest is None


@pytest.mark.parametrize('kw, text', [
    ({'heating_fraction': 0.0}, 'heating_fraction must be a finite number > 0'),
    ({'heating_fraction': 1.5}, 'heating_fraction must be in (0, 1]'),
    ({'heating_timeout': math.inf}, 'heating_timeout must be a finite number > 0'),
    ({'heating_min_rise': -1.0}, 'heating_min_rise must be a finite number > 0'),
])
def test_unusable_heating_limits_are_refused(kw, text):
    with pytest.raises(ValueError, match=text.replace('(', r'\(').replace(']', r'\]')):
        supervisor(**kw)


def test_the_default_timeout_covers_the_slowest_healthy_rise_with_margin():
    """docs/safety.md: a cold wire at the threshold current answers well within the timeout."""
    config = SafetyConfig()
    for name in PRESETS:
        wire = SmaWire(preset(name), seed=0)
        rest, t = wire.tension, 0.0
        while wire.tension < rest + config.heating_min_rise:
            wire.step(config.heating_threshold, T)
            t += T
            assert t < config.heating_timeout / 1.5, f'{name}: no answer after {t:.1f} s'


# --- the injected faults of the simulated wire ---------------------------------------------------
def run_rig(fault: FaultSpec, current: float = 0.4, seconds: float = 10.0):
    rig = SimulatedRig(preset('paper_rig'), seed=0, fault=fault)
    rig.open()
    rig.apply(current, 0.0)
    samples = [rig.sample(k * T) for k in range(int(seconds / T) + 1)]
    return rig, samples


def test_slack_wire_reads_the_preload_while_the_wire_heats():
    rig, samples = run_rig(FaultSpec('slack_wire', 2.0))
    before = [s.force for s in samples[:int(2.0 / T)]]
    after = [s.force for s in samples[int(2.0 / T):]]
    assert max(before) > 5.0                           # heating pulled before the fault
    preload = rig.params.preload
    assert all(abs(f - preload) <= 0.03 for f in after)
    assert rig.wire.tension > 10.0                     # the wire itself is still hot
    assert rig.stats()['sim_fault'] == 'slack_wire'


def test_stuck_load_cell_freezes_at_its_reading_at_fault_at():
    rig, samples = run_rig(FaultSpec('stuck_load_cell', 0.5))
    frozen = samples[int(0.5 / T)].force
    assert {s.force for s in samples[int(0.5 / T):]} == {frozen}
    assert rig.wire.tension > frozen + 5.0             # the wire pulls on, unseen


def test_dead_load_cell_reads_zero_which_this_adc_reports_as_saturated():
    _, samples = run_rig(FaultSpec('dead_load_cell', 1.0))
    dead = samples[int(1.0 / T):]
    assert all(0.0 <= s.force <= 0.03 for s in dead)      # 0 N and its noise, two codes at most
    assert sum(s.saturated for s in dead) > 0.8 * len(dead)   # mostly the bottom rail
    assert not any(s.saturated for s in samples[:int(1.0 / T)])


def test_no_fault_reads_as_before():
    plain = SimulatedRig(preset('paper_rig'), seed=3)
    none = SimulatedRig(preset('paper_rig'), seed=3, fault=FaultSpec('none', 0.0))
    for rig in (plain, none):
        rig.open()
        rig.apply(0.4, 0.0)
    assert [plain.sample(k * T).force for k in range(100)] == \
        [none.sample(k * T).force for k in range(100)]


@pytest.mark.parametrize('spec, text', [
    (FaultSpec('loose', 1.0), "unknown fault 'loose'; choose one of: none, slack_wire"),
    (FaultSpec('slack_wire', -1.0), 'fault_at must be a finite time >= 0 s'),
    (FaultSpec('slack_wire', math.nan), 'fault_at must be a finite time >= 0 s'),
])
def test_bad_faults_are_refused(spec, text):
    assert text in spec.validate()
    with pytest.raises(ValueError, match='fault'):
        FaultyLoadCell(spec)


# --- the engine: the rig's rule on the demo and on a fault --------------------------------------
def demo_loop(name: str, controller: str) -> LoopController:
    kind, deadband = CONTROLLERS[controller]
    values = read_controller_file(model_file(kind, name, {}))
    if deadband:
        values['error_deadband'] = 0.1
    return LoopController.from_parameters(values)


@pytest.mark.parametrize('name', PRESETS)
def test_nothing_trips_on_the_demo_trajectories(name):
    for trajectory in paper_trajectories().values():
        for controller in CONTROLLERS:
            result = run_loop(demo_loop(name, controller), WirePlant(name, 0),
                              trajectory.waveform, trajectory.duration)
            assert result.completed, (name, trajectory.name, controller, result.failure)


@pytest.mark.parametrize('fault', ['slack_wire', 'stuck_load_cell'])
def test_the_engine_stops_a_faulted_loop_within_the_timeout(fault):
    fault_at = 1.0 if fault == 'slack_wire' else 0.0   # stuck: before the wire moved
    plant = WirePlant('paper_rig', 0, fault=FaultSpec(fault, fault_at))
    result = run_loop(demo_loop('paper_rig', 'gain_scheduled'), plant,
                      Waveform('constant', offset=8.0), 60.0)
    assert result.failure.startswith('heating without effect')
    tripped = plant.supervisor.fault_time
    assert 20.0 - T <= tripped - fault_at <= 21.0    # the last answer may be the sample before
    assert plant.current == 0.0


# --- the controller's watch --------------------------------------------------------------------
def controller_supervisor(**kw) -> InputSupervisor:
    sup = InputSupervisor(config_from_parameters({}), SupervisorConfig(**kw))
    sup.reference(8.0)
    return sup


def run_samples(sup: InputSupervisor, forces, start: float = T):
    """Answer force samples at 20 Hz; return (stamp, level, message) at every status change."""
    changes = []
    for k, force in enumerate(forces):
        stamp = start + k * T
        sup.force_sample(force, stamp)
        if sup.status_changed:
            status = sup.status()
            changes.append((stamp, status.level, status.message))
    return changes


def test_controller_warns_of_a_saturated_command_without_force_rise_and_clears_on_a_rise():
    sup = controller_supervisor()
    changes = run_samples(sup, [2.9] * int(25 / T))
    warned = [c for c in changes if c[1] == WARN]
    assert warned, changes
    stamp, _, message = warned[0]
    assert message == 'heating without effect: 0.40 A for 20.0 s, force rose 0.00 N'
    assert stamp == pytest.approx(T + T + 20.0)        # the first command is the second sample's
    assert sup.status().values['heating without effect warnings'] == 1
    assert any('slack wire, detached load cell' in n.text for n in sup.drain_notes())
    after = run_samples(sup, [3.5] * 5, start=26.0)
    assert after[0][1:] == (OK, 'controlling')


def test_controller_does_not_warn_while_the_force_keeps_rising_or_reaches_the_reference():
    sup = controller_supervisor()
    rising = [2.9 + 0.03 * k for k in range(int(200 / T))]      # 0.6 N/s, forever short
    assert all(c[1] != WARN for c in run_samples(sup, rising[:int(20 / T)]))
    sup = controller_supervisor()
    held = [7.7] * int(100 / T)                # within heating_min_rise of the reference
    assert all(c[1] != WARN for c in run_samples(sup, held))


def test_controller_watch_follows_current_limits_and_is_forgotten_when_disabled():
    values = {'current_limits': [0.0, 0.3]}
    sup = InputSupervisor(config_from_parameters(values), SupervisorConfig())
    sup.reference(8.0)
    assert any(c[1] == WARN for c in run_samples(sup, [2.9] * int(25 / T)))   # 0.3 A: its top
    sup.set_enabled(False)
    changes = run_samples(sup, [2.9] * 3, start=30.0)
    assert changes[-1][1:] == (OK, 'disabled (~/enable false): commanding 0 A')


@pytest.mark.parametrize('name, value, text', [
    ('heating_fraction', 1.2, 'heating_fraction must be in (0, 1]'),
    ('heating_timeout', 0.0, 'heating_timeout must be > 0 s'),
    ('heating_min_rise', math.nan, 'heating_min_rise must be > 0 N'),
])
def test_controller_refuses_unusable_heating_parameters(name, value, text):
    assert text in validate_parameters({name: value})
