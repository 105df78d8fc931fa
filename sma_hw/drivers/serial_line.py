"""
Driver ``serial``: a microcontroller rig speaking ``sma_hw.serial_protocol``.

Every operation is one request/reply transaction with its own sequence
number.  A reply that does not arrive within ``timeout`` (a dropped or
corrupted line) is retried ``retries`` times with a new sequence number;
lines with a bad checksum and replies to earlier requests are discarded and
counted, so the link resynchronises by itself after garbage.  Unsolicited
error reports from the rig are counted and kept for /diagnostics.
"""
from collections import deque
from dataclasses import dataclass, field
import time
from typing import Deque, Dict, Optional

from sma_hw.drivers.base import DriverError, Reading, RigDriver
from sma_hw.serial_protocol import (PROTOCOL_VERSION, SEQ_MODULO, Frame, FrameError,
                                    LineSplitter, decode, encode)

#: rig error codes that mean "the line garbled the request": worth a retry
_RETRYABLE = {'CHECKSUM', 'SYNTAX'}


@dataclass(frozen=True)
class SerialOptions:
    """Settings of the serial driver (parameters ``serial.<field>``)."""

    port: str = field(default='/dev/ttyACM0', metadata={
        'doc': 'serial device of the rig, e.g. /dev/ttyACM0 or /dev/serial/by-id/...'})
    baudrate: int = field(default=115200, metadata={'doc': 'line speed', 'unit': 'baud'})
    timeout: float = field(default=0.05, metadata={
        'doc': 'wait for one reply before retrying', 'unit': 's'})
    retries: int = field(default=2, metadata={
        'doc': 'extra attempts after a timeout or a garbled reply'})


class SerialLineDriver(RigDriver):
    """Load cell and current DAC of a microcontroller over a serial line."""

    NAME = 'serial'
    UNITS = ('counts', 'counts')
    Options = SerialOptions

    def __init__(self, options: SerialOptions) -> None:
        super().__init__(options)
        self._port = None
        self._seq = 0
        self._splitter = LineSplitter()
        self._lines: Deque[bytes] = deque()
        self.adc_max = 0
        self.dac_max = 0
        self.counters: Dict[str, int] = {
            'transactions': 0, 'timeouts': 0, 'bad_frames': 0, 'stale_replies': 0,
            'retries': 0, 'rig_errors': 0}
        self.last_rig_error = ''

    # --- RigDriver ------------------------------------------------------------------
    def open(self) -> str:
        """Open the port, identify the rig, set the DAC to 0."""
        import serial  # pyserial; imported here so listing drivers never needs it
        opts: SerialOptions = self.options
        if opts.timeout <= 0.0 or opts.retries < 0 or opts.baudrate <= 0:
            raise DriverError('serial.timeout and serial.baudrate must be > 0 and '
                              'serial.retries >= 0')
        try:
            self._port = serial.Serial(opts.port, opts.baudrate,
                                       timeout=min(opts.timeout, 0.01), write_timeout=1.0)
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as exc:
            self._port = None
            raise DriverError(f'cannot open serial port {opts.port!r}: {exc}') from exc
        try:
            reply = self._transact('ID')
        except DriverError as exc:
            self.close()
            raise DriverError(f'no rig answers on {opts.port} at {opts.baudrate} baud '
                              f'(right port, baud rate, firmware?): {exc}') from exc
        try:
            name, version, adc_max, dac_max = reply.fields[1:5]
            version, self.adc_max, self.dac_max = int(version), int(adc_max), int(dac_max)
        except ValueError as exc:
            self.close()
            raise DriverError(f'malformed ID reply from the rig: {reply}') from exc
        if version != PROTOCOL_VERSION:
            self.close()
            raise DriverError(f'rig speaks protocol version {version}, this driver '
                              f'version {PROTOCOL_VERSION}')
        if self.adc_max <= 0 or self.dac_max <= 0:
            self.close()
            raise DriverError(f'rig reports unusable ranges ADC 0..{self.adc_max}, '
                              f'DAC 0..{self.dac_max}')
        self.write(0.0)
        return (f'{name} on {opts.port} (protocol {version}, ADC 0..{self.adc_max}, '
                f'DAC 0..{self.dac_max})')

    def read(self) -> Reading:
        """Ask for one load-cell reading."""
        reply = self._transact('F')
        try:
            counts, sat = int(reply.fields[1]), int(reply.fields[2])
        except (IndexError, ValueError) as exc:
            self.counters['bad_frames'] += 1
            raise DriverError(f'malformed force reply: {reply}') from exc
        saturated = bool(sat) or counts <= 0 or counts >= self.adc_max
        return Reading(float(counts), saturated)

    def quantize(self, command: float) -> float:
        """Whole DAC counts inside [0, DAC_MAX]."""
        return float(min(max(round(command), 0), self.dac_max))

    def write(self, command: float) -> float:
        """Set the DAC; return the code the rig confirmed."""
        counts = int(self.quantize(command))
        reply = self._transact('I', counts)
        try:
            return float(int(reply.fields[1]))
        except (IndexError, ValueError) as exc:
            self.counters['bad_frames'] += 1
            raise DriverError(f'malformed current reply: {reply}') from exc

    def heartbeat(self) -> int:
        """Send a heartbeat; return the rig's uptime [ms]."""
        reply = self._transact('H')
        try:
            return int(reply.fields[1])
        except (IndexError, ValueError) as exc:
            raise DriverError(f'malformed heartbeat reply: {reply}') from exc

    def close(self) -> None:
        """Set the DAC to 0 (one attempt) and close the port."""
        if self._port is None:
            return
        try:
            self._port.write(encode('I', self._next_seq(), 0))
            self._port.flush()
        except Exception:  # best effort while closing
            pass
        try:
            self._port.close()
        finally:
            self._port = None

    @property
    def command_step(self) -> float:
        """One DAC count."""
        return 1.0

    def stats(self) -> Dict[str, object]:
        """Link counters for /diagnostics."""
        out: Dict[str, object] = {f'serial_{k}': v for k, v in self.counters.items()}
        out['serial_overflows'] = self._splitter.overflows
        if self.last_rig_error:
            out['serial_last_rig_error'] = self.last_rig_error
        return out

    # --- transactions ---------------------------------------------------------------
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % SEQ_MODULO
        return self._seq

    def _transact(self, kind: str, *args: object) -> Frame:
        """Send one request and return its reply, retrying on timeouts and garbage."""
        if self._port is None:
            raise DriverError('serial port is not open')
        opts: SerialOptions = self.options
        self.counters['transactions'] += 1
        problem = 'no reply'
        for attempt in range(1 + opts.retries):
            if attempt:
                self.counters['retries'] += 1
            seq = self._next_seq()
            try:
                self._port.write(encode(kind, seq, *args))
            except Exception as exc:  # pyserial raises several types
                raise DriverError(f'serial write failed: {exc}') from exc
            reply, problem = self._await_reply(kind, seq, time.monotonic() + opts.timeout)
            if reply is not None:
                return reply
        raise DriverError(f'{kind}: {problem} after {1 + opts.retries} attempts '
                          f'({opts.timeout:g} s each)')

    def _await_reply(self, kind: str, seq: int, deadline: float):
        """Return (frame, '') for the reply to ``seq``, or (None, why) at the deadline."""
        while True:
            line = self._read_line(deadline)
            if line is None:
                self.counters['timeouts'] += 1
                return None, 'no reply'
            try:
                frame = decode(line)
            except FrameError:
                self.counters['bad_frames'] += 1
                continue
            if frame.kind == 'E':
                self._record_rig_error(frame)
                if frame.seq() == seq:
                    code = frame.fields[1] if len(frame.fields) > 1 else '?'
                    if code in _RETRYABLE:
                        return None, f'rig reported {code}'
                    raise DriverError(f'rig refused {kind}: {", ".join(frame.fields[1:])}')
                continue
            if frame.kind != kind or frame.seq() != seq:
                self.counters['stale_replies'] += 1
                continue
            return frame, ''

    def _read_line(self, deadline: float) -> Optional[bytes]:
        while not self._lines:
            if time.monotonic() >= deadline:
                return None
            try:
                data = self._port.read(max(1, self._port.in_waiting))
            except Exception as exc:  # pyserial raises several types
                raise DriverError(f'serial read failed: {exc}') from exc
            if data:
                self._lines.extend(self._splitter.feed(data))
        return self._lines.popleft()

    def _record_rig_error(self, frame: Frame) -> None:
        self.counters['rig_errors'] += 1
        self.last_rig_error = ','.join(frame.fields[1:])
