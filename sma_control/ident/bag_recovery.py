"""
Bags whose recorder died: read them up to the last complete chunk, and make them whole.

A recorder killed by SIGKILL, an OOM kill or a power cut leaves a bag folder
without ``metadata.yaml`` and, for MCAP, a file without its summary and
footer, perhaps ending inside a chunk.  ``scan_mcap`` walks the file's
records from the start and keeps every complete one (a chunk counts when its
bytes are all there and its CRC matches); ``whole_mcap`` writes those bytes
again followed by a data-end record and a footer without summary, which
rosbags, the ``mcap`` library and ``ros2 bag`` read by scanning.

``reindex`` does for such a folder what ``ros2 bag reindex`` does: it writes
``metadata.yaml`` from what the storage files hold, never touching a recorded
file.  An MCAP file without footer gets a whole copy beside it
(``<name>.reindexed.mcap``), which the new ``metadata.yaml`` lists: no reader
of MCAP here opens a file without footer.  An sqlite3 file is readable as it is
(``BagWriter`` commits every chunk) and is listed itself.

Pure: struct, zlib, the ``mcap`` layout (its spec, records by opcode); no rclpy.
"""
from dataclasses import dataclass, field
import mmap
import os
from pathlib import Path
import struct
import zlib
from typing import Dict, List, Optional, Tuple

import yaml

from sma_control.ident.rosbag_writer import (Connection, CUSTOM_DATA_RECORD, metadata_text,
                                             QOS_KEY, TopicCount, write_metadata)

MAGIC = b'\x89MCAP0\r\n'
REINDEXED = '.reindexed.mcap'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_METADATA, _OP_DATA_END = 0x0C, 0x0F
_CUT_SUMMARY = 'the summary or footer is cut off'

__all__ = ['McapScan', 'RecoveryError', 'REINDEXED', 'reindex', 'ReindexResult', 'scan_mcap',
           'whole_mcap']


class RecoveryError(RuntimeError):
    """Nothing readable, or the folder cannot be reindexed; the message says why."""


@dataclass
class McapScan:
    """What the complete records of one MCAP file hold."""

    path: Path
    size: int                      # bytes in the file
    valid_end: int                 # end of the last complete record [byte offset]
    complete: bool                 # the file has its data end, summary and footer
    stop: str                      # why the scan stopped before the end ('' if it did not)
    schemas: Dict[int, Tuple[str, str, bytes]] = field(default_factory=dict)
    channels: Dict[int, Tuple[int, str, str, Dict[str, str]]] = field(default_factory=dict)
    counts: Dict[int, int] = field(default_factory=dict)
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None
    chunks: int = 0
    custom_data: Dict[str, str] = field(default_factory=dict)

    @property
    def messages(self) -> int:
        """Messages in complete records."""
        return sum(self.counts.values())

    def topic_counts(self) -> List[TopicCount]:
        """Each channel as rosbag2 topic metadata, with its count."""
        out = []
        for cid in sorted(self.channels):
            schema_id, topic, encoding, meta = self.channels[cid]
            msgtype = self.schemas.get(schema_id, ('', '', b''))[0]
            try:
                qos = yaml.safe_load(meta.get(QOS_KEY, '')) or []
            except yaml.YAMLError:
                qos = []
            conn = Connection(cid, topic, msgtype, encoding or 'cdr',
                              tuple(q for q in qos if isinstance(q, dict)),
                              meta.get('topic_type_hash', ''))
            out.append(TopicCount(conn, self.counts.get(cid, 0)))
        return out


_NAMES = {1: 'header', 2: 'footer', 3: 'schema', 4: 'channel', 5: 'message', 6: 'chunk',
          7: 'message index', 8: 'chunk index', 0x0C: 'metadata', 0x0F: 'data end'}


def _name(op: int) -> str:
    return _NAMES.get(op, f'opcode {op:#x}')


def _string(buf, pos: int) -> Tuple[str, int]:
    (n,) = struct.unpack_from('<I', buf, pos)
    return bytes(buf[pos + 4:pos + 4 + n]).decode('utf8'), pos + 4 + n


def _map(buf, pos: int) -> Dict[str, str]:
    (n,) = struct.unpack_from('<I', buf, pos)
    end, pos, out = pos + 4 + n, pos + 4, {}
    while pos < end:
        key, pos = _string(buf, pos)
        out[key], pos = _string(buf, pos)
    return out


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    if kind == '':
        return data
    if kind == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if kind == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f'unknown chunk compression {kind!r}')


def _records(scan: McapScan, buf, start: int, end: int, top: bool) -> None:
    """Read the records in buf[start:end]; top level stops at the first incomplete one."""
    pos = start
    while pos < end:
        if pos + 9 > end:
            raise _Stop(f'a record header is cut off at byte {pos}')
        op = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        body, nxt = pos + 9, pos + 9 + length
        if nxt > end:
            raise _Stop(f'{_name(op)} record at byte {pos} is cut off')
        try:
            if op == _OP_SCHEMA:
                (sid,) = struct.unpack_from('<H', buf, body)
                name, p = _string(buf, body + 2)
                encoding, p = _string(buf, p)
                (n,) = struct.unpack_from('<I', buf, p)
                scan.schemas[sid] = (name, encoding, bytes(buf[p + 4:p + 4 + n]))
            elif op == _OP_CHANNEL:
                cid, sid = struct.unpack_from('<HH', buf, body)
                topic, p = _string(buf, body + 4)
                encoding, p = _string(buf, p)
                scan.channels[cid] = (sid, topic, encoding, _map(buf, p))
                scan.counts.setdefault(cid, 0)
            elif op == _OP_MESSAGE:
                cid, _, log = struct.unpack_from('<HIQ', buf, body)
                scan.counts[cid] = scan.counts.get(cid, 0) + 1
                scan.start_ns = log if scan.start_ns is None else min(scan.start_ns, log)
                scan.end_ns = log if scan.end_ns is None else max(scan.end_ns, log)
            elif op == _OP_CHUNK and top:
                _, _, usize, crc = struct.unpack_from('<QQQI', buf, body)
                kind, p = _string(buf, body + 28)
                (n,) = struct.unpack_from('<Q', buf, p)
                if p + 8 + n > nxt:
                    raise ValueError('chunk data longer than its record')
                data = _decompress(kind, bytes(buf[p + 8:p + 8 + n]), usize)
                if len(data) != usize or (crc and zlib.crc32(data) != crc):
                    raise ValueError('chunk CRC or size does not match')
                inner = McapScan(scan.path, 0, 0, False, '', dict(scan.schemas),
                                 dict(scan.channels))
                _records(inner, data, 0, len(data), top=False)
                scan.schemas, scan.channels = inner.schemas, inner.channels
                for cid, k in inner.counts.items():
                    scan.counts[cid] = scan.counts.get(cid, 0) + k
                for t in (inner.start_ns, inner.end_ns):
                    if t is not None:
                        scan.start_ns = t if scan.start_ns is None else min(scan.start_ns, t)
                        scan.end_ns = t if scan.end_ns is None else max(scan.end_ns, t)
                scan.chunks += 1
            elif op == _OP_METADATA and top:
                name, p = _string(buf, body)
                if name == CUSTOM_DATA_RECORD:
                    scan.custom_data = _map(buf, p)
        except _Stop:
            raise
        except Exception as exc:  # noqa: BLE001  (any malformed field: the record is not usable)
            raise _Stop(f'{_name(op)} record at byte {pos} is damaged: {exc}') from None
        pos = nxt
        if top:
            scan.valid_end = pos
            if op == _OP_DATA_END:
                raise _Stop('')


class _Stop(Exception):
    """The scan ends here: the reason ('' at the data end)."""


def scan_mcap(path: Path) -> McapScan:
    """Scan ``path`` record by record; RecoveryError if it is no MCAP file at all."""
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        raise RecoveryError(f'{path} is empty (0 bytes): nothing was written to it')
    with open(path, 'rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        if size < len(MAGIC) or buf[:len(MAGIC)] != MAGIC:
            raise RecoveryError(f'{path} is not an MCAP file (no MCAP magic at its start)')
        scan = McapScan(path, size, len(MAGIC), False, '')
        try:
            _records(scan, buf, len(MAGIC), size, top=True)
            scan.stop = 'the file ends without data end record'
        except _Stop as stop:
            scan.stop = str(stop)
        if not scan.stop:     # data end reached: complete if a footer and magic follow
            tail = buf[size - 37:size] if size >= scan.valid_end + 37 else b''
            scan.complete = len(tail) == 37 and tail[0] == _OP_FOOTER and tail[-8:] == MAGIC
            if not scan.complete:
                scan.stop = _CUT_SUMMARY
    return scan


def whole_mcap(scan: McapScan, dst: Path) -> None:
    """Write the scan's complete records to ``dst``, then a data end and a footer."""
    with open(scan.path, 'rb') as src, open(dst, 'xb') as out:
        left = scan.valid_end
        while left:
            block = src.read(min(left, 1 << 22))
            if not block:
                raise RecoveryError(f'{scan.path} changed while it was copied')
            out.write(block)
            left -= len(block)
        if scan.stop != _CUT_SUMMARY:     # else the data end record is among the bytes copied
            out.write(bytes([_OP_DATA_END]) + struct.pack('<QI', 4, 0))
        out.write(bytes([_OP_FOOTER]) + struct.pack('<QQQI', 20, 0, 0, 0) + MAGIC)
        out.flush()
        os.fsync(out.fileno())


@dataclass
class ReindexResult:
    """What ``reindex`` wrote and found."""

    folder: Path
    files: List[str]               # storage files metadata.yaml now lists
    written: List[str]             # files reindex created
    messages: int
    duration_s: float
    notes: List[str]


def _sqlite_topics(path: Path) -> Tuple[List[TopicCount], Optional[int], Optional[int]]:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.metadata import dump_qos_v9
    try:
        with Reader(path) as reader:
            topics = [TopicCount(Connection(c.id, c.topic, c.msgtype,
                                            c.ext.serialization_format,
                                            tuple(dump_qos_v9(c.ext.offered_qos_profiles)),
                                            c.digest or ''), c.msgcount)
                      for c in reader.connections]
            total = sum(t.count for t in topics)
            start = reader.start_time if total else None
            end = reader.end_time - 1 if total else None
    except Exception as exc:  # noqa: BLE001  (apsw and rosbags raise many kinds)
        raise RecoveryError(f'cannot read {path}: {type(exc).__name__}: {exc}') from None
    return topics, start, end


def storage_files(folder: Path) -> List[Path]:
    """Return the recorded storage files of a bag folder (not reindex's own copies)."""
    return sorted(p for p in folder.iterdir() if p.suffix in ('.mcap', '.db3')
                  and not p.name.endswith(REINDEXED))


def reindex(folder: str) -> ReindexResult:
    """Write ``folder/metadata.yaml`` from its storage files; RecoveryError says why not."""
    root = Path(folder)
    if not root.is_dir():
        raise RecoveryError(f'{folder} is not a bag folder (reindex takes the folder that '
                            f'holds the .mcap or .db3 file)')
    sources = storage_files(root)
    if not sources:
        raise RecoveryError(f'{folder} holds no .mcap or .db3 file')
    if len({p.suffix for p in sources}) > 1:
        raise RecoveryError(f'{folder} mixes mcap and sqlite3 files: {[p.name for p in sources]}')
    meta, old = root / 'metadata.yaml', root / 'metadata.yaml.orig'
    if meta.exists() and old.exists():
        raise RecoveryError(f'{folder} holds metadata.yaml and metadata.yaml.orig: move one '
                            f'away first (reindex keeps the old metadata.yaml as .orig)')
    topics: Dict[Tuple[str, str], TopicCount] = {}
    files, written, notes, custom = [], [], [], {}
    start = end = None
    for src in sources:
        if src.suffix == '.db3':
            tc, s, e = _sqlite_topics(src)
            files.append(src.name)
        else:
            scan = scan_mcap(src)
            tc, s, e, custom = scan.topic_counts(), scan.start_ns, scan.end_ns, \
                {**custom, **scan.custom_data}
            if scan.complete:
                files.append(src.name)
            else:
                if scan.messages == 0:
                    raise RecoveryError(f'{src} holds no complete chunk ({scan.stop}): '
                                        f'nothing to reindex')
                dst = src.with_name(src.stem + REINDEXED)
                tmp = dst.with_name(dst.name + '.tmp')
                tmp.unlink(missing_ok=True)
                whole_mcap(scan, tmp)
                os.replace(tmp, dst)
                files.append(dst.name)
                written.append(dst.name)
                notes.append(f'{src.name} has no footer ({scan.stop}): its {scan.messages} '
                             f'messages in complete records are copied to {dst.name}, '
                             f'which metadata.yaml lists; {src.name} is unchanged')
        for t in tc:
            key = (t.connection.topic, t.connection.msgtype)
            prev = topics.get(key)
            topics[key] = t if prev is None else TopicCount(prev.connection,
                                                            prev.count + t.count)
        if s is not None:
            start = s if start is None else min(start, s)
            end = e if end is None else max(end, e)
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text()) or {}
            custom = {**(info.get('rosbag2_bagfile_information', {}).get('custom_data') or {}),
                      **custom}
        except (yaml.YAMLError, AttributeError):
            pass
        os.replace(meta, old)
        notes.append('the old metadata.yaml is kept as metadata.yaml.orig')
    conns = [TopicCount(Connection(i + 1, t.connection.topic, t.connection.msgtype,
                                   t.connection.serialization_format,
                                   t.connection.offered_qos_profiles,
                                   t.connection.type_description_hash), t.count)
             for i, t in enumerate(topics.values())]
    storage = 'sqlite3' if sources[0].suffix == '.db3' else 'mcap'
    write_metadata(root, metadata_text(storage, files, conns, start, end, custom))
    total = sum(t.count for t in conns)
    dur = (end - start) / 1e9 if total and start is not None else 0.0
    return ReindexResult(root, files, written + ['metadata.yaml'], total, dur, notes)
