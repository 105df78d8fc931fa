"""
A closed-loop run of the in-process engine as a rosbag2 bag, as the nodes would publish it.

The engine (:mod:`sma_loop.engine`) runs the controller's core around the
simulated wire without DDS, so there are no messages to record; ``RunBag``
writes the ones the nodes would have published, on simulated time, with
the package's crash-safe writer: ``force`` (WrenchStamped, stamped at the
sample), ``current_command`` and ``current`` (the answer, 1 and 2 us after
the sample, as ``excite`` files answers), ``controller/state`` (the
controller's row, its field names in ``layout.dim[0].label``) and
``reference`` when the reference node publishes.  There is no
``/diagnostics``: no node runs.  The same bag is an identification bag
(``identify`` reads ``force`` and ``current``) and opens in Foxglove,
PlotJuggler and ``ros2 bag play``.

Messages are encoded from templates serialized once by rosbags (only the
numbers change per sample), so a run costs microseconds per sample more.
"""
import struct
from typing import Optional, Sequence

import numpy as np

from sma_control.core.supervisor import STATE_FIELDS, STATE_LABEL
from sma_control.ident.bag_io import encode_float64, FLOAT_TYPE, FORCE_TYPE, typestore
from sma_control.ident.rosbag_writer import BagWriter

STATE_TYPE = 'std_msgs/msg/Float64MultiArray'
#: log-time offsets of a sample's answers after its stamp [ns]
COMMAND_AFTER_NS = 1000
CURRENT_AFTER_NS = 2000
STATE_AFTER_NS = 3000
#: the frame the rig nodes stamp force with (their frame_id default)
FRAME_ID = 'sma_wire'


class WrenchEncoder:
    """Serialize a WrenchStamped with only stamp and force.z changing."""

    def __init__(self, frame_id: str = FRAME_ID) -> None:
        ts = typestore()
        t = ts.types
        zero = t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
        stamp = t['builtin_interfaces/msg/Time'](sec=0, nanosec=0)
        msg = t[FORCE_TYPE](header=t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id),
                            wrench=t['geometry_msgs/msg/Wrench'](force=zero, torque=zero))
        self._template = bytes(ts.serialize_cdr(msg, FORCE_TYPE))
        # force.z: the third of the six doubles that end the message
        self._fz = len(self._template) - 6 * 8 + 2 * 8

    def encode(self, stamp_ns: int, force_z: float) -> bytes:
        """Return the serialized message of one sample."""
        raw = bytearray(self._template)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        struct.pack_into('<iI', raw, 4, sec, nsec)
        struct.pack_into('<d', raw, self._fz, float(force_z))
        return bytes(raw)


class StateEncoder:
    """Serialize the controller's ``~/state`` row (``STATE_FIELDS``, labelled)."""

    def __init__(self) -> None:
        ts = typestore()
        t = ts.types
        n = len(STATE_FIELDS)
        dim = t['std_msgs/msg/MultiArrayDimension'](label=STATE_LABEL, size=n, stride=n)
        layout = t['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
        msg = t[STATE_TYPE](layout=layout, data=np.zeros(n))
        raw = bytes(ts.serialize_cdr(msg, STATE_TYPE))
        self._prefix = raw[:len(raw) - 8 * n]
        self._format = f'<{n}d'

    def encode(self, row: Sequence[float]) -> bytes:
        """Return the serialized message of one state row."""
        return self._prefix + struct.pack(self._format, *row)


class RunBag:
    """One run's bag: create it, give it every sample and reference, close it."""

    def __init__(self, path: str, storage: str = 'mcap') -> None:
        """Create the bag at ``path`` (never over anything: BagWriterError)."""
        self._bag = BagWriter(path, storage)
        add = self._bag.add_connection
        self._force = add('/force', FORCE_TYPE)
        self._command = add('/current_command', FLOAT_TYPE)
        self._current = add('/current', FLOAT_TYPE)
        self._state = add('/controller/state', STATE_TYPE)
        self._reference = add('/reference', FLOAT_TYPE)
        self._wrench = WrenchEncoder()
        self._row = StateEncoder()
        self.path = path

    def sample(self, stamp_ns: int, force: float, row: Optional[Sequence[float]],
               current: float) -> None:
        """File one force sample, and, if the controller answered it, its answer."""
        write = self._bag.write
        write(self._force, stamp_ns, self._wrench.encode(stamp_ns, force))
        if row is not None:
            write(self._command, stamp_ns + COMMAND_AFTER_NS,
                  encode_float64(row.command))
            write(self._current, stamp_ns + CURRENT_AFTER_NS, encode_float64(current))
            write(self._state, stamp_ns + STATE_AFTER_NS, self._row.encode(row))

    def reference(self, stamp_ns: int, value: float) -> None:
        """File one reference the reference node published at ``stamp_ns``."""
        self._bag.write(self._reference, stamp_ns, encode_float64(value))

    def close(self) -> None:
        """Close the bag (metadata.yaml written)."""
        self._bag.close()
