"""sma_hw: the real-rig hardware node, its drivers and the simulated SMA plant."""
