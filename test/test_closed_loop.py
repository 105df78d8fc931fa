"""
End to end: sim_plant, controller and reference as installed executables, in lockstep.

Three processes started as ``ros2 run`` would, talking over DDS in a private
namespace (with ``/clock`` remapped into it), with the shipped gain-scheduled
model of the simulated rig.  The loop's own record, the controller's
``~/state`` (one row per force sample: stamp, reference, force, command),
is what is scored.  The last test runs flexinol_ht with its own hysteresis
model file.
"""
from dataclasses import dataclass, field
import math
import os
import time
from typing import List

from lifecycle_msgs.msg import Transition
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile
from std_msgs.msg import Float64, Float64MultiArray
import yaml

from ros_services import change_state
from sma_control.core.parameters import read_controller_file
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.metrics import step_metrics
from sma_control.nodes.controller_node import STATE_FIELDS
from sma_loop.demo import model_file
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros

MAX_CURRENT = 0.4          # A, the rated current (controller and plant default)
#: SENSOR_QOS with a deep reader history, so a busy test process loses no sample
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                        reliability=SENSOR_QOS.reliability, durability=SENSOR_QOS.durability)
FIELD = {name: i for i, name in enumerate(STATE_FIELDS)}


@dataclass
class LoopRecord:
    """What the test saw on the loop's topics."""

    state: List[List[float]] = field(default_factory=list)
    currents: List[float] = field(default_factory=list)
    last_stamp: float = -1.0
    wall: float = 0.0          # s from the first to the last force sample

    def column(self, name: str) -> np.ndarray:
        """Return one ``~/state`` field over the run."""
        return np.array([row[FIELD[name]] for row in self.state])


def shipped_model(preset: str) -> dict:
    """Return the controller parameters of the gain-scheduled model shipped for ``preset``."""
    return read_controller_file(model_file('tvp', preset, {'tvp_file': ''}))


def run_loop(tmp_path, preset: str, model: dict, offset: float, amplitude: float,
             step_time: float, duration: float) -> LoopRecord:
    """Run a reference step on ``preset`` for ``duration`` simulated seconds."""
    ns = f'/closed_loop_{os.getpid()}_{preset}'
    remaps = ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock',
              '-r', f'/diagnostics:={ns}/diagnostics']
    record = LoopRecord()
    first_wall = []
    # the shipped model, keyed for any namespace ("controller:" matches only /controller)
    params_file = str(tmp_path / 'controller.yaml')
    with open(params_file, 'w') as f:
        yaml.safe_dump({'/**/controller': {'ros__parameters': model}}, f)

    def on_state(msg: Float64MultiArray) -> None:
        record.state.append(list(msg.data))
        record.last_stamp = msg.data[FIELD['stamp']]
        if not first_wall:
            first_wall.append(time.monotonic())
        record.wall = time.monotonic() - first_wall[0]

    sim_time = {'use_sim_time': True}
    with RosTestNode() as ros:
        node = ros.node
        qos = RECORD_QOS
        node.create_subscription(Float64MultiArray, f'{ns}/controller/state', on_state, qos)
        # ~/state carries each sample's force and command: the recorder takes
        # only it and the applied current, so on 2 busy cores it keeps up
        # with a lockstep loop it is not part of.
        node.create_subscription(Float64, f'{ns}/current',
                                 lambda m: record.currents.append(m.data), qos)
        with NodeProcess('controller', params=sim_time,
                         ros_args=['--params-file', params_file] + remaps) as controller, \
                NodeProcess('reference', ros_args=remaps, params=dict(
                    sim_time, waveform='step', offset=offset, amplitude=amplitude,
                    period=step_time)) as reference, \
                NodeProcess('sim_plant', ros_args=remaps, params=dict(
                    sim_time, preset=preset, seed=0, lockstep=True,
                    autostart=False)) as plant:
            def logs() -> str:
                return '\n'.join(p.output()[-2000:] for p in (controller, reference, plant))

            # A lockstep run is over in a second or two, less than discovery may
            # take: the managed sim_plant is activated (and simulated time
            # starts) only once every topic the test records is connected.
            topics = ('controller/state', 'current_command', 'current', 'force')
            assert ros.spin_until(lambda: all(node.count_publishers(f'{ns}/{t}') > 0
                                              for t in topics), 30.0), logs()
            ros.spin_for(0.2)
            for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
                assert change_state(ros, f'{ns}/sim_plant', transition, timeout=30.0), logs()
            done = ros.spin_until(lambda: record.last_stamp >= duration, 180.0)
            assert done, f'simulated time stopped at {record.last_stamp} s\n{logs()}'
            assert controller.alive() and reference.alive() and plant.alive(), logs()
            assert record.state[0][FIELD['stamp']] < 1.0, 'the start of the run was lost'
    return record


def check_model_in_use(record: LoopRecord, model: dict) -> None:
    """Check that the controller runs the shipped model: its kI is (1 - 0.8)^2 / b1."""
    ki = record.column('ki')
    ki = ki[np.isfinite(ki)]
    assert len(ki) > 100
    assert np.allclose(ki, 0.04 / model['model.b1'], rtol=1e-9), ki[:3]


def check_limits(record: LoopRecord) -> None:
    """Every command and every applied current stays inside [0, max_current]."""
    for name, values in (('current', record.currents), ('command', record.column('command'))):
        values = np.asarray(values)
        assert len(values) > 100, (name, len(record.state), len(record.currents))
        assert np.all(np.isfinite(values)), name
        assert values.min() >= 0.0 and values.max() <= MAX_CURRENT, \
            f'{name} outside [0, {MAX_CURRENT}] A: {values.min()}..{values.max()}'


def test_paper_rig_step_4_to_8_N_settles_within_20_s_faster_than_real_time(tmp_path):
    duration = 45.0
    model = shipped_model('paper_rig')
    record = run_loop(tmp_path, 'paper_rig', model, 4.0, 4.0, step_time=20.0,
                      duration=duration)
    check_model_in_use(record, model)
    check_limits(record)
    t, r, y = record.column('stamp'), record.column('reference'), record.column('force')
    # lockstep: one row per 20 Hz sample (a stalled test process may miss a few)
    assert np.all(np.diff(t) > 0) and np.allclose(np.round(t / 0.05) * 0.05, t, atol=1e-6)
    assert len(t) >= 0.8 * duration * 20
    ok = np.isfinite(r)                       # rows before the first reference have NaN
    steps = step_metrics(t[ok], r[ok], y[ok])
    assert [(s.start, s.target) for s in steps] == [(4.0, 8.0)]
    step = steps[0]
    assert step.settled and step.settling_time <= 20.0, step
    assert 0.0 < step.rise_time
    assert record.wall < duration, f'{duration} s simulated took {record.wall:.1f} s of wall time'


def test_flexinol_ht_stays_bounded_and_tracks_a_60_s_step(tmp_path):
    warm, hold = 20.0, 60.0
    model = shipped_model('flexinol_ht')
    # the reference's trajectory starts at its first tick on simulated time,
    # which may come a few simulated seconds after the plant's first sample
    # (discovery of /clock): 10 s of margin, and the hold is checked below
    record = run_loop(tmp_path, 'flexinol_ht', model, 4.0, 4.0, step_time=warm,
                      duration=warm + hold + 10.0)
    check_model_in_use(record, model)
    check_limits(record)
    forces = record.column('force')
    assert np.all(np.isfinite(forces)) and 0.0 <= forces.min() and forces.max() < 15.0
    t, r, y = record.column('stamp'), record.column('reference'), record.column('force')
    step_at = t[np.flatnonzero(r == 8.0)[0]]
    assert t[-1] >= step_at + hold, f'the step came at {step_at:.2f} s: too late to score'
    last = (t >= step_at + hold - 10.0) & (t < step_at + hold)
    assert last.sum() >= 150, (last.sum(), step_at)   # 10 s at 20 Hz, give or take lost samples
    mean_error = float(np.mean(r[last] - y[last]))
    assert abs(mean_error) < 0.2, f'mean error over the last 10 s: {mean_error:.3f} N'
    assert record.wall < warm + hold + 10.0


def test_flexinol_ht_hysteresis_file_holds_and_steps(tmp_path):
    """The shipped flexinol_hysteresis.yaml on its own wire: a hold at 5 N, then a step to 8 N."""
    model = read_controller_file(model_file('hysteresis', 'flexinol_ht', {}))
    assert model['model.kind'] == 'hysteresis' and model['feedforward'] is True
    warm, hold = 40.0, 30.0
    record = run_loop(tmp_path, 'flexinol_ht', model, 5.0, 3.0, step_time=warm,
                      duration=warm + hold + 10.0)
    check_limits(record)
    t, r, y = record.column('stamp'), record.column('reference'), record.column('force')
    theta, slope = record.column('theta'), record.column('slope')
    ok = np.isfinite(r)
    assert np.all(np.isfinite(theta[ok])) and np.all(np.isfinite(slope[ok]))
    alpha = math.exp(-model['model.sample_time'] / model['model.tau'])
    assert np.allclose(record.column('a1')[ok], -alpha)
    # the hold at 5 N before the step, from 15 s after the first reference the
    # controller received (discovery may delay it): settled, small ripple
    step_at = t[np.flatnonzero(r == 8.0)[0]]
    before = (t >= max(t[ok][0] + 15.0, step_at - 10.0)) & (t < step_at)
    assert before.sum() >= 100, (t[ok][0], step_at)
    assert abs(np.mean(r[before] - y[before])) < 0.05
    assert np.ptp(y[before]) < 0.15
    steps = step_metrics(t[ok], r[ok], y[ok])
    assert [(s.start, s.target) for s in steps] == [(5.0, 8.0)]
    assert steps[0].settled and steps[0].overshoot < 2.0, steps[0]
