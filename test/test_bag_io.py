"""Reading bags: both storages, folder or bare file, foreign writers, every refusal."""
import shutil

import numpy as np
import pytest

from bag_factory import (PERIOD_NS, signals, write_mcap_independent, write_project_bag,
                         write_sqlite_independent)
from sma_control.ident.bag_io import BagError, read_bag, resolve_topic


def _check(series, n=300, current_topic='/current'):
    t, f, c = signals(n)
    assert series.force.topic == '/force'
    assert series.current.topic == current_topic
    assert np.array_equal(series.force.stamp_ns, t)
    assert np.array_equal(series.force.value, f)
    assert np.array_equal(series.current.value, c)
    assert np.all(series.current.log_ns > t)


@pytest.mark.parametrize('storage, suffix', [('mcap', '.mcap'), ('sqlite3', '.db3')])
def test_project_bags_folder_and_bare_file(tmp_path, storage, suffix):
    bag = write_project_bag(tmp_path / 'b', storage)
    _check(read_bag(str(bag)))
    bare = next(bag.glob('*' + suffix))
    series = read_bag(str(bare))
    assert series.storage == storage
    _check(series)


def test_independent_mcap_writer_bare_file_and_fallback_topic(tmp_path):
    path = write_mcap_independent(tmp_path / 'foreign.mcap')
    series = read_bag(str(path))
    _check(series, current_topic='/current_command')
    assert any('using /current_command' in n for n in series.notes)


def test_independent_sqlite_writer(tmp_path):
    _check(read_bag(str(write_sqlite_independent(tmp_path / 'foreign.db3'))))


def test_variable_frame_id_goes_through_the_deserializer(tmp_path):
    bag = write_project_bag(tmp_path / 'b', frames=['a', 'long_frame_name', 'xyz'])
    _check(read_bag(str(bag)))


def test_namespaced_topics_resolve(tmp_path):
    bag = write_project_bag(tmp_path / 'b', force_topic='/left/force',
                            current_topic='/left/current')
    series = read_bag(str(bag))
    assert series.force.topic == '/left/force' and series.current.topic == '/left/current'


def test_topics_without_a_leading_slash_resolve(tmp_path):
    """rosbag2's own test bags record 'force', 'AAA': exact names first, then '/name'."""
    bag = write_project_bag(tmp_path / 'b', force_topic='force', current_topic='AAA')
    series = read_bag(str(bag), force_topic='force', current_topics=['AAA'])
    assert series.force.topic == 'force' and series.current.topic == 'AAA'
    assert read_bag(str(bag), force_topic='/force', current_topics=['/AAA']).force.topic == \
        'force'
    both = write_project_bag(tmp_path / 'c', force_topic='force', current_topic='/force_copy')
    assert read_bag(str(both), current_topics=['force_copy']).current.topic == '/force_copy'


def test_resolution_order_exact_then_slash_then_one_namespace():
    topics = ['force', '/force', '/left/force', '/right/current', 'ns/x']
    assert resolve_topic('force', topics) == 'force'
    assert resolve_topic('/force', topics) == '/force'
    assert resolve_topic('current', topics) == '/right/current'
    assert resolve_topic('x', topics) == 'ns/x'
    assert resolve_topic('/left/force', topics) == '/left/force'
    assert resolve_topic('left/force', topics) == '/left/force'
    assert resolve_topic('other/force', topics) is None
    with pytest.raises(BagError, match=r"topic 'y' is ambiguous in the bag: \['/a/y', '/b/y'\]"):
        resolve_topic('y', ['/a/y', '/b/y'])


def test_missing_topic_lists_topics_with_types(tmp_path):
    bag = write_project_bag(tmp_path / 'b', current_topic='/other')
    with pytest.raises(BagError) as err:
        read_bag(str(bag))
    text = str(err.value)
    assert "none of the current topics ['current', 'current_command']" in text
    assert '/force (geometry_msgs/msg/WrenchStamped, 300 messages)' in text
    assert '/other (std_msgs/msg/Float64, 300 messages)' in text
    with pytest.raises(BagError, match="force topic 'wrench' not in the bag"):
        read_bag(str(bag), force_topic='wrench')


def test_wrong_type_refused(tmp_path):
    bag = write_project_bag(tmp_path / 'b', force_topic='/force', current_topic='/current')
    with pytest.raises(BagError, match='topic /current has type std_msgs/msg/Float64, '
                                       'expected geometry_msgs/msg/WrenchStamped'):
        read_bag(str(bag), force_topic='current')


def test_empty_bag_and_empty_topic_refused(tmp_path):
    empty = write_project_bag(tmp_path / 'e', n=0)
    with pytest.raises(BagError, match='no messages on /force'):
        read_bag(str(empty))
    no_force = write_project_bag(tmp_path / 'nf', skip_force=True)
    with pytest.raises(BagError, match='no messages on /force'):
        read_bag(str(no_force))


def test_bag_without_topics_refused(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    with Writer(tmp_path / 'z', version=9, storage_plugin=StoragePlugin.MCAP):
        pass
    with pytest.raises(BagError, match='empty: it has no topics'):
        read_bag(str(tmp_path / 'z'))


def test_not_found_and_folder_without_metadata(tmp_path):
    with pytest.raises(BagError, match='bag not found'):
        read_bag(str(tmp_path / 'nope'))
    bag = write_project_bag(tmp_path / 'b')
    (bag / 'metadata.yaml').unlink()          # a closed storage file is read directly
    series = read_bag(str(bag))
    assert len(series.force.value) == 300
    assert series.notes[0].startswith(f'{bag} has no metadata.yaml: read b.mcap directly')
    (bag / 'b.mcap').unlink()
    with pytest.raises(BagError, match='folder without metadata.yaml'):
        read_bag(str(bag))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_truncated_or_garbage_file_refused(tmp_path, storage):
    bag = write_project_bag(tmp_path / 'b', storage, n=3000)
    f = next(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
    data = f.read_bytes()
    f.write_bytes(data[:len(data) // 2])
    # rosbags' writer keeps 1 MiB chunks: half of this file holds no complete one
    refused = 'nothing readable' if storage == 'mcap' else 'cannot read'
    with pytest.raises(BagError, match=refused):
        read_bag(str(f))
    garbage = tmp_path / f'garbage{f.suffix}'
    garbage.write_bytes(b'this is not a bag' * 100)
    with pytest.raises(BagError, match=refused + '.*' if storage == 'sqlite3'
                       else 'nothing readable.*not an MCAP file'):
        read_bag(str(garbage))


def test_count_mismatch_with_metadata_refused(tmp_path):
    bag = write_project_bag(tmp_path / 'b')
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('message_count: 300', 'message_count: 400'))
    with pytest.raises(BagError, match=r'read 300 of 400 messages.*refusing to fit'):
        read_bag(str(bag))


def test_qos_text_mismatch_falls_back_to_storage_files(tmp_path):
    """The zero-message pitfall: metadata.yaml QoS differs from the storage's."""
    bag = write_project_bag(tmp_path / 'b')
    meta = bag / 'metadata.yaml'
    text = meta.read_text().replace('offered_qos_profiles: []', 'offered_qos_profiles:\n'
                                    '      - history: keep_last\n        depth: 7\n'
                                    '        reliability: reliable\n'
                                    '        durability: volatile\n'
                                    '        deadline: {sec: 0, nsec: 0}\n'
                                    '        lifespan: {sec: 0, nsec: 0}\n'
                                    '        liveliness: automatic\n'
                                    '        liveliness_lease_duration: {sec: 0, nsec: 0}\n'
                                    '        avoid_ros_namespace_conventions: false', 1)
    meta.write_text(text)
    series = read_bag(str(bag))
    _check(series)
    assert any('read the storage files directly' in n for n in series.notes)


def test_stamps_are_kept_as_recorded_for_the_aligner(tmp_path):
    t, _, _ = signals(300)
    stamps = t.copy()
    stamps[100] = stamps[99]
    series = read_bag(str(write_project_bag(tmp_path / 'b', stamps=stamps)))
    assert np.count_nonzero(np.diff(series.force.stamp_ns) == 0) == 1
    assert np.all(np.diff(t) == PERIOD_NS)


def test_copy_of_bag_folder_under_new_name_reads(tmp_path):
    bag = write_project_bag(tmp_path / 'b')
    shutil.copytree(bag, tmp_path / 'renamed')
    _check(read_bag(str(tmp_path / 'renamed')))
