"""ROS 2 nodes of sma_hw: hardware and sim_plant."""
