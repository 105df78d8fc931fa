"""ROS 2 nodes and command-line tools of sma_control (thin layers over the cores)."""
