r"""
The ASCII line protocol between ``hardware`` and a microcontroller rig.

Shared by the host driver (``sma_hw.drivers.serial_line``) and the rig
emulator (``sma_hw.emulator``), so both sides frame and check lines the
same way.  One frame is one line::

    $<BODY>*<CK>\n

``BODY`` is comma-separated ASCII fields, the first naming the message;
``CK`` is the XOR of the bytes of ``BODY`` as two upper-case hex digits
(the NMEA 0183 checksum).  A receiver accepts ``\r\n`` as well as ``\n``,
takes a frame from the *last* ``$`` of a line (so garbage before it is
skipped) and drops lines without a valid checksum: that is the whole
resynchronisation.

Requests (host -> rig) carry a sequence number ``SEQ`` (0-65535, wrapping)
which the reply echoes, so a late reply to an earlier, timed-out request is
recognised and ignored:

=====================  ======================================  =====================
request                reply                                   meaning
=====================  ======================================  =====================
``ID,SEQ``             ``ID,SEQ,NAME,VERSION,ADC_MAX,DAC_MAX``  identify; ranges
``F,SEQ``              ``F,SEQ,COUNTS,SAT``                    read the load cell now
``I,SEQ,COUNTS``       ``I,SEQ,COUNTS``                        set the current DAC
``H,SEQ``              ``H,SEQ,UPTIME_MS``                     heartbeat
=====================  ======================================  =====================

``COUNTS`` are integers: the ADC reading in ``[0, ADC_MAX]`` (``SAT`` is 1
when the converter is at a rail) and the DAC code in ``[0, DAC_MAX]``
(0 = no current).  The rig replies to a request it cannot serve, or reports
a fault at any time (``SEQ`` 0), with ``E,SEQ,CODE,TEXT``; codes:
``CHECKSUM``, ``SYNTAX``, ``UNKNOWN``, ``RANGE``, ``WATCHDOG`` (no valid
frame for the rig's own timeout: it switched the current off), ``FAULT``.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

PROTOCOL_VERSION = 1
SEQ_MODULO = 65536
MAX_LINE = 128  # bytes; a longer run without a newline is garbage


class FrameError(ValueError):
    """A line that is not a valid frame."""


def checksum(body: bytes) -> int:
    """XOR of all bytes of ``body``."""
    value = 0
    for b in body:
        value ^= b
    return value


def encode(*fields: object) -> bytes:
    """Build one frame, newline included, from its fields."""
    body = ','.join(str(f) for f in fields).encode('ascii')
    if b'$' in body or b'*' in body or b'\n' in body:
        raise ValueError(f'field contains a framing character: {body!r}')
    return b'$' + body + b'*' + f'{checksum(body):02X}'.encode('ascii') + b'\n'


@dataclass(frozen=True)
class Frame:
    """A decoded frame: its message name and the remaining fields."""

    kind: str
    fields: Tuple[str, ...]

    def seq(self) -> Optional[int]:
        """Return the sequence number (the first field) or None."""
        try:
            return int(self.fields[0])
        except (IndexError, ValueError):
            return None


def decode(line: bytes) -> Frame:
    """Decode one line (FrameError if it has no valid frame)."""
    start = line.rfind(b'$')
    if start < 0:
        raise FrameError('no frame start')
    text = line[start + 1:].rstrip(b'\r\n')
    star = text.rfind(b'*')
    if star < 0 or len(text) - star - 1 != 2:
        raise FrameError('no checksum')
    body, ck = text[:star], text[star + 1:]
    try:
        expected = int(ck, 16)
    except ValueError as exc:
        raise FrameError('bad checksum digits') from exc
    if checksum(body) != expected:
        raise FrameError('checksum mismatch')
    try:
        parts = body.decode('ascii').split(',')
    except UnicodeDecodeError as exc:
        raise FrameError('non-ASCII body') from exc
    if not parts[0]:
        raise FrameError('empty message name')
    return Frame(parts[0], tuple(parts[1:]))


class LineSplitter:
    """Cut a byte stream into lines, discarding over-long garbage runs."""

    def __init__(self) -> None:
        self._buffer = b''
        self.overflows = 0

    def feed(self, data: bytes) -> list:
        """Add bytes; return the complete lines now available."""
        self._buffer += data
        *lines, self._buffer = self._buffer.split(b'\n')
        if len(self._buffer) > MAX_LINE:
            # keep a possible frame start so a frame is not cut in half
            start = self._buffer.rfind(b'$')
            self._buffer = self._buffer[start:] if 0 <= start and \
                len(self._buffer) - start <= MAX_LINE else b''
            self.overflows += 1
        return lines
