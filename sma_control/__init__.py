"""sma_control: gain-scheduled PI force control of SMA wires (core, identification, nodes)."""
