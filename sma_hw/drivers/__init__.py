"""Rig drivers behind one small interface (serial, NI-DAQmx)."""
