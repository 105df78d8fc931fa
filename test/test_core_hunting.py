"""Hunting in a hold: the pure watch, the input supervisor's WARN and ~/state field, the engine."""
import math

import numpy as np
import pytest

from sma_control.core.hunting import Hunting, HuntingConfig, HuntingWatch
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_control.core.supervisor import InputSupervisor, STATE_FIELDS, SupervisorConfig, WARN
from sma_control.trajectories import Waveform
from sma_loop.engine import LoopController, run_loop, WirePlant

TS = 0.05
HUNTING = STATE_FIELDS.index('hunting')


def _hunt(watch, seconds, period=1.9, level=5.0, low=0.0, high=0.4, start=0.05):
    """Feed a square-wave command and a force that crosses ``level`` with it."""
    changes = []
    for k in range(int(seconds / TS)):
        t = start + k * TS
        heating = math.sin(2.0 * math.pi * t / period) > 0.0
        force = level + (0.15 if heating else -0.15)     # the force answers the command
        changes.append(watch.update(t, level, force, high if heating else low))
    return changes


def test_hunting_is_found_with_its_range_period_and_level():
    watch = HuntingWatch(HuntingConfig(fraction=0.25, window=10.0, max_current=0.4))
    # half a window of the stretch is the step's transient, then a full window
    assert True not in _hunt(HuntingWatch(watch.config), 14.0)
    changes = _hunt(watch, 16.0)
    assert changes.count(True) == 1 and False not in changes
    finding = watch.finding
    assert finding.low == 0.0 and finding.high == 0.4 and finding.level == 5.0
    assert finding.period == pytest.approx(1.9, abs=0.1)
    assert finding.describe() == 'hunting: 0.00–0.40 A every 1.9 s at 5.0 N'
    assert watch.swing == pytest.approx(0.4)


def test_nothing_before_a_full_window():
    watch = HuntingWatch(HuntingConfig(window=10.0))
    assert True not in _hunt(watch, 14.0)
    assert watch.finding is None and watch.swing == 0.0


def test_a_quiet_hold_with_noise_crossings_is_not_hunting():
    watch = HuntingWatch(HuntingConfig(fraction=0.25, window=10.0, max_current=0.4))
    rng = np.random.default_rng(0)
    for k in range(400):
        error = rng.normal(0.0, 0.02)                         # crosses the reference often
        watch.update(0.05 + k * TS, 6.0, 6.0 - error, 0.33 + 0.5 * error)   # ~60 mA p-p
    assert watch.finding is None


def test_a_step_transient_then_a_noisy_settled_hold_is_not_hunting():
    # the demo's steps: the current saturates after the step and settles within a few
    # seconds, then the load cell's noise crosses the reference on most samples
    watch = HuntingWatch(HuntingConfig(fraction=0.25, window=10.0, max_current=0.4))
    rng = np.random.default_rng(1)
    changes = []
    for k in range(400):
        t = 0.05 + k * TS
        transient = 0.4 * math.exp(-t / 1.5) * math.cos(2.0 * math.pi * t / 2.0)
        error = rng.normal(0.0, 0.02) + 0.3 * math.exp(-t / 1.5)
        changes.append(watch.update(t, 6.0, 6.0 - error, min(max(0.3 + transient, 0.0), 0.4)))
    assert True not in changes and watch.finding is None
    # the same hold hunting from the start is found
    hunting = HuntingWatch(HuntingConfig(fraction=0.25, window=10.0, max_current=0.4))
    assert True in _hunt(hunting, 20.0)


def test_a_large_swing_without_crossings_is_not_hunting():
    # heating up to a far reference: the current moves, the force stays below
    watch = HuntingWatch(HuntingConfig(fraction=0.25, window=10.0, max_current=0.4))
    for k in range(400):
        watch.update(0.05 + k * TS, 8.0, 4.0 + 0.005 * k, 0.4 if (k // 20) % 2 else 0.0)
    assert watch.finding is None


def test_a_reference_change_ends_the_finding_and_restarts_the_window():
    watch = HuntingWatch(HuntingConfig(window=5.0))
    _hunt(watch, 8.0)
    assert watch.finding is not None
    assert watch.update(9.0, 6.0, 6.0, 0.3) is False
    assert watch.finding is None and watch.swing == 0.0


def test_a_settled_loop_ends_the_finding():
    watch = HuntingWatch(HuntingConfig(window=5.0))
    _hunt(watch, 8.0)
    ended = [watch.update(8.05 + k * TS, 5.0, 5.0 + 0.01 * (-1) ** k, 0.33) for k in range(120)]
    assert ended.count(False) == 1 and watch.finding is None


def test_non_finite_and_unstamped_samples_are_left_out():
    watch = HuntingWatch()
    assert watch.update(0.0, 5.0, 5.0, 0.3) is None
    for bad in (math.nan, math.inf):
        assert watch.update(1.0, bad, 5.0, 0.3) is None
        assert watch.update(1.0, 5.0, bad, 0.3) is None
        assert watch.update(1.0, 5.0, 5.0, bad) is None
    assert watch.finding is None


@pytest.mark.parametrize('config, needle', [
    (HuntingConfig(fraction=0.0), 'hunting_fraction must be in (0, 1]'),
    (HuntingConfig(fraction=1.5), 'hunting_fraction must be in (0, 1]'),
    (HuntingConfig(fraction=math.nan), 'hunting_fraction must be in (0, 1]'),
    (HuntingConfig(window=0.0), 'hunting_window must be in (0, 3600] s'),
    (HuntingConfig(window=math.inf), 'hunting_window must be in (0, 3600] s'),
    (HuntingConfig(max_current=0.0), 'max_current must be > 0 A'),
])
def test_bad_thresholds_are_refused(config, needle):
    with pytest.raises(ValueError, match=needle.replace('(', r'\(').replace(')', r'\)')
                       .replace('[', r'\[').replace(']', r'\]')):
        HuntingWatch(config)


def test_finding_swing():
    assert Hunting(0.1, 0.35, 2.0, 4.0).swing == pytest.approx(0.25)


# -- the input supervisor ----------------------------------------------------------------
def _supervisor(**limits):
    law = config_from_parameters(load_params_file('config/sim_tvp.yaml'))
    return InputSupervisor(law, SupervisorConfig(**limits))


def test_supervisor_warns_and_fills_the_state_field():
    supervisor = _supervisor(hunting_fraction=0.25, hunting_window=5.0)
    supervisor.reference(5.0)
    rows = []
    for k in range(400):                       # a forced limit cycle: the wire follows the law
        t = 0.05 + k * TS
        force = 5.0 + (0.3 if math.sin(2.0 * math.pi * t / 1.9) > 0.0 else -0.3)
        rows.append(supervisor.force_sample(force, t))
    hunting = [row[HUNTING] for row in rows]
    assert hunting[0] == 0.0 and max(hunting) > 0.1
    notes = [n.text for n in supervisor.drain_notes() if n.level == 'warning']
    assert any(text.startswith('hunting: ') and ' at 5.0 N' in text for text in notes), notes
    status = supervisor.status()
    if max(hunting[-10:]) > 0.0:
        assert status.level == WARN and status.message.startswith('hunting: ')
    assert status.values['hunting warnings'] >= 1
    supervisor.set_enabled(False)               # 0 A: the window is forgotten
    row = supervisor.force_sample(5.0, 0.05 + 400 * TS)
    assert row[HUNTING] == 0.0


def test_supervisor_refuses_bad_hunting_parameters():
    with pytest.raises(ValueError, match='hunting_window'):
        _supervisor(hunting_window=-1.0)


# -- once through the engine (the node's supervisor around the simulated wire) ------------
class _Rows:
    def __init__(self):
        self.rows = []

    def sample(self, ns, force, row, current):
        if row is not None:
            self.rows.append(row)

    def reference(self, ns, value):
        pass


@pytest.mark.parametrize('file, hunts', [('config/sim_linear.yaml', True),
                                         ('config/flexinol_hysteresis.yaml', False)])
def test_engine_hold_on_flexinol_ht(file, hunts):
    """The linear PI swings 0.23-0.40 A in a 6 N hold on flexinol_ht; the hysteresis law not."""
    controller = LoopController.from_parameters(load_params_file(file))
    rows = _Rows()
    result = run_loop(controller, WirePlant('flexinol_ht', seed=0),
                      Waveform('constant', offset=6.0), 60.0, bag=rows)
    assert result.completed
    field = [row[HUNTING] for row in rows.rows]
    swing = float(np.ptp(result.trace.current[-200:]))
    if hunts:
        assert max(field) > 0.1 and swing > 0.1
    else:
        assert max(field) == 0.0 and swing < 0.1
