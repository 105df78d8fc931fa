"""
Bags that went wrong: interrupted recordings, corruption inside the file, foreign files.

Adds to ``test_bag_io.py`` (truncated, garbage, empty, count mismatches) and
``test_excite_node.py`` (SIGINT on mcap, an existing folder refused):

* ``excite`` stopped by SIGTERM (both storages) or SIGINT (sqlite3) leaves a
  closed bag that reads up to the interruption, and the wire at 0 A;
* ``excite`` refuses an existing *file* or an empty folder as its output
  and leaves it as it was;
* a block of bytes damaged inside a bag (not at its end) is refused with a
  clear error, never read as a shorter or different series;
* a ROS 1 bag, a non-ROS MCAP (JSON channels), a folder whose
  ``metadata.yaml`` is not rosbag2's: each a clear error.

Not detectable, and documented as such: a bit flipped inside a stored
number.  rosbags writes MCAP without chunk or data CRCs, so no reader can
tell such a value from a real one.
"""
import json
import signal

import pytest

from bag_factory import write_project_bag
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.ident.bag_io import BagError, read_bag
from test_excite_node import Responder

STORAGE_SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}


@pytest.mark.ros
@pytest.mark.parametrize('sig, storage', [(signal.SIGTERM, 'mcap'), (signal.SIGTERM, 'sqlite3'),
                                          (signal.SIGINT, 'sqlite3')])
def test_interrupted_recording_is_closed_and_reads_up_to_the_interruption(tmp_path, sig,
                                                                          storage):
    out = tmp_path / 'bag'
    params = {'output': str(out), 'use_sim_time': True, 'samples': 100000, 'storage': storage}
    with RosTestNode('responder') as ros, NodeProcess('excite', params=params) as proc:
        plant = Responder(ros)
        assert ros.spin_until(plant.ready, 20.0), proc.output()
        ros.spin_for(0.3)
        plant.sample()
        # + 1: excite holds 0 A until the responder's first current came (not recorded)
        assert ros.spin_until(lambda: len(plant.commands) >= 50 + 1, 30.0), proc.output()
        proc.signal(sig)
        ros.spin_until(lambda: not proc.alive(), 10.0)
        code = proc.proc.wait(10)
        log = proc.output()
    assert code == 0, log
    assert 'interrupted after' in log, log
    assert (out / 'metadata.yaml').exists()             # closed: the metadata is written
    series = read_bag(str(out))
    assert series.storage == storage
    assert 50 <= len(series.force.value) <= len(plant.commands)
    assert plant.commands[-1] == 0.0                      # and the wire left at 0 A


@pytest.mark.ros
@pytest.mark.parametrize('existing', ['file', 'empty_folder'])
def test_excite_refuses_an_existing_file_or_empty_folder(tmp_path, existing):
    out = tmp_path / 'bag'
    if existing == 'file':
        out.write_bytes(b'precious data')
    else:
        out.mkdir()
    with NodeProcess('excite', params={'output': str(out)}) as proc:
        code = proc.proc.wait(30)
    assert code == 2, proc.output()
    assert 'refusing to overwrite' in proc.output()
    if existing == 'file':
        assert out.read_bytes() == b'precious data'
    else:
        assert out.is_dir() and not any(out.iterdir())


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('where', [0.3, 0.5, 0.7])
def test_damage_inside_a_bag_is_refused_with_a_reason(tmp_path, storage, where):
    bag = write_project_bag(tmp_path / 'b', storage, n=3000)
    f = next(p for p in bag.iterdir() if p.suffix == STORAGE_SUFFIX[storage])
    data = bytearray(f.read_bytes())
    start = int(len(data) * where)
    for i in range(start, start + 64):
        data[i] ^= 0xFF
    damaged = tmp_path / f'damaged{f.suffix}'
    damaged.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r'cannot read|do not match|refusing') as err:
        read_bag(str(damaged))
    assert str(damaged) in str(err.value)


def test_a_ros1_bag_is_refused_by_name(tmp_path):
    old = tmp_path / 'run.bag'
    old.write_bytes(b'#ROSBAG V2.0\n' + bytes(range(256)) * 8)
    with pytest.raises(BagError, match=r"run.bag.*\.bag"):
        read_bag(str(old))


def test_a_non_ros_mcap_is_refused_with_a_reason(tmp_path):
    from mcap.writer import Writer
    path = tmp_path / 'json.mcap'
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='', library='someone else')
        schema = w.register_schema('Force', 'jsonschema', b'{"type": "object"}')
        channel = w.register_channel('/force', 'json', schema)
        for k in range(100):
            w.add_message(channel, log_time=k * 50_000_000, publish_time=k * 50_000_000,
                          data=json.dumps({'z': 3.0 + k}).encode())
        w.finish()
    with pytest.raises(BagError) as err:
        read_bag(str(path))
    assert 'json.mcap' in str(err.value)


def test_a_folder_with_foreign_metadata_is_refused(tmp_path):
    bag = write_project_bag(tmp_path / 'b')
    (bag / 'metadata.yaml').write_text('project: something else\nfiles: [a, b]\n')
    with pytest.raises(BagError) as err:
        read_bag(str(bag))
    assert str(bag) in str(err.value)
