"""
``ident.bag_replay`` (what ``play`` replays) and ``view_channels`` (what ``view`` serves).

Pure functions on real bags written with rosbags' Writer, and on real ROS
messages: no node starts.
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from std_msgs.msg import Float64, Float64MultiArray

from sma_control.core.supervisor import STATE_FIELDS
from sma_control.ident.bag_io import BagError, typestore
from sma_control.ident.bag_replay import (bag_topics, due, messages, select_topics,
                                          validate_rate)
from sma_control.nodes.view_channels import (CHANNELS, diagnostics_json, float64_json,
                                             schema_paths, state_json, wrench_json)

FLOAT = 'std_msgs/msg/Float64'


def _bag(path, topics=('/a/reference', '/a/current'), n=4):
    ts = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection(t, FLOAT, typestore=ts) for t in topics]
        for k in range(n):
            for i, c in enumerate(conns):
                w.write(c, 1_000_000_000 + k * 50_000_000 + i,
                        ts.serialize_cdr(ts.types[FLOAT](data=float(10 * i + k)), FLOAT))
    return path


def test_topics_are_chosen_by_name_with_or_without_namespace(tmp_path):
    topics = bag_topics(str(_bag(tmp_path / 'b')))
    assert {t.name: (t.msgtype, t.count) for t in topics.values()} == {
        '/a/reference': (FLOAT, 4), '/a/current': (FLOAT, 4)}
    assert [t.name for t in select_topics(topics, ['reference'])] == ['/a/reference']
    assert [t.name for t in select_topics(topics, [])] == ['/a/current', '/a/reference']
    with pytest.raises(BagError, match=r"topic 'force' is not in the bag; topics in the bag: "
                                       r'/a/current \(std_msgs/msg/Float64, 4 messages\)'):
        select_topics(topics, ['force'])


def test_an_ambiguous_name_is_refused(tmp_path):
    topics = bag_topics(str(_bag(tmp_path / 'b', topics=('/a/reference', '/b/reference'))))
    with pytest.raises(BagError, match='ambiguous'):
        select_topics(topics, ['reference'])


def test_messages_come_raw_in_log_time_order(tmp_path):
    path = str(_bag(tmp_path / 'b'))
    got = list(messages(path, ['/a/reference']))
    assert [t for t, _, _ in got] == ['/a/reference'] * 4
    assert [ns for _, ns, _ in got] == [1_000_000_000 + k * 50_000_000 for k in range(4)]
    ts = typestore()
    assert [ts.deserialize_cdr(raw, FLOAT).data for _, _, raw in got] == [0.0, 1.0, 2.0, 3.0]
    both = list(messages(path, ['/a/reference', '/a/current']))
    assert [ns for _, ns, _ in both] == sorted(ns for _, ns, _ in both)


def test_a_missing_bag_is_refused(tmp_path):
    with pytest.raises(BagError, match='bag not found'):
        bag_topics(str(tmp_path / 'nothing'))


def test_timing_is_the_log_time_divided_by_the_rate():
    assert due(1_500_000_000, 1_000_000_000, 1.0) == pytest.approx(0.5)
    assert due(1_500_000_000, 1_000_000_000, 2.0) == pytest.approx(0.25)
    for bad in (0.0, -1.0, math.nan, math.inf):
        assert 'rate must be a finite number > 0' in validate_rate(bad)
    assert validate_rate(0.5) == ''


def test_the_state_is_served_by_name_with_null_for_nan():
    row = [float(i) for i in range(len(STATE_FIELDS))]
    row[STATE_FIELDS.index('theta')] = math.nan
    out = state_json(Float64MultiArray(data=row))
    assert list(out) == list(STATE_FIELDS)
    assert out['kp'] == float(STATE_FIELDS.index('kp')) and out['theta'] is None


def test_mirrored_messages_keep_their_ros_field_names():
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 3, 7, 'load_cell'
    msg.wrench.force.z = 6.5
    out = wrench_json(msg)
    assert out['header'] == {'stamp': {'sec': 3, 'nanosec': 7}, 'frame_id': 'load_cell'}
    assert out['wrench']['force'] == {'x': 0.0, 'y': 0.0, 'z': 6.5}
    assert float64_json(Float64(data=math.inf)) == {'data': None}
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='controller', message='m',
                              values=[KeyValue(key='k', value='v')])
    diag = diagnostics_json(DiagnosticArray(status=[status]))
    assert diag['status'][0]['level'] == 1 and diag['status'][0]['values'] == [
        {'key': 'k', 'value': 'v'}]


def test_every_served_field_is_in_its_schema():
    samples = {'force': wrench_json(WrenchStamped()), 'reference': float64_json(Float64()),
               'controller/state': state_json(Float64MultiArray(data=[0.0] * len(STATE_FIELDS)))}

    def leaves(value, prefix=''):
        if isinstance(value, dict):
            return [p for k, v in value.items() for p in leaves(v, f'{prefix}.{k}'.lstrip('.'))]
        return [prefix]
    for channel in CHANNELS:
        if channel.ros_topic in samples:
            assert sorted(leaves(samples[channel.ros_topic])) == sorted(
                schema_paths(channel.schema)), channel.channel
