"""
Read force and current series from rosbag2 bags (mcap or sqlite3) with ``rosbags``.

A bag is a folder with ``metadata.yaml`` or a bare ``.mcap``/``.db3`` file.
rosbags 0.11 can silently return zero messages from a folder whose
``metadata.yaml`` QoS text differs from the storage file's, so every count
read is checked against the count the bag declares; on a mismatch the storage
files are read directly, and if the counts still disagree the bag is refused.

A bag whose recorder died (a folder without ``metadata.yaml``, an MCAP file
without summary or footer) is read up to its last complete chunk through
``bag_recovery``, with a note ``bag ends early: ...``; one with nothing
readable is refused.

``decode_force`` and ``encode_float64`` are the same layouts one message
at a time, for ``excite``'s recorder (``bag_writer.py``).

Decoding: rosbags' Python deserializer costs microseconds a message, which
is minutes for an hour at 1 kHz.  ``WrenchStamped`` with one ``frame_id``
and ``Float64`` have a fixed little-endian CDR layout, so batches of raw
messages are decoded at once through a numpy structured view; the first and
last message of every batch are checked against the rosbags deserializer, and
anything else (another layout, big-endian data) goes through the deserializer.
"""
import struct
from dataclasses import dataclass, field
from pathlib import Path
import tempfile
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore

from sma_control.ident.bag_recovery import (MAGIC, RecoveryError, scan_mcap, storage_files,
                                            whole_mcap)

FORCE_TYPE = 'geometry_msgs/msg/WrenchStamped'
FLOAT_TYPE = 'std_msgs/msg/Float64'
_CDR_LE = b'\x00\x01\x00\x00'
_BATCH = 1 << 18
_TYPESTORE = None
REINDEX_HINT = 'ros2 run sma_control reindex --ros-args -p bag:=FOLDER'
# rosbags reads sqlite3 through apsw and mcap with struct/zstd: a damaged file can
# raise ReaderError, OSError, struct.error, EOFError, zstd or apsw errors (plain
# Exception subclasses), so any of them becomes a BagError naming the file
_READ_ERRORS = (ReaderError, Exception)


class BagError(RuntimeError):
    """The bag cannot be used; the message says why."""


def typestore():
    """Return the (cached) ROS 2 Jazzy typestore."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


@dataclass
class TopicData:
    """Messages of one topic: log times [ns], values; stamps [ns] for stamped types."""

    topic: str
    msgtype: str
    log_ns: np.ndarray
    value: np.ndarray
    stamp_ns: Optional[np.ndarray] = None


@dataclass
class BagSeries:
    """What identification needs from a bag."""

    path: str
    storage: str
    force: TopicData
    current: TopicData
    topics: Dict[str, Tuple[str, int]]
    notes: List[str] = field(default_factory=list)


def _align8(x: int) -> int:
    return (x + 7) & ~7


def _decode_float64(raws: List[bytes]) -> Tuple[np.ndarray, None]:
    if all(len(r) == 12 for r in raws) and _uniform_header(raws):
        buf = np.frombuffer(b''.join(raws), dtype=np.dtype(
            {'names': ['v'], 'formats': ['<f8'], 'offsets': [4], 'itemsize': 12}))
        values = buf['v'].astype(float)
        _check_against_deserializer(raws, FLOAT_TYPE, values, None)
        return values, None
    ts = typestore()
    return np.array([ts.deserialize_cdr(r, FLOAT_TYPE).data for r in raws], float), None


def _uniform_header(raws: List[bytes]) -> bool:
    return raws[0][:4] == _CDR_LE and raws[-1][:4] == _CDR_LE


def _force_z_offset(raw: bytes) -> Optional[int]:
    """
    Return where force.z sits in a little-endian CDR WrenchStamped, or None.

    The layout: the 4-byte CDR header, stamp (sec, nanosec), frame_id (a
    length and its characters), then six doubles aligned to 8 from the
    end of the header; None for another layout (big-endian, say).
    """
    size = len(raw)
    if size < 16 or raw[:4] != _CDR_LE:
        return None
    slen = struct.unpack_from('<I', raw, 12)[0]
    fz = 4 + _align8(12 + slen) + 16
    return fz if fz + 8 + 24 == size else None


def decode_force(raw: bytes) -> Tuple[int, float]:
    """Return (stamp [ns], force.z [N]) of one serialized WrenchStamped."""
    fz = _force_z_offset(raw)
    if fz is not None:
        sec, nsec = struct.unpack_from('<iI', raw, 4)
        return sec * 1_000_000_000 + nsec, struct.unpack_from('<d', raw, fz)[0]
    msg = typestore().deserialize_cdr(raw, FORCE_TYPE)
    return (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            float(msg.wrench.force.z))


def encode_float64(value: float) -> bytes:
    """Return a std_msgs/Float64 as little-endian CDR, as rclpy serializes it."""
    return _CDR_LE + struct.pack('<d', float(value))


def _decode_wrench(raws: List[bytes]) -> Tuple[np.ndarray, np.ndarray]:
    size = len(raws[0])
    fz = _force_z_offset(raws[0])
    if fz is not None and all(len(r) == size for r in raws) and _uniform_header(raws):
        slen = struct.unpack_from('<I', raws[0], 12)[0]
        joined = b''.join(raws)
        head = np.frombuffer(joined, dtype=np.uint8).reshape(-1, size)
        if np.all(head[:, :4] == np.frombuffer(_CDR_LE, np.uint8)) and np.all(
                head[:, 12:16].view('<u4')[:, 0] == slen):
            view = np.frombuffer(joined, dtype=np.dtype(
                {'names': ['sec', 'nsec', 'fz'], 'formats': ['<i4', '<u4', '<f8'],
                 'offsets': [4, 8, fz], 'itemsize': size}))
            stamps = view['sec'].astype(np.int64) * 1_000_000_000 + view['nsec']
            values = view['fz'].astype(float)
            _check_against_deserializer(raws, FORCE_TYPE, values, stamps)
            return values, stamps
    ts = typestore()
    msgs = [ts.deserialize_cdr(r, FORCE_TYPE) for r in raws]
    return (np.array([m.wrench.force.z for m in msgs], float),
            np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                      for m in msgs], np.int64))


def _check_against_deserializer(raws: List[bytes], msgtype: str, values: np.ndarray,
                                stamps: Optional[np.ndarray]) -> None:
    """Check that the fast path agrees with rosbags on the first and last message of the batch."""
    ts = typestore()
    for i in (0, len(raws) - 1):
        msg = ts.deserialize_cdr(raws[i], msgtype)
        if stamps is None:
            ok = msg.data == values[i]
        else:
            ok = (msg.wrench.force.z == values[i] and stamps[i] == (
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec))
        if not ok:
            raise BagError(f'internal: fast CDR decoding disagrees with rosbags on {msgtype}')


_DECODERS = {FORCE_TYPE: _decode_wrench, FLOAT_TYPE: _decode_float64}


def resolve_topic(topic: str, available: Iterable[str]) -> Optional[str]:
    """
    Return the bag topic that ``topic`` names, or None.

    In order: the exact name; the same name with or without its leading
    slash (rosbag2's own test bags record ``force``, ``AAA``); for a name
    without namespace, the one ``/<ns>/force`` (or ``<ns>/force``) of the
    bag.  Raises BagError naming the candidates if that last step finds more
    than one.
    """
    names = set(available)
    if topic in names:
        return topic
    other = topic[1:] if topic.startswith('/') else '/' + topic
    if other in names:
        return other
    base = topic.lstrip('/')
    if '/' in base:
        return None
    hits = sorted(t for t in names if t.endswith('/' + base))
    if len(hits) > 1:
        raise BagError(f'topic {topic!r} is ambiguous in the bag: {hits}; give the full name')
    return hits[0] if hits else None


def _listing(topics: Dict[str, Tuple[str, int]]) -> str:
    if not topics:
        return 'the bag has no topics'
    return 'topics in the bag: ' + ', '.join(
        f'{t} ({ty}, {n} messages)' for t, (ty, n) in sorted(topics.items()))


def _open(path: Path) -> Reader:
    try:
        reader = Reader(path)
        reader.open()
    except FileNotFoundError:
        if path.is_dir():
            files = sorted(str(p.name) for p in path.iterdir()
                           if p.suffix in ('.mcap', '.db3'))
            hint = (f'; it holds {files}: open a storage file directly, e.g. '
                    f'bag:={path / files[0]}') if files else ''
            raise BagError(f'{path} is a folder without metadata.yaml{hint}') from None
        raise BagError(f'bag not found: {path}') from None
    except _READ_ERRORS as exc:
        raise BagError(f'cannot read bag {path}: {type(exc).__name__}: {exc}') from None
    return reader


def _read_topics(reader: Reader, wanted: Dict[str, str]) -> Dict[str, TopicData]:
    """Read every message of the wanted topics ({topic: msgtype}) in batches."""
    conns = [c for c in reader.connections if c.topic in wanted]
    pending: Dict[str, Tuple[List[int], List[bytes]]] = {t: ([], []) for t in wanted}
    parts: Dict[str, List[Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]]] = {
        t: [] for t in wanted}

    def flush(topic: str) -> None:
        times, raws = pending[topic]
        if not raws:
            return
        values, stamps = _DECODERS[wanted[topic]](raws)
        parts[topic].append((np.array(times, np.int64), values, stamps))
        pending[topic] = ([], [])

    for conn, timestamp, raw in reader.messages(connections=conns):
        times, raws = pending[conn.topic]
        times.append(timestamp)
        raws.append(raw)
        if len(raws) >= _BATCH:
            flush(conn.topic)
    out = {}
    for topic, msgtype in wanted.items():
        flush(topic)
        chunks = parts[topic]
        log = np.concatenate([c[0] for c in chunks]) if chunks else np.zeros(0, np.int64)
        val = np.concatenate([c[1] for c in chunks]) if chunks else np.zeros(0)
        stamp = None
        if msgtype == FORCE_TYPE:
            stamp = (np.concatenate([c[2] for c in chunks]) if chunks
                     else np.zeros(0, np.int64))
        out[topic] = TopicData(topic, msgtype, log, val, stamp)
    return out


def _storage_files(path: Path) -> List[Path]:
    return sorted(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))


def read_bag(path: str, force_topic: str = 'force',
             current_topics: Sequence[str] = ('current', 'current_command')) -> BagSeries:
    """
    Read the force topic and the first of ``current_topics`` present; raise BagError.

    Forces come back in N with their stamps [ns], currents in A, log times in ns.
    A bag whose recorder died is read up to its last complete chunk (a note says so).
    """
    p = Path(path)
    if not p.exists():
        raise BagError(f'bag not found: {path}')
    unfinished = _unfinished_file(p)
    if unfinished is not None:
        return _read_unfinished(p, unfinished, force_topic, current_topics)
    return _read_whole(p, path, force_topic, current_topics)


def _has_footer(f: Path) -> bool:
    with open(f, 'rb') as fh:
        size = fh.seek(0, 2)
        if size < 37 + len(MAGIC):
            return False
        fh.seek(size - 37)
        tail = fh.read(37)
    return tail[0] == 0x02 and tail[-8:] == MAGIC


def _unfinished_file(p: Path) -> Optional[Path]:
    """Return the storage file of a bag its recorder did not close, or None."""
    if p.is_dir():
        if (p / 'metadata.yaml').exists():
            return None
        files = storage_files(p)
        if len(files) > 1:
            raise BagError(f'{p} is a folder without metadata.yaml holding several storage '
                           f'files {[f.name for f in files]}: make it whole with '
                           f'{REINDEX_HINT}')
        return files[0] if files else None
    if p.suffix == '.mcap' and not _has_footer(p):
        return p
    return None


def _read_unfinished(p: Path, f: Path, force_topic: str,
                     current_topics: Sequence[str]) -> BagSeries:
    """Read a bag whose recorder died up to its last complete chunk (MCAP) or commit."""
    why = 'no metadata.yaml' if p.is_dir() else 'no MCAP footer'
    if f.suffix == '.mcap' and _has_footer(f):      # closed, but its metadata.yaml is gone
        series = _read_whole(f, str(f), force_topic, current_topics)
        series.path = str(p)
        series.notes.insert(0, f'{p} has no metadata.yaml: read {f.name} directly '
                               f'({REINDEX_HINT} writes it)')
        return series
    if f.suffix == '.db3':
        series = _read_whole(f, str(f), force_topic, current_topics)
        t = [d.log_ns for d in (series.force, series.current) if len(d.log_ns)]
        span = (max(x.max() for x in t) - min(x.min() for x in t)) / 1e9 if t else 0.0
    else:
        try:
            scan = scan_mcap(f)
        except RecoveryError as exc:
            raise BagError(f'bag {p} has nothing readable ({why}): {exc}') from None
        if scan.messages == 0:
            raise BagError(f'bag {p} has nothing readable ({why}; {f.name}: {scan.stop}, '
                           f'no complete chunk before it)')
        with tempfile.TemporaryDirectory(prefix='sma_bag_') as tmp:
            whole = Path(tmp) / 'recovered.mcap'
            whole_mcap(scan, whole)
            series = _read_whole(whole, str(whole), force_topic, current_topics)
        span = (scan.end_ns - scan.start_ns) / 1e9
    series.path = str(p)
    series.notes.insert(0, f'bag ends early: recorder stopped at {span:.1f} s; '
                           f'{len(series.force.value)} samples read ({why}: the recorder '
                           f'did not close the bag; {REINDEX_HINT} makes it whole)')
    return series


def _read_whole(p: Path, path: str, force_topic: str,
                current_topics: Sequence[str]) -> BagSeries:
    reader = _open(p)
    notes: List[str] = []
    try:
        storage = 'sqlite3' if p.suffix == '.db3' else 'mcap'
        if p.is_dir():
            storage = type(reader.storage.storages[0]).__name__.replace('Reader', '').lower() \
                if reader.storage.storages else 'unknown'
        types: Dict[str, str] = {}
        counts: Dict[str, int] = {}
        for c in reader.connections:
            types[c.topic] = c.msgtype
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        topics = {t: (types[t], counts[t]) for t in types}
        if not topics:
            raise BagError(f'bag {path} is empty: it has no topics')
        f_name = resolve_topic(force_topic, types)
        if f_name is None:
            raise BagError(f'force topic {force_topic!r} not in the bag; {_listing(topics)}')
        c_name = None
        for cand in current_topics:
            c_name = resolve_topic(cand, types)
            if c_name is not None:
                break
        if c_name is None:
            raise BagError(f'none of the current topics {list(current_topics)} is in the bag; '
                           f'{_listing(topics)}')
        if c_name.rsplit('/', 1)[-1] != current_topics[0].rsplit('/', 1)[-1]:
            notes.append(f'topic {current_topics[0]!r} not in the bag: using {c_name}')
        for name, expected in ((f_name, FORCE_TYPE), (c_name, FLOAT_TYPE)):
            if types[name] != expected:
                raise BagError(f'topic {name} has type {types[name]}, expected {expected}')
        for name in (f_name, c_name):
            if counts[name] == 0:
                raise BagError(f'bag {path} has no messages on {name} '
                               f'(metadata lists 0); {_listing(topics)}')
        wanted = {f_name: FORCE_TYPE, c_name: FLOAT_TYPE}
        try:
            data = _read_topics(reader, wanted)
        except _READ_ERRORS as exc:
            raise BagError(f'cannot read bag {path} (truncated or corrupt?): '
                           f'{type(exc).__name__}: {exc}') from None
    finally:
        reader.close()
    short = {n: (counts[n], len(data[n].value)) for n in wanted
             if len(data[n].value) != counts[n]}
    if short and p.is_dir():
        detail = ', '.join(f'{n}: read {got} of {exp}' for n, (exp, got) in short.items())
        notes.append(f'metadata.yaml and the storage disagree ({detail}): '
                     f'read the storage files directly')
        data = _read_direct(p, wanted, path)
        short = {n: (counts[n], len(data[n].value)) for n in wanted
                 if len(data[n].value) != counts[n]}
    if short:
        detail = ', '.join(f'{n}: read {got} of {exp} messages' for n, (exp, got)
                           in short.items())
        raise BagError(f'bag {path}: message counts do not match the bag\'s own counts '
                       f'({detail}); refusing to fit on missing data')
    return BagSeries(str(p), storage, data[f_name], data[c_name], topics, notes)


def _read_direct(p: Path, wanted: Dict[str, str], path: str) -> Dict[str, TopicData]:
    merged: Dict[str, List[TopicData]] = {t: [] for t in wanted}
    for f in _storage_files(p):
        reader = _open(f)
        try:
            part = _read_topics(reader, wanted)
        except _READ_ERRORS as exc:
            raise BagError(f'cannot read {f} (truncated or corrupt?): '
                           f'{type(exc).__name__}: {exc}') from None
        finally:
            reader.close()
        for t in wanted:
            merged[t].append(part[t])
    out = {}
    for t, ty in wanted.items():
        items = merged[t]
        out[t] = TopicData(
            t, ty, np.concatenate([d.log_ns for d in items]),
            np.concatenate([d.value for d in items]),
            np.concatenate([d.stamp_ns for d in items]) if ty == FORCE_TYPE else None)
    return out


def open_bag(path: str) -> Reader:
    """Open a bag folder or storage file with rosbags (the caller closes it); raise BagError."""
    p = Path(path)
    if not p.exists():
        raise BagError(f'bag not found: {path}')
    return _open(p)
