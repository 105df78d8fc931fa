"""
``play``: a recorded reference replayed into a fresh loop, on time and to the same force.

A loop of the installed ``sim_plant`` (wall time, 20 Hz), ``controller`` and
``reference`` (steps) runs in one namespace; the test's node subscribes raw
to its topics and writes what it received into an MCAP bag with rosbags'
Writer, each message at its receive time, as ``ros2 bag record`` does.  Then
``play`` replays that bag's ``reference`` into a fresh ``controller`` around a
fresh ``sim_plant`` with the same seed in a second namespace.  The played
messages (their DDS source timestamps, when play wrote them) must keep to
their recorded schedule and intervals within a few milliseconds, and the new
force trace must follow the recorded one within the loop's noise where the
loop has settled, and within one sample's change after a step.
The last tests: ``clock:=true`` beside a lockstep plant is refused, ``loop``
starts again, and bad
bags and topics are refused with one line.
"""
import os
import re
from typing import Dict, List, Tuple

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from std_msgs.msg import Float64, Float64MultiArray
import yaml

from sma_control.core.parameters import read_controller_file
from sma_control.ident.bag_io import typestore
from sma_control.nodes.controller_node import STATE_FIELDS
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS
from sma_loop.demo import model_file

pytestmark = pytest.mark.ros

RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                        reliability=SENSOR_QOS.reliability, durability=SENSOR_QOS.durability)
FIELD = {name: i for i, name in enumerate(STATE_FIELDS)}
SEED = 3
#: N, the recorded reference: steps of PERIOD s each; the first level twice, so that a
#: controller that discovery matches to the reference node seconds late still settles on it
LEVELS = [4.0, 4.0, 7.0, 5.0, 8.0]
PERIOD = 2.5
RUN = len(LEVELS) * PERIOD       # wall seconds of reference recorded
TYPES = {'reference': 'std_msgs/msg/Float64',
         'controller/state': 'std_msgs/msg/Float64MultiArray'}


def _controller_file(tmp_path) -> str:
    model = read_controller_file(model_file('tvp', 'paper_rig', {'tvp_file': ''}))
    path = str(tmp_path / 'controller.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump({'/**/controller': {'ros__parameters': model}}, f)
    return path


def _remaps(ns: str) -> List[str]:
    return ['-r', f'__ns:={ns}', '-r', f'/diagnostics:={ns}/diagnostics']


def _loop(ns: str, params_file: str):
    """Start sim_plant (wall time, 20 Hz) and controller in ``ns``."""
    plant = NodeProcess('sim_plant', ros_args=_remaps(ns),
                        params=dict(preset='paper_rig', seed=SEED, autostart=True))
    controller = NodeProcess('controller', ros_args=['--params-file', params_file]
                             + _remaps(ns))
    return plant, controller


def _from_first_step(states: List[List[float]]) -> np.ndarray:
    """
    Return the state rows from the first one that uses the level after the first.

    A run's first reference messages may reach its controller late (DDS
    discovery of a new publisher), so runs are aligned at the first step,
    after the wire has settled on the first level.
    """
    rows = np.array(states)
    at = np.flatnonzero(rows[:, FIELD['reference']] == LEVELS[2])
    assert len(at), 'the loop never saw the first step'
    assert np.all(rows[at[0] - 20:at[0], FIELD['reference']] == LEVELS[0]), \
        'the first level did not last a second before the step'
    return rows[at[0]:]


def test_a_recorded_reference_replays_on_time_into_a_fresh_loop(tmp_path):
    params_file = _controller_file(tmp_path)
    pid = os.getpid()
    ns1, ns2 = f'/play_rec_{pid}', f'/play_new_{pid}'
    received: List[Tuple[str, int, bytes]] = []
    states: Dict[str, List[List[float]]] = {ns1: [], ns2: []}
    replayed: List[Tuple[float, int]] = []          # (value, receive ns)
    bag = tmp_path / 'recorded'
    with RosTestNode() as ros:
        node = ros.node
        for topic in TYPES:
            node.create_subscription(
                Float64 if topic == 'reference' else Float64MultiArray, f'{ns1}/{topic}',
                lambda raw, info, t=topic: received.append((t, info['received_timestamp'], raw)),
                RECORD_QOS, raw=True)
        for ns in (ns1, ns2):
            node.create_subscription(Float64MultiArray, f'{ns}/controller/state',
                                     lambda m, n=ns: states[n].append(list(m.data)),
                                     RECORD_QOS)
        # when play wrote each message (DDS source timestamp): play's own timing,
        # free of the delay of this busy test process in receiving it
        node.create_subscription(Float64, f'{ns2}/reference',
                                 lambda m, info: replayed.append((m.data,
                                                                  info['source_timestamp'])),
                                 RECORD_QOS)

        # 1. the recorded run
        plant, controller = _loop(ns1, params_file)
        with plant, controller:
            assert ros.spin_until(lambda: len(states[ns1]) > 10, 60.0), \
                plant.output() + controller.output()
            with NodeProcess('reference', ros_args=_remaps(ns1), params=dict(
                    waveform='steps', levels=LEVELS, period=PERIOD)) as reference:
                assert ros.spin_until(lambda: any(t == 'reference' for t, _, _ in received),
                                      30.0), reference.output()
                ros.spin_for(RUN)
            ros.spin_for(0.3)
        ts = typestore()
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {t: w.add_connection(f'{ns1}/{t}', ty, typestore=ts)
                     for t, ty in TYPES.items()}
            for topic, stamp, raw in received:
                w.write(conns[topic], stamp, raw)
        recorded_ns = np.array([s for t, s, _ in received if t == 'reference'])
        recorded_values = [ts.deserialize_cdr(raw, TYPES['reference']).data
                           for t, _, raw in received if t == 'reference']

        # 2. the replay into a fresh loop with the same seed
        plant, controller = _loop(ns2, params_file)
        with plant, controller:
            assert ros.spin_until(lambda: len(states[ns2]) > 10, 60.0), \
                plant.output() + controller.output()
            with NodeProcess('play', ros_args=['-r', f'{ns1}/reference:={ns2}/reference'],
                             params={'bag': str(bag), 'topics': ['reference']}) as play:
                assert ros.spin_until(lambda: not play.alive(), RUN + 60.0), play.output()
                assert play.proc.returncode == 0, play.output()
                assert f'playing {len(recorded_ns)} messages' in play.output()
            ros.spin_for(0.5)

    # the recorded references arrived in order, with their recorded spacing; the
    # test's own reader may be matched by discovery a moment after play started
    # (play waits for its subscribers, but cannot know how many to expect):
    # then the first few are missing here, never one in the middle
    late = len(recorded_values) - len(replayed)
    assert 0 <= late <= 40, late
    assert [v for v, _ in replayed] == recorded_values[late:]
    recorded_ns = recorded_ns[late:]
    played_ns = np.array([s for _, s in replayed])
    # each message's time against the recorded schedule (play keeps to it: a late
    # wake-up delays that one message, not the ones after it)
    offset = played_ns - recorded_ns
    error_ms = np.abs(offset - np.median(offset)) * 1e-6
    interval_ms = np.abs(np.diff(played_ns) - np.diff(recorded_ns)) * 1e-6
    print(f'schedule error: median {np.median(error_ms):.2f} ms, 90th percentile '
          f'{np.percentile(error_ms, 90):.2f} ms, max {np.max(error_ms):.2f} ms over '
          f'{len(error_ms)} messages; interval error: median {np.median(interval_ms):.2f} ms, '
          f'90th percentile {np.percentile(interval_ms, 90):.2f} ms')
    assert np.median(error_ms) < 2.0 and np.median(interval_ms) < 2.0
    assert np.percentile(error_ms, 90) < 5.0
    # the whole replay lasted as long as the recording
    assert abs((played_ns[-1] - played_ns[0]) - (recorded_ns[-1] - recorded_ns[0])) < 10e6

    old = _from_first_step(states[ns1])
    new = _from_first_step(states[ns2])
    n = min(len(old), len(new))
    assert n > 20 * (RUN - 3 * PERIOD)
    force = FIELD['force']
    diff = new[:n, force] - old[:n, force]
    # the loop's noise: the recorded force about its own mean over the last
    # second of each level, when the loop has settled
    ref = old[:n, FIELD['reference']]
    steps = [k for k in range(1, n) if ref[k] != ref[k - 1]]
    noise = float(np.sqrt(np.mean([np.var(old[k - 20:k, force]) for k in steps])))
    # settled: not within a second after a step, where the sample on which a
    # step lands (wall time, in either run) moves the trace by up to one sample
    settled = np.ones(n, bool)
    for k in [0] + steps:
        settled[k:k + 20] = False
    rms = float(np.sqrt(np.mean(diff[settled] ** 2)))
    one_sample = float(np.max(np.abs(np.diff(old[:n, force]))))
    print(f'force: recorded swing {np.ptp(old[:n, force]):.3f} N, loop noise {noise:.4f} N; '
          f'replay differs by {rms:.4f} N RMS where settled ({settled.sum()} samples), '
          f'at most {np.max(np.abs(diff)):.4f} N (largest one-sample change {one_sample:.4f} N)')
    assert np.ptp(old[:n, force]) > 2.0      # the reference moved the wire
    assert rms < 3.0 * noise, (rms, noise)
    assert np.max(np.abs(diff[settled])) < one_sample + 4.0 * noise
    # after each step, aligned on the sample the step landed on in each run (on
    # wall time a loaded machine can land it a sample or two apart), the two
    # answers to the step are the same within the noise
    new_ref = new[:n, FIELD['reference']]
    new_steps = [k for k in range(1, n) if new_ref[k] != new_ref[k - 1]]
    assert len(new_steps) == len(steps), (steps, new_steps)
    for k_old, k_new in zip(steps, new_steps):
        assert abs(k_new - k_old) <= 5, (k_old, k_new)
        m = min(20, n - k_old, n - k_new)
        answer = new[k_new:k_new + m, force] - old[k_old:k_old + m, force]
        assert np.max(np.abs(answer)) < one_sample + 4.0 * noise, (k_old, k_new, answer)


def test_clock_beside_a_lockstep_plant_is_refused(tmp_path):
    ns = f'/play_clock_{os.getpid()}'
    bag = tmp_path / 'ref'
    ts = typestore()
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(f'{ns}/reference', TYPES['reference'], typestore=ts)
        for k in range(5):
            w.write(c, 10**9 + k * 50_000_000,
                    ts.serialize_cdr(ts.types[TYPES['reference']](data=5.0), TYPES['reference']))
    remaps = _remaps(ns) + ['-r', f'/clock:={ns}/clock']
    with RosTestNode() as ros, \
            NodeProcess('sim_plant', ros_args=remaps, params=dict(
                use_sim_time=True, lockstep=True, autostart=False)) as plant:
        assert ros.spin_until(lambda: ros.node.count_publishers(f'{ns}/clock') > 0, 30.0), \
            plant.output()
        with NodeProcess('play', ros_args=['-r', f'/clock:={ns}/clock'],
                         params={'bag': str(bag), 'clock': True}) as play:
            assert ros.spin_until(lambda: not play.alive(), 30.0), play.output()
            out = play.output()
        assert play.proc.returncode == 2, out
        assert re.search(rf'\[play\] error: clock:=true refused: {ns}/sim_plant already '
                         rf'publishes {ns}/clock', out), out
        assert 'Traceback' not in out
        # without clock:=true the same bag plays beside it
        with NodeProcess('play', params={'bag': str(bag), 'rate': 10.0}) as play:
            assert ros.spin_until(lambda: not play.alive(), 30.0), play.output()
        assert play.proc.returncode == 0, play.output()


@pytest.mark.parametrize('params, message', [
    ({}, 'bag is required'),
    ({'bag': '/nonexistent/bag'}, 'bag not found: /nonexistent/bag'),
    ({'bag': 'BAG', 'topics': ['nothing']}, "topic 'nothing' is not in the bag; topics in "
                                            'the bag: /reference (std_msgs/msg/Float64, 2'),
    ({'bag': 'BAG', 'rate': 0.0}, 'rate must be a finite number > 0'),
])
def test_bad_input_is_refused_with_one_line(tmp_path, params, message):
    bag = tmp_path / 'ref'
    ts = typestore()
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/reference', TYPES['reference'], typestore=ts)
        for k in range(2):
            w.write(c, 10**9 + k, ts.serialize_cdr(ts.types[TYPES['reference']](data=5.0),
                                                   TYPES['reference']))
    params = {k: (str(bag) if v == 'BAG' else v) for k, v in params.items()}
    with NodeProcess('play', params=params) as play:
        play.proc.wait(30.0)
    out = play.output()
    assert play.proc.returncode == 2, out
    assert out.startswith('[play] error: ') and message in out, out
    assert 'Traceback' not in out


def test_loop_starts_again_until_stopped(tmp_path):
    ns = f'/play_loop_{os.getpid()}'
    bag = tmp_path / 'ref'
    ts = typestore()
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(f'{ns}/reference', TYPES['reference'], typestore=ts)
        for k in range(5):
            w.write(c, 10**9 + k * 50_000_000,
                    ts.serialize_cdr(ts.types[TYPES['reference']](data=float(k)),
                                     TYPES['reference']))
    got: List[float] = []
    with RosTestNode() as ros:
        ros.node.create_subscription(Float64, f'{ns}/reference', lambda m: got.append(m.data),
                                     RECORD_QOS)
        with NodeProcess('play', params={'bag': str(bag), 'loop': True, 'rate': 4.0}) as play:
            # a pass lasts 0.05 s at rate 4: three passes are three times the bag in order
            assert ros.spin_until(lambda: len(got) >= 15, 30.0), play.output()
            assert play.alive()
            assert play.stop() == 0, play.output()
        assert 'looping' in play.output()
    assert got[:15] == [0.0, 1.0, 2.0, 3.0, 4.0] * 3
