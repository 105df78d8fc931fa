"""
A microcontroller rig in software: the serial protocol on a pseudo-terminal.

The emulator answers ``sma_hw.serial_protocol`` on the slave side of a pty
(``emulator.port``, e.g. ``/dev/pts/7``), so ``hardware`` with
``driver:=serial -p serial.port:=<port>`` talks to it exactly as to a real
board.  Behind the protocol it runs the simulated wire of ``sma_hw.plant``
(:class:`~sma_hw.plant.wire.SmaWire`) in wall time, with a 16-bit load-cell
ADC and a 12-bit current DAC.  Like real firmware it has its own watchdog:
no valid frame for ``rig_timeout`` switches the current off.

For tests it injects faults (garbage bytes, dropped and corrupted replies,
error reports, a saturated ADC, and the load-cell faults of
``sma_hw.plant.faults`` from ``fault_at`` seconds after it started) and
records every current it received.

Run it for a manual session::

    python -m sma_hw.emulator --preset paper_rig
"""
import argparse
from dataclasses import dataclass
import os
import random
import select
import sys
import threading
import time
import tty
from typing import List, Optional, Tuple

from sma_control.ident.param_file import yaml_float
from sma_hw.plant.faults import FAULTS, FaultSpec, FaultyLoadCell
from sma_hw.plant.presets import PRESETS, preset
from sma_hw.plant.wire import SmaWire
from sma_hw.serial_protocol import (PROTOCOL_VERSION, FrameError, LineSplitter, decode,
                                    encode)


@dataclass(frozen=True)
class RigScales:
    """The emulated board's converters (what a user calibrates ``hardware`` against)."""

    adc_max: int = 65535            # 16-bit load-cell ADC
    adc_zero: int = 1000            # counts at 0 N
    counts_per_newton: float = 1000.0
    dac_max: int = 4095             # 12-bit current DAC
    amps_full_scale: float = 0.5    # A at dac_max

    @property
    def counts_per_amp(self) -> float:
        """DAC counts per ampere."""
        return self.dac_max / self.amps_full_scale


@dataclass
class Faults:
    """Line faults to inject, as probabilities per reply (seeded)."""

    garbage: float = 0.0     # prepend random garbage bytes to a reply
    drop: float = 0.0        # do not reply at all
    corrupt: float = 0.0     # reply with a wrong checksum


class RigEmulator:
    """Serve the rig protocol on a pty from a background thread."""

    def __init__(self, preset_name: str = 'paper_rig', seed: int = 0,
                 scales: RigScales = RigScales(), rig_timeout: float = 1.0,
                 faults: Optional[Faults] = None, fault_seed: int = 1,
                 load_cell: FaultSpec = FaultSpec()) -> None:
        self.scales = scales
        self.load_cell = FaultyLoadCell(load_cell)   # the wire's time: s since the start
        self.rig_timeout = rig_timeout
        self.faults = faults or Faults()
        self.wire = SmaWire(preset(preset_name), seed=seed)
        self._rng = random.Random(fault_seed)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._lock = threading.Lock()
        self._splitter = LineSplitter()
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._start = time.monotonic()
        self._last_step = self._start
        self._last_frame = self._start
        self.saturate = False              # force the ADC to its top rail
        self.dac_counts = 0
        self.received: List[Tuple[float, float]] = []   # (monotonic s, A) of every I
        self.frames = 0
        self.bad_frames = 0
        self.watchdog_trips = 0

    # --- what tests look at ------------------------------------------------------------
    @property
    def current(self) -> float:
        """Return the current the board drives now [A]."""
        return self.dac_counts / self.scales.counts_per_amp

    @property
    def last_received_current(self) -> Optional[float]:
        """Return the current of the last I frame received [A] (None if none)."""
        with self._lock:
            return self.received[-1][1] if self.received else None

    @property
    def max_received_current(self) -> float:
        """Return the largest current ever requested over the line [A]."""
        with self._lock:
            return max((a for _, a in self.received), default=0.0)

    def inject(self, data: bytes) -> None:
        """Write raw bytes to the host now (garbage, partial frames)."""
        self._write(data)

    def report_error(self, code: str, text: str) -> None:
        """Send an unsolicited error report, as firmware does on a fault."""
        self._write(encode('E', 0, code, text))

    # --- running -----------------------------------------------------------------------
    def start(self) -> 'RigEmulator':
        """Serve in a daemon thread."""
        self._thread = threading.Thread(target=self.serve, name='rig-emulator', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the pty."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> 'RigEmulator':
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve(self) -> None:
        """Answer requests until :meth:`stop`."""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.02)
            now = time.monotonic()
            self._step_physics(now)
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except (BlockingIOError, OSError):
                    data = b''
                for line in self._splitter.feed(data):
                    self._handle(line, now)
            if self.dac_counts and now - self._last_frame > self.rig_timeout:
                self.dac_counts = 0
                self.watchdog_trips += 1
                self.report_error('WATCHDOG', f'no frame for {self.rig_timeout:g} s; current off')

    # --- protocol ----------------------------------------------------------------------
    def _step_physics(self, now: float) -> None:
        dt = now - self._last_step
        if dt > 0:
            self.wire.step(self.current, dt)
            self._last_step = now

    def _handle(self, line: bytes, now: float) -> None:
        try:
            frame = decode(line)
        except FrameError as exc:
            self.bad_frames += 1
            if b'$' in line:
                self._reply(encode('E', 0, 'CHECKSUM', str(exc)))
            return
        self.frames += 1
        self._last_frame = now
        seq = frame.seq()
        if seq is None:
            self._reply(encode('E', 0, 'SYNTAX', 'missing sequence number'))
            return
        if frame.kind == 'ID':
            self._reply(encode('ID', seq, 'sma-emulator', PROTOCOL_VERSION,
                               self.scales.adc_max, self.scales.dac_max))
        elif frame.kind == 'F':
            self._reply(encode('F', seq, *self._adc()))
        elif frame.kind == 'H':
            self._reply(encode('H', seq, int((now - self._start) * 1000)))
        elif frame.kind == 'I':
            try:
                counts = int(frame.fields[1])
            except (IndexError, ValueError):
                self._reply(encode('E', seq, 'SYNTAX', 'I needs an integer DAC code'))
                return
            if not 0 <= counts <= self.scales.dac_max:
                self._reply(encode('E', seq, 'RANGE', f'DAC code {counts} outside '
                                   f'0..{self.scales.dac_max}'))
                return
            self._step_physics(now)
            self.dac_counts = counts
            with self._lock:
                self.received.append((now, self.current))
            self._reply(encode('I', seq, counts))
        else:
            self._reply(encode('E', seq, 'UNKNOWN', f'unknown message {frame.kind}'))

    def _adc(self) -> Tuple[int, int]:
        s = self.scales
        if self.saturate:
            return s.adc_max, 1
        force = self.load_cell.measure(self.wire)
        counts = int(round(s.adc_zero + force * s.counts_per_newton))
        clipped = min(max(counts, 0), s.adc_max)
        return clipped, int(clipped != counts or clipped in (0, s.adc_max))

    def _reply(self, frame: bytes) -> None:
        f = self.faults
        if f.drop and self._rng.random() < f.drop:
            return
        if f.corrupt and self._rng.random() < f.corrupt:
            frame = frame[:-3] + (b'00' if frame[-3:-1] != b'00' else b'11') + b'\n'
        if f.garbage and self._rng.random() < f.garbage:
            junk = bytes(self._rng.randrange(256) for _ in range(self._rng.randrange(1, 40)))
            frame = junk.replace(b'$', b'#') + frame
        self._write(frame)

    def _write(self, data: bytes) -> None:
        try:
            os.write(self._master, data)
        except (BlockingIOError, OSError):
            pass  # nobody reading: a real UART drops bytes too


def hardware_arguments(emu: RigEmulator) -> str:
    """
    Return the ``-p`` arguments that calibrate ``hardware`` to this emulator, pasteable.

    Doubles are written as doubles (``8190.0``): ``ros2 param set`` refuses an
    integer for a double parameter.
    """
    s = emu.scales
    values = {'driver': 'serial', 'serial.port': emu.port,
              'force_gain': yaml_float(1.0 / s.counts_per_newton),
              'force_offset': yaml_float(s.adc_zero),
              'current_gain': yaml_float(s.counts_per_amp)}
    return ' '.join(f'-p {name}:={value}' for name, value in values.items())


def main(argv: Optional[List[str]] = None) -> int:
    """Serve the emulator until Ctrl-C, printing the port to give ``hardware``."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--preset', default='paper_rig', choices=PRESETS)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--rig-timeout', type=float, default=1.0,
                        help='firmware watchdog [s]')
    parser.add_argument('--garbage', type=float, default=0.0,
                        help='probability of garbage before a reply')
    parser.add_argument('--drop', type=float, default=0.0,
                        help='probability of a dropped reply')
    parser.add_argument('--fault', default='none', choices=FAULTS,
                        help='load-cell fault from --fault-at on (docs/simulated-wire.md)')
    parser.add_argument('--fault-at', type=float, default=0.0,
                        help='seconds after the start when the load-cell fault begins')
    args = parser.parse_args(argv)
    spec = FaultSpec(args.fault, args.fault_at)
    problem = spec.validate()
    if problem:
        parser.error(problem)
    emu = RigEmulator(args.preset, args.seed, rig_timeout=args.rig_timeout,
                      faults=Faults(garbage=args.garbage, drop=args.drop), load_cell=spec)
    print(f'rig emulator on {emu.port}\n'
          f'  hardware parameters: {hardware_arguments(emu)}', flush=True)
    emu.start()
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
