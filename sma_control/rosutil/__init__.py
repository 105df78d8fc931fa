"""Shared ROS 2 plumbing: node runner, QoS, parameters, diagnostics, node processes."""
