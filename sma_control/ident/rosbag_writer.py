"""
A crash-safe rosbag2 writer: any topics, any types, the samples on disk as they come.

rosbags' ``Writer`` keeps up to 1 MiB of messages in memory and writes the
MCAP summary and ``metadata.yaml`` only at close, so a recorder killed by
SIGKILL, an OOM kill or a power cut leaves nothing readable.  ``BagWriter``
instead closes a complete MCAP chunk (or commits an sqlite3 transaction) as
soon as ``ChunkPolicy`` says so: after ``max_messages`` messages, or when the
oldest message waiting is ``max_age_s`` old (``tick`` checks that between
messages), or after ``max_bytes``.  Each chunk goes to the operating system at
once (a killed process loses nothing written) and is fsync'd at least every
``fsync_interval_s`` (a power cut loses at most that much more).

``metadata.yaml`` is written at ``close`` only, as rosbag2 does: written
earlier it would declare counts the storage no longer matches.  A folder
without it is the sign that the recorder died; ``bag_recovery`` reads such a
bag up to its last complete chunk and ``reindex`` makes it whole again.

Connections are named (topic, type, serialization format and per-connection
offered QoS profiles, as rosbag2 stores them), so ``excite``'s
``ExperimentBag`` and any other recorder are thin users of this class.
Pure: ``mcap`` (MCAP), stdlib ``sqlite3``, rosbags' typestore for message
definitions; no rclpy.
"""
from dataclasses import dataclass
import os
from pathlib import Path
import sqlite3
import time
from typing import Callable, Dict, IO, List, Optional, Sequence

from mcap.writer import CompressionType, Writer as McapWriter
from rosbags.typesys import get_typestore, Stores
import yaml

#: storage names rosbag2 uses
STORAGE_NAMES = ('mcap', 'sqlite3')
#: rosbag2 metadata.yaml version written
METADATA_VERSION = 9
#: the channel-metadata key rosbag2 stores QoS profiles under (MCAP)
QOS_KEY = 'offered_qos_profiles'
#: name of the MCAP metadata record that carries custom_data as the recording goes
CUSTOM_DATA_RECORD = 'sma_control.custom_data'

__all__ = ['BagWriter', 'BagWriterError', 'ChunkPolicy', 'Connection', 'CUSTOM_DATA_RECORD',
           'METADATA_VERSION', 'metadata_text', 'QOS_KEY', 'STORAGE_NAMES', 'TopicCount']


_TYPESTORE = []


def typestore():
    """Return the (cached) ROS 2 Jazzy typestore the message definitions come from."""
    if not _TYPESTORE:
        _TYPESTORE.append(get_typestore(Stores.ROS2_JAZZY))
    return _TYPESTORE[0]


class BagWriterError(RuntimeError):
    """The bag cannot be created or written; the message names the path and why."""


@dataclass(frozen=True)
class ChunkPolicy:
    """When pending messages become a chunk on disk, and when the disk is synced."""

    max_messages: int = 300          # messages waiting at most
    max_age_s: float = 0.5           # wall seconds the oldest waiting message waits at most
    max_bytes: int = 512 * 1024      # bytes waiting at most
    fsync_interval_s: float = 1.0    # wall seconds between fsyncs at most (0: every chunk)

    def __post_init__(self) -> None:
        """Refuse a policy that would never write."""
        if self.max_messages < 1 or self.max_age_s <= 0 or self.max_bytes < 1 \
                or self.fsync_interval_s < 0:
            raise ValueError(f'invalid chunk policy {self}')


@dataclass(frozen=True)
class Connection:
    """One recorded topic: rosbag2's topic metadata."""

    id: int
    topic: str
    msgtype: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: Sequence[dict] = ()     # rosbag2 v9 QoS dicts
    type_description_hash: str = ''


@dataclass(frozen=True)
class TopicCount:
    """A connection and how many messages it has, for metadata.yaml."""

    connection: Connection
    count: int


def metadata_text(storage: str, files: List[str], topics: List[TopicCount],
                  start_ns: Optional[int], end_ns: Optional[int],
                  custom_data: Dict[str, str]) -> str:
    """Return rosbag2's metadata.yaml (version 9) for one storage file set."""
    total = sum(t.count for t in topics)
    start = start_ns if total and start_ns is not None else 0
    duration = max(0, end_ns - start_ns) if total and start_ns is not None else 0
    info = {
        'version': METADATA_VERSION,
        'storage_identifier': storage,
        'relative_file_paths': list(files),
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': total,
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.connection.topic,
                'type': t.connection.msgtype,
                'serialization_format': t.connection.serialization_format,
                'offered_qos_profiles': [dict(q) for q in t.connection.offered_qos_profiles],
                'type_description_hash': t.connection.type_description_hash},
             'message_count': t.count} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': f, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': total}
                  for f in files],
        'custom_data': dict(custom_data) or None,
        'ros_distro': 'jazzy',
    }
    return yaml.safe_dump({'rosbag2_bagfile_information': info}, default_flow_style=False,
                          sort_keys=False)


def write_metadata(folder: Path, text: str) -> None:
    """Write ``folder/metadata.yaml`` atomically (a temporary file, fsync'd, renamed)."""
    tmp = folder / 'metadata.yaml.tmp'
    with open(tmp, 'w', encoding='utf8') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, folder / 'metadata.yaml')


class _McapStorage:
    """MCAP through the ``mcap`` library: a chunk per ``close_chunk``, no compression."""

    suffix = '.mcap'

    def __init__(self, path: Path) -> None:
        self.file: IO[bytes] = open(path, 'xb')
        self.mcap = McapWriter(self.file, chunk_size=1 << 30,
                               compression=CompressionType.NONE)
        self.mcap.start(profile='ros2', library='sma_control')
        self.schemas: Dict[str, int] = {}

    def add(self, conn: Connection, msgdef: str) -> int:
        schema = self.schemas.get(conn.msgtype)
        if schema is None:
            schema = self.mcap.register_schema(conn.msgtype, 'ros2msg', msgdef.encode())
            self.schemas[conn.msgtype] = schema
        return self.mcap.register_channel(conn.topic, conn.serialization_format, schema, {
            QOS_KEY: yaml.safe_dump([dict(q) for q in conn.offered_qos_profiles],
                                    default_flow_style=False).strip(),
            'topic_type_hash': conn.type_description_hash})

    def write(self, channel: int, log_ns: int, raw: bytes) -> None:
        self.mcap.add_message(channel, log_ns, raw, log_ns)

    def close_chunk(self) -> None:
        self.mcap.flush()          # the chunk and its message indexes, then the stream

    def custom_data(self, data: Dict[str, str]) -> None:
        self.mcap.add_metadata(CUSTOM_DATA_RECORD, dict(data))
        self.file.flush()

    def fsync(self) -> None:
        os.fsync(self.file.fileno())

    def close(self) -> None:
        self.mcap.finish()
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()


class _Sqlite3Storage:
    """rosbag2's sqlite3 layout (schema version 4); a transaction per chunk."""

    suffix = '.db3'
    _TABLES = """
    CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
    CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
                          metadata TEXT NOT NULL);
    CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                        serialization_format TEXT NOT NULL,
                        offered_qos_profiles TEXT NOT NULL,
                        type_description_hash TEXT NOT NULL);
    CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
                                     encoding TEXT NOT NULL,
                                     encoded_message_definition TEXT NOT NULL,
                                     type_description_hash TEXT NOT NULL);
    CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                          timestamp INTEGER NOT NULL, data BLOB NOT NULL);
    CREATE INDEX timestamp_idx ON messages (timestamp ASC);
    INSERT INTO schema(schema_version, ros_distro) VALUES (4, 'jazzy');
    """

    def __init__(self, path: Path) -> None:
        if path.exists():
            raise FileExistsError(f'{path} exists')
        self.db = sqlite3.connect(str(path), isolation_level=None)
        self.db.execute('PRAGMA synchronous=OFF')     # BagWriter syncs on its own cadence
        self.db.executescript(self._TABLES)
        self.path = path
        self.types: set = set()
        self.rows: List[tuple] = []

    def add(self, conn: Connection, msgdef: str) -> int:
        if conn.msgtype not in self.types:
            self.types.add(conn.msgtype)
            self.db.execute('INSERT INTO message_definitions (topic_type, encoding, '
                            'encoded_message_definition, type_description_hash) '
                            'VALUES (?, ?, ?, ?)',
                            (conn.msgtype, 'ros2msg', msgdef, conn.type_description_hash))
        self.db.execute('INSERT INTO topics VALUES (?, ?, ?, ?, ?, ?)', (
            conn.id, conn.topic, conn.msgtype, conn.serialization_format,
            yaml.safe_dump([dict(q) for q in conn.offered_qos_profiles],
                           default_flow_style=False).strip(),
            conn.type_description_hash))
        return conn.id

    def write(self, channel: int, log_ns: int, raw: bytes) -> None:
        self.rows.append((channel, log_ns, raw))

    def close_chunk(self) -> None:
        if self.rows:
            rows, self.rows = self.rows, []
            self.db.execute('BEGIN')
            self.db.executemany('INSERT INTO messages (topic_id, timestamp, data) '
                                'VALUES (?, ?, ?)', rows)
            self.db.execute('COMMIT')

    def custom_data(self, data: Dict[str, str]) -> None:
        pass        # the metadata table holds the whole metadata, written at close

    def fsync(self) -> None:
        fd = os.open(self.path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def close(self, metadata: str = '') -> None:
        self.close_chunk()
        if metadata:
            self.db.execute('INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)',
                            (METADATA_VERSION, metadata))
        self.db.close()
        self.fsync()


class BagWriter:
    """One new rosbag2 bag folder; messages reach the disk in chunks as they are written."""

    def __init__(self, path: str, storage: str = 'mcap', policy: ChunkPolicy = ChunkPolicy(),
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Create the folder and its storage file; BagWriterError says why it cannot be."""
        if storage not in STORAGE_NAMES:
            raise BagWriterError(f"storage must be one of {', '.join(STORAGE_NAMES)}, got "
                                 f'{storage!r}')
        folder = Path(path)
        try:
            folder.mkdir(exist_ok=False)
        except OSError as exc:
            raise BagWriterError(f'cannot create bag {path}: {exc}') from None
        self.path = folder
        self.storage_name = storage
        self.file_name = folder.name + ('.mcap' if storage == 'mcap' else '.db3')
        try:
            self._storage = (_McapStorage if storage == 'mcap' else _Sqlite3Storage)(
                folder / self.file_name)
        except (OSError, sqlite3.Error) as exc:
            raise BagWriterError(f'cannot create bag {path}: {exc}') from exc
        self.policy = policy
        self._clock = clock
        self._connections: List[Connection] = []
        self._channels: List[int] = []
        self._counts: List[int] = []
        self._custom: Dict[str, str] = {}
        self._start_ns: Optional[int] = None
        self._end_ns: Optional[int] = None
        self._pending = 0
        self._pending_bytes = 0
        self._pending_since = 0.0
        self._last_sync = clock()
        self._open = True
        #: the most messages and the longest wall time [s] ever waiting before a chunk closed
        self.max_pending_messages = 0
        self.max_pending_s = 0.0
        self.chunks = 0

    @property
    def is_open(self) -> bool:
        """Tell whether messages can still be written."""
        return self._open

    @property
    def connections(self) -> List[Connection]:
        """Return the connections added so far, in order (their ids are 1, 2, ...)."""
        return list(self._connections)

    def add_connection(self, topic: str, msgtype: str, *,
                       offered_qos_profiles: Sequence[dict] = (),
                       serialization_format: str = 'cdr') -> Connection:
        """Add a topic of a type the Jazzy typestore knows; return its connection."""
        if any(c.topic == topic and c.msgtype == msgtype for c in self._connections):
            raise BagWriterError(f'connection {topic} ({msgtype}) added twice')
        ts = typestore()
        try:
            msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
            rihs = ts.hash_rihs01(msgtype)
        except Exception as exc:  # noqa: BLE001  (rosbags raises several kinds for unknown types)
            raise BagWriterError(f'unknown message type {msgtype!r}: {exc}') from None
        conn = Connection(len(self._connections) + 1, topic, msgtype, serialization_format,
                          tuple(offered_qos_profiles), rihs)
        self._channels.append(self._storage.add(conn, msgdef))
        self._connections.append(conn)
        self._counts.append(0)
        return conn

    def write(self, conn: Connection, log_ns: int, raw: bytes) -> None:
        """File one serialized message at ``log_ns``; a full chunk goes to disk at once."""
        if not self._open:
            raise BagWriterError(f'bag {self.path} is closed')
        i = conn.id - 1
        self._storage.write(self._channels[i], log_ns, raw)
        self._counts[i] += 1
        self._start_ns = log_ns if self._start_ns is None else min(self._start_ns, log_ns)
        self._end_ns = log_ns if self._end_ns is None else max(self._end_ns, log_ns)
        now = self._clock()
        if self._pending == 0:
            self._pending_since = now
        self._pending += 1
        self._pending_bytes += len(raw)
        p = self.policy
        if (self._pending >= p.max_messages or self._pending_bytes >= p.max_bytes
                or now - self._pending_since >= p.max_age_s):
            self._close_chunk(now)

    def tick(self) -> None:
        """Close the waiting chunk if its oldest message is ``max_age_s`` old; call it often."""
        if self._open and self._pending:
            now = self._clock()
            if now - self._pending_since >= self.policy.max_age_s:
                self._close_chunk(now)

    def flush(self) -> None:
        """Write what waits as a chunk and fsync now."""
        if self._open:
            now = self._clock()
            if self._pending:
                self._close_chunk(now)
            self._storage.fsync()
            self._last_sync = now

    def _close_chunk(self, now: float) -> None:
        self.max_pending_messages = max(self.max_pending_messages, self._pending)
        self.max_pending_s = max(self.max_pending_s, now - self._pending_since)
        self._storage.close_chunk()
        self.chunks += 1
        self._pending = 0
        self._pending_bytes = 0
        if now - self._last_sync >= self.policy.fsync_interval_s:
            self._storage.fsync()
            self._last_sync = now

    @property
    def pending(self) -> int:
        """Return how many messages are written but not yet on disk."""
        return self._pending

    def set_custom_data(self, data: Dict[str, str]) -> None:
        """Store ``data`` in metadata.yaml's custom_data (and in the MCAP file at once)."""
        if self._open:
            self._custom.update({str(k): str(v) for k, v in data.items()})
            self._storage.custom_data(self._custom)

    def close(self) -> None:
        """Write the last chunk, the summary and metadata.yaml; safe to call more than once."""
        if not self._open:
            return
        self._open = False
        text = metadata_text(self.storage_name, [self.file_name],
                             [TopicCount(c, n) for c, n in zip(self._connections, self._counts)],
                             self._start_ns, self._end_ns, self._custom)
        if self._pending:
            self.max_pending_messages = max(self.max_pending_messages, self._pending)
            self.max_pending_s = max(self.max_pending_s, self._clock() - self._pending_since)
        if isinstance(self._storage, _Sqlite3Storage):
            self._storage.close(text)
        else:
            self._storage.close()
        write_metadata(self.path, text)
