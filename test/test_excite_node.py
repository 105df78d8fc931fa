"""
excite against a lockstep responder written here (a real rclpy node over DDS).

The responder plays a minimal sim_plant: it publishes /clock and a force
sample, and publishes the next one only after the command for the previous
one arrived (answering each command with ``current``), so the test checks
excite's one-command-per-sample contract without the plant model.
"""
import signal
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.ident.bag_io import read_bag
from sma_control.ident.excitation import prs_levels
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros
PERIOD_NS = 50_000_000


class Responder:
    """Lockstep: sample k at k*50 ms; force = 10 * (last applied current)."""

    def __init__(self, ros: RosTestNode) -> None:
        n = ros.node
        self.ros = ros
        self.k = 0
        self.applied = 0.0
        self.commands = []
        self.force_pub = n.create_publisher(WrenchStamped, 'force', SENSOR_QOS)
        self.current_pub = n.create_publisher(Float64, 'current', SENSOR_QOS)
        self.clock_pub = n.create_publisher(Clock, '/clock', SENSOR_QOS)
        n.create_subscription(Float64, 'current_command', self._on_command, SENSOR_QOS)

    def ready(self) -> bool:
        return (self.force_pub.get_subscription_count() > 0
                and self.current_pub.get_subscription_count() > 0)

    def sample(self) -> None:
        t = self.k * PERIOD_NS
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(t, 10 ** 9)
        self.clock_pub.publish(clock)
        msg = WrenchStamped()
        msg.header.stamp = clock.clock
        msg.header.frame_id = 'cell'
        msg.wrench.force.z = 10.0 * self.applied
        self.force_pub.publish(msg)

    def _on_command(self, msg: Float64) -> None:
        self.commands.append(msg.data)
        self.applied = msg.data
        self.current_pub.publish(Float64(data=msg.data))
        self.k += 1
        self.sample()


def _run(tmp_path, params, stop_after=None):
    out = tmp_path / 'bag'
    with RosTestNode('responder') as ros:
        plant = Responder(ros)
        with NodeProcess('excite', params={'output': str(out), 'use_sim_time': True,
                                           **params}) as proc:
            assert ros.spin_until(plant.ready, 20.0), proc.output()
            ros.spin_for(0.3)
            plant.sample()
            done = (lambda: not proc.alive()) if stop_after is None else (
                lambda: len(plant.commands) >= stop_after)
            ok = ros.spin_until(lambda: done() or not proc.alive(), 60.0)
            if stop_after is not None:
                proc.signal(signal.SIGINT)
                ros.spin_until(lambda: not proc.alive(), 10.0)
            proc.proc.wait(10)
            assert ok, proc.output()
            return out, plant, proc.proc.returncode, proc.output()


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_excite_lockstep_records_one_command_per_sample(tmp_path, storage):
    out, plant, code, log = _run(tmp_path, {'samples': 120, 'storage': storage, 'seed': 7})
    assert code == 0, log
    expected = prs_levels(120, [0.0, 0.1, 0.2, 0.3, 0.4], 20, 100, seed=7)
    assert plant.commands[:120] == pytest.approx(list(expected))
    assert plant.commands[-1] == 0.0               # the run ends at 0 A
    assert (out / 'metadata.yaml').exists()
    assert 'version: 9' in (out / 'metadata.yaml').read_text()
    series = read_bag(str(out))
    assert series.storage == storage
    assert len(series.force.value) == 120
    assert np.all(np.diff(series.force.stamp_ns) == PERIOD_NS)
    # the force answering command k is 10*u[k]: the bag pairs them as the convention says
    from sma_control.ident.align import align
    a = align(series.force.stamp_ns, series.force.value, series.current.log_ns,
              series.current.value)
    assert a.held == 0
    assert np.allclose(a.force[1:], 10.0 * a.current[:-1])


def test_independent_reader_accepts_excite_bag(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out, _, code, log = _run(tmp_path, {'samples': 40})
    assert code == 0, log
    with open(next(out.glob('*.mcap')), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
    assert topics == {'/force': 40, '/current': 40, '/current_command': 41}


def test_sigint_closes_bag_readable_up_to_interruption(tmp_path):
    out, plant, code, log = _run(tmp_path, {'samples': 100000}, stop_after=60)
    assert 'interrupted after' in log, log
    series = read_bag(str(out))
    assert 60 <= len(series.force.value) < 100000
    assert plant.commands[-1] == 0.0


def test_existing_output_refused_and_left_alone(tmp_path):
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    with NodeProcess('excite', params={'output': str(out)}) as proc:
        code = proc.proc.wait(30)
    assert code == 2
    assert 'exists; refusing to overwrite' in proc.output()
    assert [p.name for p in out.iterdir()] == ['keep.txt']


@pytest.mark.parametrize('params, message', [
    ({'levels': [0.0, 0.5]}, 'outside [0, max_current = 0.4] A'),
    ({'storage': 'rosbag'}, "storage must be 'mcap' or 'sqlite3'"),
    ({'mode': 'sometimes'}, "mode must be 'event' or 'timer'"),
    ({'hold_min': 6.0}, 'hold_min 6 s exceeds hold_max 5 s'),
])
def test_invalid_parameters_refused_before_anything_is_written(tmp_path, params, message):
    out = tmp_path / 'bag'
    with NodeProcess('excite', params={'output': str(out), **params}) as proc:
        code = proc.proc.wait(30)
    assert code == 2 and message in proc.output(), proc.output()
    assert not out.exists()


def test_no_plant_gives_up_and_removes_empty_bag(tmp_path):
    out = tmp_path / 'bag'
    start = time.monotonic()
    with NodeProcess('excite', params={'output': str(out), 'start_timeout': 1.0}) as proc:
        code = proc.proc.wait(30)
    assert code == 2 and 'no force samples' in proc.output()
    assert not out.exists()
    assert time.monotonic() - start < 30


def test_timer_mode_against_sim_plant_on_wall_time(tmp_path):
    # mode:=timer sends a command every 1/sample_rate s whatever the plant does
    # (a rig with its own sampling); here against the real sim_plant.
    from sma_control.ident.excitation import PrsDesign

    out = tmp_path / 'bag'
    with NodeProcess('sim_plant', params={'sample_rate': 20.0}) as plant, \
            NodeProcess('excite', params={'output': str(out), 'mode': 'timer', 'samples': 30,
                                          'sample_rate': 20.0, 'seed': 5}) as ex:
        code = ex.proc.wait(60)
        assert code == 0, ex.output() + plant.output()
    series = read_bag(str(out), current_topics=('current_command',))
    expected = PrsDesign(samples=30, sample_rate=20.0, seed=5).sequence()
    assert list(series.current.value[:30]) == pytest.approx(list(expected))
    span = (series.current.log_ns[29] - series.current.log_ns[0]) * 1e-9
    assert span == pytest.approx(29 / 20.0, abs=0.5)       # 20 Hz on the wall clock
    assert len(series.force.value) >= 20                      # the plant was recorded too
