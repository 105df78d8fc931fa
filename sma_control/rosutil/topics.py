"""Topic names of the interface contract (relative, so a namespace separates wires)."""

FORCE = 'force'
CURRENT = 'current'
CURRENT_COMMAND = 'current_command'
REFERENCE = 'reference'
STATE = '~/state'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
