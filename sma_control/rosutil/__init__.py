"""Shared ROS 2 plumbing: node runner, lifecycle, QoS, parameters, diagnostics, node processes."""

#: the package's modules (``from sma_control.rosutil import *`` loads them all)
__all__ = ['apply_params', 'cli', 'diagnostics', 'errors', 'lifecycle', 'node_process',
           'params', 'qos', 'runner', 'topics']
