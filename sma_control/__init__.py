"""sma_control: gain-scheduled PI force control of SMA wires (core, identification, nodes)."""

#: the package's modules (``from sma_control import *`` loads them all)
__all__ = ['core', 'ident', 'metrics', 'nodes', 'output_files', 'report', 'rosutil',
           'trajectories']
