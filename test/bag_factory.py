"""
Bags for the tests: the project's writer (rosbags) and writers the project did not write.

Independent writers: ``mcap`` + ``mcap-ros2-support`` for MCAP, and Python's
``sqlite3`` with the rosbag2 (Foxy-era) schema for .db3 files.
"""
import sqlite3
from pathlib import Path
from typing import Dict, Optional

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from sma_control.ident.bag_io import FLOAT_TYPE, FORCE_TYPE, typestore

PERIOD_NS = 50_000_000
T0_NS = 1_700_000_000_000_000_000


def signals(n: int = 300, seed: int = 0):
    """Force stamps [ns], force [N] and current [A] of a simple first-order wire."""
    rng = np.random.default_rng(seed)
    current = np.repeat(rng.choice([0.0, 0.1, 0.2, 0.3, 0.4], n // 20 + 1), 20)[:n]
    force = np.zeros(n)
    for k in range(1, n):
        force[k] = 0.95 * force[k - 1] + 1.0 * current[k - 1]
    force = 2.9 + force + rng.normal(0, 0.01, n)
    return T0_NS + PERIOD_NS * np.arange(n, dtype=np.int64), force, current


def _wrench(stamp_ns: int, fz: float, frame: str = 'load_cell'):
    ts = typestore()
    t = ts.types
    return t[FORCE_TYPE](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10 ** 9),
                                                   nanosec=int(stamp_ns % 10 ** 9)),
            frame_id=frame),
        wrench=t['geometry_msgs/msg/Wrench'](
            force=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=float(fz)),
            torque=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)))


def write_project_bag(path: Path, storage: str = 'mcap', n: int = 300,
                      force_topic: str = '/force', current_topic: Optional[str] = '/current',
                      frames=None, stamps=None, skip_force=False,
                      custom_data: Optional[Dict[str, str]] = None) -> Path:
    """Write a bag as excite/ros2 bag record would, with rosbags' Writer."""
    ts = typestore()
    t, f, c = signals(n)
    if stamps is not None:
        t = np.asarray(stamps, np.int64)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        cf = w.add_connection(force_topic, FORCE_TYPE, typestore=ts)
        cc = w.add_connection(current_topic, FLOAT_TYPE, typestore=ts) if current_topic else None
        for key, value in (custom_data or {}).items():
            w.set_custom_data(key, value)
        for k in range(n):
            frame = frames[k % len(frames)] if frames else 'load_cell'
            if not skip_force:
                w.write(cf, int(t[k]), ts.serialize_cdr(_wrench(t[k], f[k], frame), FORCE_TYPE))
            if cc is not None:
                msg = ts.types[FLOAT_TYPE](data=float(c[k]))
                w.write(cc, int(t[k]) + 1_000_000, ts.serialize_cdr(msg, FLOAT_TYPE))
    return path


def write_signal_bag(path: Path, force, current, period_ns: int = PERIOD_NS) -> Path:
    """Write given force [N] and current [A] samples as excite does (current 1 ms after)."""
    ts = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cf = w.add_connection('/force', FORCE_TYPE, typestore=ts)
        cc = w.add_connection('/current', FLOAT_TYPE, typestore=ts)
        for k, (f, c) in enumerate(zip(force, current)):
            t = T0_NS + period_ns * k
            w.write(cf, t, ts.serialize_cdr(_wrench(t, f), FORCE_TYPE))
            w.write(cc, t + 1_000_000, ts.serialize_cdr(ts.types[FLOAT_TYPE](data=float(c)),
                                                        FLOAT_TYPE))
    return path


def write_mcap_independent(path: Path, n: int = 300) -> Path:
    """Write a bare .mcap with mcap-ros2-support's writer (not rosbags)."""
    from mcap_ros2.writer import Writer as McapRos2Writer
    ts = typestore()
    t, f, c = signals(n)
    with open(path, 'wb') as stream:
        w = McapRos2Writer(stream)
        s_force = w.register_msgdef(FORCE_TYPE, ts.generate_msgdef(FORCE_TYPE, ros_version=2)[0])
        s_float = w.register_msgdef(FLOAT_TYPE, ts.generate_msgdef(FLOAT_TYPE, ros_version=2)[0])
        for k in range(n):
            msg = {'header': {'stamp': {'sec': int(t[k] // 10 ** 9),
                                        'nanosec': int(t[k] % 10 ** 9)},
                              'frame_id': 'cell'},
                   'wrench': {'force': {'x': 0.0, 'y': 0.0, 'z': float(f[k])},
                              'torque': {'x': 0.0, 'y': 0.0, 'z': 0.0}}}
            w.write_message('/force', s_force, msg, log_time=int(t[k]), publish_time=int(t[k]))
            w.write_message('/current_command', s_float, {'data': float(c[k])},
                            log_time=int(t[k]) + 2_000_000, publish_time=int(t[k]))
        w.finish()
    return path


def write_sqlite_independent(path: Path, n: int = 300) -> Path:
    """Write a bare .db3 in rosbag2's original schema with Python's sqlite3."""
    ts = typestore()
    t, f, c = signals(n)
    con = sqlite3.connect(path)
    con.executescript(
        'CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,'
        ' serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);'
        'CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,'
        ' timestamp INTEGER NOT NULL, data BLOB NOT NULL);')
    con.execute("INSERT INTO topics VALUES (1, '/force', ?, 'cdr', '')", (FORCE_TYPE,))
    con.execute("INSERT INTO topics VALUES (2, '/current', ?, 'cdr', '')", (FLOAT_TYPE,))
    rows = []
    for k in range(n):
        rows.append((1, int(t[k]), bytes(ts.serialize_cdr(_wrench(t[k], f[k]), FORCE_TYPE))))
        rows.append((2, int(t[k]) + 1_000_000, bytes(ts.serialize_cdr(
            ts.types[FLOAT_TYPE](data=float(c[k])), FLOAT_TYPE))))
    con.executemany('INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)', rows)
    con.commit()
    con.close()
    return path
