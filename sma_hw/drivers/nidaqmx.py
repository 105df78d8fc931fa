"""
Driver ``nidaqmx``: the paper's NI USB-6008 (or any NI-DAQmx device).

One analog input reads the load-cell amplifier, one analog output drives
the voltage-controlled current source.  The USB-6008 converts with 12 bits
(11 bits single-ended) and its outputs span 0-5 V with 12 bits; an analog
output keeps its last value after the program ends, which is why ``open``
and ``close`` write 0 V.

The ``nidaqmx`` package (and the NI-DAQmx runtime under it) is imported
only in :meth:`NidaqDriver.open`, so the rest of sma_hw works without it.
"""
from dataclasses import dataclass, field
import importlib
from typing import Dict

from sma_hw.drivers.base import DriverError, Reading, RigDriver

INSTALL_HINT = ('driver nidaqmx needs the NI-DAQmx runtime and its Python package: '
                '`pip install nidaqmx` and then `python -m nidaqmx installdriver` '
                '(or NI\'s installer); see docs/rig.md, "Rig 1: NI USB-6008"')

_TERMINALS = {
    # option value -> TerminalConfiguration member names (newer, older nidaqmx releases)
    'differential': ('DIFF', 'DIFFERENTIAL'),
    'rse': ('RSE',),
}


@dataclass(frozen=True)
class NidaqOptions:
    """Settings of the NI-DAQmx driver (parameters ``nidaqmx.<field>``)."""

    device: str = field(default='Dev1', metadata={
        'doc': 'NI-DAQmx device name as NI MAX / nidaqmx lists it'})
    ai_channel: str = field(default='ai0', metadata={
        'doc': 'analog input wired to the load-cell amplifier output'})
    ao_channel: str = field(default='ao0', metadata={
        'doc': 'analog output wired to the current driver input'})
    ai_terminal: str = field(default='differential', metadata={
        'doc': 'differential (12-bit on the USB-6008) or rse (single-ended, 11-bit)'})
    ai_range: float = field(default=10.0, metadata={
        'doc': 'analog input range +/-; the device picks its gain from it', 'unit': 'V'})
    ao_max: float = field(default=5.0, metadata={
        'doc': 'top of the analog output range (USB-6008: 5 V)', 'unit': 'V'})
    ao_bits: int = field(default=12, metadata={'doc': 'analog output resolution',
                                               'unit': 'bits'})


class NidaqDriver(RigDriver):
    """Analog in/out of an NI DAQ through the nidaqmx package."""

    NAME = 'nidaqmx'
    UNITS = ('V', 'V')
    Options = NidaqOptions

    def __init__(self, options: NidaqOptions) -> None:
        super().__init__(options)
        self._ai = None
        self._ao = None
        self.read_errors = 0
        self.write_errors = 0

    @property
    def ai_bits(self) -> int:
        """Input resolution: the USB-6008 has 12 bits differential, 11 single-ended."""
        return 12 if self.options.ai_terminal == 'differential' else 11

    @property
    def command_step(self) -> float:
        """One analog-output code [V]."""
        return self.options.ao_max / (2 ** self.options.ao_bits - 1)

    def open(self) -> str:
        """Create the input and output tasks, write 0 V and check both channels."""
        opts: NidaqOptions = self.options
        if opts.ai_terminal not in _TERMINALS:
            raise DriverError(f'nidaqmx.ai_terminal must be one of {sorted(_TERMINALS)}, '
                              f'got {opts.ai_terminal!r}')
        if not (opts.ai_range > 0 and opts.ao_max > 0 and 1 <= opts.ao_bits <= 24):
            raise DriverError('nidaqmx.ai_range and nidaqmx.ao_max must be > 0 and '
                              'nidaqmx.ao_bits in 1..24')
        try:
            nidaqmx = importlib.import_module('nidaqmx')
            constants = importlib.import_module('nidaqmx.constants')
            system = importlib.import_module('nidaqmx.system')
        except ImportError as exc:
            raise DriverError(f'{INSTALL_HINT} (import failed: {exc})') from exc
        terminal = None
        for member in _TERMINALS[opts.ai_terminal]:
            terminal = getattr(constants.TerminalConfiguration, member, None)
            if terminal is not None:
                break
        ai_name = f'{opts.device}/{opts.ai_channel}'
        ao_name = f'{opts.device}/{opts.ao_channel}'
        try:
            self._ao = nidaqmx.Task()
            self._ao.ao_channels.add_ao_voltage_chan(ao_name, min_val=0.0, max_val=opts.ao_max)
            self._ao.write(0.0)
            self._ai = nidaqmx.Task()
            self._ai.ai_channels.add_ai_voltage_chan(
                ai_name, terminal_config=terminal, min_val=-opts.ai_range,
                max_val=opts.ai_range)
            first = float(self._ai.read())
            product = getattr(system.Device(opts.device), 'product_type', '?')
        except Exception as exc:  # nidaqmx raises DaqError, DaqNotFoundError, ...
            self.close()
            raise DriverError(f'NI-DAQmx could not open {ai_name} / {ao_name}: {exc}'
                              ) from exc
        return (f'{product} {opts.device}: load cell on {opts.ai_channel} '
                f'({opts.ai_terminal}, +/-{opts.ai_range:g} V, now {first:.4f} V), '
                f'current driver on {opts.ao_channel} (0-{opts.ao_max:g} V)')

    def read(self) -> Reading:
        """One on-demand sample of the load-cell input [V]."""
        if self._ai is None:
            raise DriverError('NI-DAQmx input task is not open')
        try:
            volts = float(self._ai.read())
        except Exception as exc:  # any nidaqmx failure is a driver error
            self.read_errors += 1
            raise DriverError(f'NI-DAQmx read of {self.options.ai_channel} failed: {exc}'
                              ) from exc
        step = 2.0 * self.options.ai_range / 2 ** self.ai_bits
        return Reading(volts, abs(volts) >= self.options.ai_range - step)

    def quantize(self, command: float) -> float:
        """Clamp to [0, ao_max] and round to the output's codes."""
        top = 2 ** self.options.ao_bits - 1
        code = round(min(max(command, 0.0), self.options.ao_max) / self.options.ao_max * top)
        return code * self.options.ao_max / top

    def write(self, command: float) -> float:
        """Output ``command`` volts (quantised); return what was written."""
        if self._ao is None:
            raise DriverError('NI-DAQmx output task is not open')
        volts = self.quantize(command)
        try:
            self._ao.write(volts)
        except Exception as exc:  # any nidaqmx failure is a driver error
            self.write_errors += 1
            raise DriverError(f'NI-DAQmx write to {self.options.ao_channel} failed: {exc}'
                              ) from exc
        return volts

    def close(self) -> None:
        """Write 0 V (the output holds its value after exit) and release both tasks."""
        if self._ao is not None:
            try:
                self._ao.write(0.0)
            except Exception:  # best effort while closing
                pass
        for task in (self._ai, self._ao):
            if task is not None:
                try:
                    task.close()
                except Exception:  # best effort while closing
                    pass
        self._ai = self._ao = None

    def stats(self) -> Dict[str, object]:
        """Error counters for /diagnostics."""
        return {'nidaqmx_read_errors': self.read_errors,
                'nidaqmx_write_errors': self.write_errors}
