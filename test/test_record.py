"""
``record``: a real recorder beside a real rig over DDS, the bag read by three readers.

* started before the rig, it records the loop's topics from the moment they
  appear, every force sample an independent subscriber received in that
  time, with the publishers' QoS in the bag's metadata;
* the bag opens in rosbags' Reader, the ``mcap`` library and identify's
  ``read_bag``;
* killed outright, it keeps what reached the disk (``reindex`` then makes it
  whole); an existing folder and a missing ``output`` are refused, exit 2.
"""
import signal
import time

from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader
from std_msgs.msg import Float64

from sma_control.ident.bag_io import decode_force, read_bag
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS


def _stamp_ns(msg: WrenchStamped) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _bag_force_stamps(folder) -> list:
    with Reader(folder) as reader:
        conns = [c for c in reader.connections if c.topic == '/force']
        return [decode_force(raw)[0] for _, _, raw in reader.messages(connections=conns)]


@pytest.mark.ros
def test_record_started_before_the_rig_keeps_every_sample_with_the_publishers_qos(tmp_path):
    out = tmp_path / 'bag'
    with RosTestNode('record_probe') as ros, \
            NodeProcess('record', params={'output': str(out)}) as rec:
        received = []
        ros.node.create_subscription(WrenchStamped, '/force',
                                     lambda m: received.append(_stamp_ns(m)), SENSOR_QOS)
        command = ros.node.create_publisher(Float64, '/current_command', SENSOR_QOS)
        with NodeProcess('sim_plant') as plant:
            assert ros.spin_until(lambda: 'recording /force' in rec.output(), 30.0), \
                rec.output() + plant.output()
            end, deadline = len(received) + 60, time.monotonic() + 30.0
            while len(received) < end and time.monotonic() < deadline:
                command.publish(Float64(data=0.15))
                ros.spin_for(0.1)
            assert len(received) >= end, rec.output() + plant.output()
            ros.spin_for(0.2)
            assert rec.stop() == 0, rec.output()
        log = rec.output()
    assert 'messages on' in log and str(out) in log, log
    assert (out / 'metadata.yaml').exists()
    in_bag = _bag_force_stamps(out)
    assert len(in_bag) >= 60, log
    window = [s for s in received if in_bag[0] <= s <= in_bag[-1]]
    assert len(window) >= 60
    assert set(window) <= set(in_bag), sorted(set(window) - set(in_bag))[:5]
    assert in_bag == sorted(in_bag)
    with Reader(out) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert {'/force', '/current', '/current_command', '/diagnostics'} <= set(topics), topics
        qos = topics['/force'].ext.offered_qos_profiles
        assert qos and all(q.reliability.name == 'RELIABLE' for q in qos)
        # history and depth stay local to a writer: discovery carries neither
        assert all(q.durability.name == 'VOLATILE' for q in qos)
        assert topics['/force'].msgtype == 'geometry_msgs/msg/WrenchStamped'
    files = list(out.glob('*.mcap'))
    assert len(files) == 1
    with open(files[0], 'rb') as f:
        channels = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert '/force' in channels
    series = read_bag(str(out))
    assert len(series.force.value) == len(in_bag)
    assert series.current is not None and len(series.current.value) > 0


@pytest.mark.ros
def test_record_killed_outright_keeps_what_reached_the_disk(tmp_path):
    out = tmp_path / 'bag'
    with RosTestNode('record_probe') as ros, NodeProcess('sim_plant') as plant, \
            NodeProcess('record', params={'output': str(out),
                                          'topics': ['force', 'current']}) as rec:
        received = []
        ros.node.create_subscription(WrenchStamped, '/force',
                                     lambda m: received.append(_stamp_ns(m)), SENSOR_QOS)
        command = ros.node.create_publisher(Float64, '/current_command', SENSOR_QOS)
        assert ros.spin_until(lambda: 'recording /current' in rec.output(), 30.0), rec.output()
        for k in range(30):
            command.publish(Float64(data=0.01 * (k % 10)))
            ros.spin_for(0.1)
        rec.signal(signal.SIGKILL)
        rec.proc.wait(10)
        assert plant.alive()
    assert not (out / 'metadata.yaml').exists()
    series = read_bag(str(out))
    assert any('bag ends early' in n for n in series.notes), series.notes
    # 20 Hz for 3 s: the chunk bound (0.5 s) keeps all but the last few
    assert len(series.force.value) >= 40, len(series.force.value)


@pytest.mark.ros
def test_record_refuses_an_existing_folder_and_a_missing_output(tmp_path):
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    with NodeProcess('record', params={'output': str(out)}) as rec:
        code = rec.proc.wait(30)
        log = rec.output()
    assert code == 2, log
    assert '[record] error:' in log and str(out) in log, log
    assert (out / 'keep.txt').read_text() == 'mine'
    with NodeProcess('record') as rec:
        code = rec.proc.wait(30)
        log = rec.output()
    assert code == 2, log
    assert 'output is required' in log, log
