"""excite's bag, without ROS: the CDR codings, both time bases, refusals, read back."""
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from std_msgs.msg import Float64
import yaml

from bag_factory import _wrench
from sma_control.ident.bag_io import (decode_force, encode_float64, FLOAT_TYPE, FORCE_TYPE,
                                      read_bag, typestore)
from sma_control.ident.bag_writer import ANSWER_STEP_NS, BagWriteError, ExperimentBag

T0 = 1_700_000_000_123_456_789


def force_raw(stamp_ns: int, fz: float, frame: str = 'load_cell',
              little_endian: bool = True) -> bytes:
    return bytes(typestore().serialize_cdr(_wrench(stamp_ns, fz, frame), FORCE_TYPE,
                                           little_endian=little_endian))


def current_raw(value: float) -> bytes:
    return bytes(typestore().serialize_cdr(typestore().types[FLOAT_TYPE](data=value),
                                           FLOAT_TYPE))


@pytest.mark.parametrize('value', [0.0, -0.0, 0.25, 1e-300, float('inf')])
def test_a_command_is_coded_as_rclpy_codes_it(value):
    raw = encode_float64(value)
    assert raw == bytes(serialize_message(Float64(data=value)))
    assert typestore().deserialize_cdr(raw, FLOAT_TYPE).data == value


@pytest.mark.parametrize('frame', ['', 'a', 'load_cell', 'a_longer_frame_name'])
@pytest.mark.parametrize('little_endian', [True, False])
def test_a_force_sample_decodes_as_rosbags_does(frame, little_endian):
    raw = force_raw(T0, 7.125, frame, little_endian)
    assert decode_force(raw) == (T0, 7.125)


def messages(path: Path):
    """Return (topic, log time, decoded message) of every message, in log-time order."""
    with Reader(path) as reader:
        return [(c.topic, t, typestore().deserialize_cdr(raw, c.msgtype))
                for c, t, raw in reader.messages()]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_on_stamps_the_answers_follow_their_sample(tmp_path, storage):
    bag = ExperimentBag(str(tmp_path / 'b'), storage, '/force', '/current',
                        '/current_command', stamps=True)
    bag.write_command(0.1, now_ns=5)                     # before any sample: arrival time
    assert bag.write_force(force_raw(T0, 3.0), now_ns=99) == T0
    bag.write_command(0.2, now_ns=99)
    bag.write_current(current_raw(0.2), now_ns=99)
    bag.write_force(force_raw(T0 + 50_000_000, 3.5), now_ns=1)   # arrival times ignored
    bag.write_current(current_raw(0.2), now_ns=1)
    bag.set_custom_data({'excite.design': 'prs'})
    bag.close()
    bag.close()                                           # twice is harmless
    assert not bag.is_open
    got = [(topic, t, getattr(m, 'data', None)) for topic, t, m in messages(tmp_path / 'b')]
    assert got == [('/current_command', 5, 0.1), ('/force', T0, None),
                   ('/current_command', T0 + ANSWER_STEP_NS, 0.2),
                   ('/current', T0 + 2 * ANSWER_STEP_NS, 0.2),
                   ('/force', T0 + 50_000_000, None),
                   ('/current', T0 + 50_000_000 + ANSWER_STEP_NS, 0.2)]
    meta = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data'] == {'excite.design': 'prs'}
    series = read_bag(str(tmp_path / 'b'))               # identify reads it
    assert list(series.force.value) == [3.0, 3.5] and list(series.current.value) == [0.2, 0.2]


def test_on_arrival_every_message_is_filed_when_it_came(tmp_path):
    bag = ExperimentBag(str(tmp_path / 'b'), 'mcap', '/ns/force', '/ns/current',
                        '/ns/current_command', stamps=False)
    assert bag.write_force(force_raw(T0, 3.0), now_ns=1000) == T0
    bag.write_current(current_raw(0.3), now_ns=2000)
    bag.write_command(0.3, now_ns=1500)
    bag.close()
    assert [(topic, t) for topic, t, _ in messages(tmp_path / 'b')] == [
        ('/ns/force', 1000), ('/ns/current_command', 1500), ('/ns/current', 2000)]


def test_an_existing_folder_or_an_unknown_storage_is_refused_and_left_alone(tmp_path):
    existing = tmp_path / 'taken'
    existing.mkdir()
    (existing / 'keep.txt').write_text('mine')
    with pytest.raises(BagWriteError, match='taken'):
        ExperimentBag(str(existing), 'mcap', '/f', '/c', '/cc', stamps=True)
    assert (existing / 'keep.txt').read_text() == 'mine'
    with pytest.raises(BagWriteError, match="storage must be one of mcap, sqlite3, got 'db'"):
        ExperimentBag(str(tmp_path / 'new'), 'db', '/f', '/c', '/cc', stamps=True)
    assert not (tmp_path / 'new').exists()


def test_discard_removes_the_bag(tmp_path):
    bag = ExperimentBag(str(tmp_path / 'b'), 'mcap', '/f', '/c', '/cc', stamps=True)
    bag.discard()
    assert not bag.is_open and not (tmp_path / 'b').exists()
