"""sma_hw: the real-rig hardware node, its drivers and the simulated SMA plant."""

#: the package's modules (``from sma_hw import *`` loads them all)
__all__ = ['backends', 'calibration', 'drivers', 'emulator', 'heating', 'nodes', 'plant',
           'rig_rules', 'safety', 'serial_protocol', 'timing']
