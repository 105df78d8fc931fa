"""Physical model of an SMA wire on a load cell (pure numpy, no ROS)."""
