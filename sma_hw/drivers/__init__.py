"""Rig drivers behind one small interface (serial, NI-DAQmx)."""

#: the package's modules (``from sma_hw.drivers import *`` loads them all)
__all__ = ['base', 'nidaqmx', 'registry', 'serial_line']
