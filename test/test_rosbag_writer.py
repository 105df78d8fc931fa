"""
The crash-safe writer, the reader of bags whose recorder died, and reindex (real files).

A killed recorder leaves on disk what the writer had handed to the operating
system: a copy of the storage file taken while the writer is still open is
that state, and a prefix of a closed file is a kill at any byte.  Counts are
checked against the ``mcap`` library's stream reader (an independent parser)
and rosbags' ``Reader``; the writer's clock is a counter here so that the
age bound is checked without timing anything.
"""
import hashlib
import io
import random
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader
import yaml

from bag_factory import _wrench
from sma_control.ident.bag_io import BagError, encode_float64, FORCE_TYPE, read_bag, typestore
from sma_control.ident.bag_recovery import RecoveryError, reindex, REINDEXED, scan_mcap
from sma_control.ident.bag_writer import ExperimentBag
from sma_control.ident.rosbag_writer import BagWriter, BagWriterError, ChunkPolicy

T0 = 1_700_000_000_000_000_000
PERIOD_NS = 1_000_000


class Ticks:
    """The writer's clock: advanced by the test, not by time."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def force_raw(k: int) -> bytes:
    return bytes(typestore().serialize_cdr(_wrench(T0 + k * PERIOD_NS, 0.5 * k, 'cell'),
                                           FORCE_TYPE))


def on_disk(path: Path) -> int:
    """Messages the file holds in complete chunks, by the mcap library's stream reader."""
    n = 0
    try:
        for record in StreamReader(io.BytesIO(path.read_bytes()), validate_crcs=True).records:
            n += isinstance(record, Message)
    except Exception:  # noqa: BLE001  (the stream reader ends a cut file with some error)
        pass
    return n


def experiment_bag(path: Path, samples: int, close: bool = True, **kw) -> ExperimentBag:
    bag = ExperimentBag(str(path), 'mcap', '/force', '/current', '/current_command',
                        stamps=True, **kw)
    for k in range(samples):
        bag.write_force(force_raw(k), 0)
        bag.write_current(encode_float64(0.01 * k), 0)
        bag.write_command(0.01 * k, 0)
    if close:
        bag.close()
    return bag


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_at_most_max_messages_wait_and_the_rest_is_on_disk(tmp_path, storage):
    policy = ChunkPolicy(max_messages=50, max_age_s=1e9)
    w = BagWriter(str(tmp_path / 'b'), storage, policy, clock=Ticks())
    c = w.add_connection('/force', FORCE_TYPE)
    f = tmp_path / 'b' / ('b.mcap' if storage == 'mcap' else 'b.db3')
    for k in range(1, 501):
        w.write(c, T0 + k, force_raw(k))
        if k % 37 == 0:          # what a kill now would leave
            if storage == 'mcap':
                kept = on_disk(f)
            else:
                with sqlite3.connect(f'file:{f}?mode=ro', uri=True) as db:
                    kept = db.execute('SELECT count(*) FROM messages').fetchone()[0]
            assert k - kept == w.pending < 50
            assert kept == 50 * (k // 50)
    assert w.max_pending_messages == 50
    w.close()
    with Reader(tmp_path / 'b') as reader:
        assert sum(1 for _ in reader.messages()) == 500


def test_a_message_waits_at_most_max_age_even_when_no_other_comes(tmp_path):
    clock = Ticks()
    w = BagWriter(str(tmp_path / 'b'), 'mcap', ChunkPolicy(max_messages=1000, max_age_s=0.5),
                  clock=clock)
    c = w.add_connection('/force', FORCE_TYPE)
    f = tmp_path / 'b' / 'b.mcap'
    w.write(c, T0, force_raw(0))
    clock.now = 0.49
    w.tick()
    assert on_disk(f) == 0 and w.pending == 1
    clock.now = 0.5
    w.tick()                             # no new message: the tick writes the chunk
    assert on_disk(f) == 1 and w.pending == 0
    for step in range(1, 60):            # ticks every 0.1 s, a message every 0.2 s
        clock.now = 0.5 + 0.1 * step
        if step % 2 == 0:
            w.write(c, T0 + step, force_raw(step))
        w.tick()
        assert w.pending <= 3
    # the bound: max_age_s and at most one tick period more
    assert 0.5 <= w.max_pending_s <= 0.6 + 1e-9
    w.close()


def test_any_topics_and_types_with_their_qos(tmp_path):
    qos = [{'history': 'keep_last', 'depth': 7, 'reliability': 'best_effort',
            'durability': 'volatile', 'deadline': {'sec': 0, 'nsec': 0},
            'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'automatic',
            'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
            'avoid_ros_namespace_conventions': False}]
    ts = typestore()
    w = BagWriter(str(tmp_path / 'b'))
    text = w.add_connection('/log', 'std_msgs/msg/String', offered_qos_profiles=qos)
    joints = w.add_connection('/joints', 'sensor_msgs/msg/JointState')
    with pytest.raises(BagWriterError, match='added twice'):
        w.add_connection('/log', 'std_msgs/msg/String')
    with pytest.raises(BagWriterError, match='unknown message type'):
        w.add_connection('/x', 'no_pkg/msg/Nothing')
    w.write(text, T0, bytes(ts.serialize_cdr(ts.types['std_msgs/msg/String'](data='hi'),
                                             'std_msgs/msg/String')))
    js = ts.types['sensor_msgs/msg/JointState'](
        header=_wrench(T0, 0.0, 'j').header, name=['a'], position=np.array([1.5]),
        velocity=np.array([], float), effort=np.array([], float))
    w.write(joints, T0 + 5, bytes(ts.serialize_cdr(js, 'sensor_msgs/msg/JointState')))
    w.close()
    with Reader(tmp_path / 'b') as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns['/log'].ext.offered_qos_profiles[0].depth == 7
        got = {c.topic: ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()}
    assert got['/log'].data == 'hi' and list(got['/joints'].position) == [1.5]
    info = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == 2


def test_a_bag_open_while_copied_reads_up_to_its_last_chunk(tmp_path):
    bag = experiment_bag(tmp_path / 'b', 1000, close=False)
    kill = tmp_path / 'killed'
    kill.mkdir()
    shutil.copy(tmp_path / 'b' / 'b.mcap', kill / 'b.mcap')      # as SIGKILL leaves it
    waiting = bag.writer.pending
    bag.close()
    series = read_bag(str(kill))
    assert len(series.force.value) == 1000 - waiting // 3 - (waiting % 3 > 0)
    assert series.notes[0].startswith('bag ends early: recorder stopped at 1.0 s; '
                                      f'{len(series.force.value)} samples read')
    whole = read_bag(str(tmp_path / 'b'))
    assert whole.notes == [] and len(whole.force.value) == 1000
    n = len(series.force.value)
    assert np.array_equal(series.force.value, whole.force.value[:n])


def test_every_prefix_reads_up_to_its_last_complete_chunk_or_is_refused(tmp_path):
    experiment_bag(tmp_path / 'b', 2000)
    data = (tmp_path / 'b' / 'b.mcap').read_bytes()
    rng = random.Random(5)
    cuts = sorted({0, 1, 8, 9, 30, len(data) - 1, len(data) - 37, len(data) - 38}
                  | {rng.randrange(len(data)) for _ in range(40)})
    read = refused = 0
    for cut in cuts:
        f = tmp_path / f'cut{cut}.mcap'
        f.write_bytes(data[:cut])
        expected = on_disk(f) // 3       # three messages a sample, chunks of 300 messages
        try:
            series = read_bag(str(f))
        except BagError as exc:
            assert expected == 0, (cut, exc)
            assert 'nothing readable' in str(exc) and str(f) in str(exc)
            refused += 1
            continue
        assert len(series.force.value) == expected, cut
        assert series.notes[0].startswith('bag ends early'), cut
        read += 1
    assert read > 30 and refused >= 4


def test_a_killed_sqlite3_bag_reads_its_committed_messages(tmp_path):
    policy = ChunkPolicy(max_messages=90)
    bag = ExperimentBag(str(tmp_path / 'b'), 'sqlite3', '/force', '/current',
                        '/current_command', stamps=True, policy=policy)
    for k in range(100):
        bag.write_force(force_raw(k), 0)
        bag.write_current(encode_float64(0.1), 0)
        bag.write_command(0.1, 0)
    kill = tmp_path / 'killed'
    kill.mkdir()
    shutil.copy(tmp_path / 'b' / 'b.db3', kill / 'b.db3')
    bag.close()
    series = read_bag(str(kill))
    assert len(series.force.value) == 90       # three commits of 90 messages: 270 of 300
    assert series.notes[0].startswith('bag ends early: recorder stopped at 0.1 s; 90 samples')
    reindex(str(kill))
    assert read_bag(str(kill)).notes == []


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_reindex_makes_a_killed_bag_whole_and_leaves_the_recorded_file(tmp_path):
    bag = experiment_bag(tmp_path / 'b', 700, close=False)
    bag.set_custom_data({'excite.design': 'prs'})
    experiment_bag(tmp_path / 'more', 10, close=False)    # a few more chunks after the record
    for k in range(700, 1200):
        bag.write_force(force_raw(k), 0)
        bag.write_current(encode_float64(0.2), 0)
    kill = tmp_path / 'killed'
    kill.mkdir()
    recorded = kill / 'b.mcap'
    shutil.copy(tmp_path / 'b' / 'b.mcap', recorded)
    with open(recorded, 'ab') as f:
        f.write(b'\x06\x40\x00')         # and a chunk header cut off by the kill
    before = digest(recorded)
    result = reindex(str(kill))
    assert digest(recorded) == before                       # never touched
    whole = kill / ('b' + REINDEXED)
    assert result.files == [whole.name] and 'metadata.yaml' in result.written
    scan = scan_mcap(recorded)
    with Reader(kill) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert sum(1 for _ in reader.messages()) == scan.messages == result.messages
    assert counts['/force'] == len(read_bag(str(kill)).force.value)
    assert read_bag(str(kill)).notes == []
    with open(whole, 'rb') as f:            # the mcap library reads the whole copy too
        assert sum(1 for _ in make_reader(f).iter_messages()) == scan.messages
    info = yaml.safe_load((kill / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data'] == {'excite.design': 'prs'}    # from the MCAP file
    assert info['relative_file_paths'] == [whole.name]
    again = reindex(str(kill))                   # the old metadata kept; the file still intact
    assert (kill / 'metadata.yaml.orig').exists() and digest(recorded) == before
    assert again.messages == result.messages
    with pytest.raises(RecoveryError, match='metadata.yaml.orig'):
        reindex(str(kill))


def test_reindex_of_a_closed_bag_gives_the_counts_of_its_metadata(tmp_path):
    experiment_bag(tmp_path / 'b', 321)
    meta = tmp_path / 'b' / 'metadata.yaml'
    first = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
    result = reindex(str(tmp_path / 'b'))
    again = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
    assert result.written == ['metadata.yaml'] and result.files == ['b.mcap']
    for key in ('message_count', 'duration', 'starting_time', 'topics_with_message_count',
                'relative_file_paths'):
        assert again[key] == first[key], key


@pytest.mark.parametrize('content', [b'', b'\x89MCAP0\r\n\x01\x05', b'not a bag at all'])
def test_nothing_readable_is_refused_clearly(tmp_path, content):
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'b.mcap').write_bytes(content)
    with pytest.raises(BagError, match='nothing readable'):
        read_bag(str(tmp_path / 'b'))
    with pytest.raises(RecoveryError):
        reindex(str(tmp_path / 'b'))
    assert (tmp_path / 'b' / 'b.mcap').read_bytes() == content
    assert not (tmp_path / 'b' / 'metadata.yaml').exists()


def test_identify_fits_a_killed_bag_and_says_it_ends_early(tmp_path):
    import json
    from bag_factory import signals
    from sma_control.ident import report
    from sma_control.ident.identify_bag import IdentifyOptions, identify_bag
    t, force, current = signals(1234)
    ts = typestore()
    bag = ExperimentBag(str(tmp_path / 'rec'), 'mcap', '/force', '/current',
                        '/current_command', stamps=True)
    for k in range(1234):
        bag.write_force(bytes(ts.serialize_cdr(_wrench(int(t[k]), force[k]), FORCE_TYPE)), 0)
        bag.write_current(encode_float64(current[k]), 0)
    killed = tmp_path / 'killed'
    killed.mkdir()
    shutil.copy(tmp_path / 'rec' / 'rec.mcap', killed / 'rec.mcap')
    result = identify_bag(str(killed), IdentifyOptions(model='tvp'))
    note = result.notes[0]
    # 2468 messages: eight chunks of 300 on disk, 68 waiting (34 samples) when it was killed
    assert bag.writer.pending == 68
    assert note.startswith('bag ends early: recorder stopped at 60.0 s; 1200 samples read')
    assert result.samples == 1200
    assert f'note: {note}' in '\n'.join(report.console_lines(result))
    summary = json.loads(json.dumps(report.summary(result)))      # summary.json's content
    assert note in summary['notes']
    bag.close()


def test_a_flipped_byte_inside_a_chunk_is_refused(tmp_path):
    experiment_bag(tmp_path / 'b', 2000)
    f = tmp_path / 'b' / 'b.mcap'
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0x01         # inside a stored message: only the chunk CRC tells
    f.write_bytes(bytes(data))
    with pytest.raises(BagError, match='cannot read'):
        read_bag(str(tmp_path / 'b'))
