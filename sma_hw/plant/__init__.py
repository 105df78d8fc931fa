"""Physical model of an SMA wire on a load cell (pure numpy, no ROS)."""

#: the package's modules (``from sma_hw.plant import *`` loads them all)
__all__ = ['characterize', 'families', 'faults', 'params', 'presets', 'sublayer', 'wire']
