"""
The bag ``excite`` records: force, current and current_command, on ``BagWriter``.

``ExperimentBag`` creates a new rosbag2 bag (mcap or sqlite3; an existing
path is never overwritten), takes the serialized messages as they arrive
and files each at its log time through the crash-safe ``rosbag_writer``
(complete chunks on disk as the recording goes: a killed recorder keeps
what it recorded), and closes the bag.  Two time bases:

* ``stamps=True`` (excite's event mode): a force sample is logged at its
  acquisition stamp, and the current and command that answer it 1 us
  apart just after that stamp, so that a reader pairs them with the
  sample whatever order the messages arrived in (on simulated time the
  clock of the next sample can arrive before the current of this one);
* ``stamps=False``: every message at its time of arrival (``now_ns``), as
  ``ros2 bag record`` would.

Pure: ``rosbag_writer`` and the CDR layouts of ``bag_io`` only, no rclpy.
"""
import shutil
from typing import Dict, Optional

from sma_control.ident.bag_io import decode_force, encode_float64, FLOAT_TYPE, FORCE_TYPE
from sma_control.ident.rosbag_writer import BagWriter, BagWriterError, ChunkPolicy, STORAGE_NAMES
from sma_control.output_files import check_new_folder, OutputError

#: the storages excite offers
STORAGES = STORAGE_NAMES
#: log-time step between the messages filed after one force stamp [ns]
ANSWER_STEP_NS = 1000

__all__ = ['ANSWER_STEP_NS', 'BagWriteError', 'ExperimentBag', 'STORAGES']


class BagWriteError(RuntimeError):
    """The bag cannot be created; the message names the path and why."""


class ExperimentBag:
    """One new bag with the topics force, current and current_command (names as given)."""

    def __init__(self, path: str, storage: str, force_topic: str, current_topic: str,
                 command_topic: str, stamps: bool, policy: ChunkPolicy = ChunkPolicy()) -> None:
        """Create the bag at ``path``; BagWriteError says why it cannot be."""
        if storage not in STORAGES:
            raise BagWriteError(f"storage must be one of {', '.join(STORAGES)}, got "
                                f'{storage!r}')
        try:
            check_new_folder(path)
        except OutputError as exc:
            raise BagWriteError(str(exc)) from None
        try:
            writer = BagWriter(path, storage, policy)
        except BagWriterError as exc:
            raise BagWriteError(str(exc)) from exc
        self.path = path
        self._writer = writer
        self._stamps = stamps
        self._last_stamp_ns: Optional[int] = None
        self._offset_ns = 0
        self._force = writer.add_connection(force_topic, FORCE_TYPE)
        self._current = writer.add_connection(current_topic, FLOAT_TYPE)
        self._command = writer.add_connection(command_topic, FLOAT_TYPE)

    @property
    def is_open(self) -> bool:
        """Tell whether messages can still be written."""
        return self._writer.is_open

    @property
    def writer(self) -> BagWriter:
        """Return the crash-safe writer underneath (its chunk statistics)."""
        return self._writer

    def tick(self) -> None:
        """Put a chunk whose oldest message waits too long on disk; call it often."""
        self._writer.tick()

    def write_force(self, raw: bytes, now_ns: int) -> int:
        """File one serialized WrenchStamped; return its stamp [ns]."""
        stamp, _ = decode_force(raw)
        if self._stamps:
            self._last_stamp_ns = stamp
            self._offset_ns = 0
            self._writer.write(self._force, stamp, raw)
        else:
            self._writer.write(self._force, now_ns, raw)
        return stamp

    def write_current(self, raw: bytes, now_ns: int) -> None:
        """File one serialized Float64 of the current applied [A]."""
        self._writer.write(self._current, self._answer_time(now_ns), raw)

    def write_command(self, current: float, now_ns: int) -> None:
        """File one command [A] sent on current_command."""
        self._writer.write(self._command, self._answer_time(now_ns), encode_float64(current))

    def _answer_time(self, now_ns: int) -> int:
        """Stamps: just after the newest force stamp (arrival time before any); else now."""
        if self._stamps and self._last_stamp_ns is not None:
            self._offset_ns += ANSWER_STEP_NS
            return self._last_stamp_ns + self._offset_ns
        return now_ns

    def set_custom_data(self, data: Dict[str, str]) -> None:
        """Store ``data`` in metadata.yaml's custom_data (written when the bag closes)."""
        self._writer.set_custom_data(data)

    def close(self) -> None:
        """Close the bag (readable afterwards); safe to call more than once."""
        self._writer.close()

    def discard(self) -> None:
        """Close the bag and remove its folder: nothing worth keeping was recorded."""
        self.close()
        shutil.rmtree(self.path, ignore_errors=True)
