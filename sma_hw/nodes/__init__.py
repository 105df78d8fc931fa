"""ROS 2 nodes of sma_hw: hardware and sim_plant."""

#: the package's modules (``from sma_hw.nodes import *`` loads them all)
__all__ = ['hardware_node', 'rig_node', 'sim_plant_node', 'wire_set']
