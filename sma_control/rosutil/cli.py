"""
What every executable does on its command line before ROS starts.

``-h``/``--help`` prints the executable's purpose and its parameters from
the module's own ``SPECS`` (the rows the node declares, so the text cannot
drift from the node) and exits 0 without ``rclpy.init``: no node, no file,
no publisher.  Errors that end an executable are printed one way,
``[<executable>] error: <reason>``.

Convention (read by ``main_for``, the docs generator and the tests): every
module an executable's ``main`` lives in defines ``PURPOSE`` (plain text, a
few sentences) and ``SPECS`` (its :class:`~sma_control.rosutil.params.ParamSpec`
rows).  This module imports nothing from ROS, so help stays fast.
"""
import os
import sys
import textwrap
from types import ModuleType
from typing import Iterable, List, Optional, Sequence

HELP_FLAGS = ('-h', '--help')
#: the distribution whose console scripts are the executables
DISTRIBUTION = 'sma_control'
_WIDTH = 79


def executable_name(argv: Optional[Sequence[str]] = None) -> str:
    """Return the running executable's name (``controller`` for ``.../controller``)."""
    argv = sys.argv if argv is None else argv
    name = os.path.basename(argv[0]) if argv and argv[0] else ''
    return name if name and name not in ('-c', '-m') else 'sma_control'


def print_error(reason: str, executable: Optional[str] = None) -> None:
    """Print ``[<executable>] error: <reason>`` on stderr."""
    print(f'[{executable or executable_name()}] error: {reason}', file=sys.stderr, flush=True)


def help_requested(argv: Sequence[str]) -> bool:
    """Return True if ``-h`` or ``--help`` is among the arguments after the program name."""
    return any(arg in HELP_FLAGS for arg in argv[1:])


def type_name(spec) -> str:
    """Return the parameter's type as ``ros2 param describe`` names it (double, string array)."""
    default = spec.default
    if isinstance(default, (list, tuple)):
        element = spec.element_type or (type(default[0]) if default else str)
        return _SCALAR_NAMES[element] + ' array'
    return _SCALAR_NAMES[type(default)]


#: ros2cli's names of the rcl ParameterType of each Python type (arrays: '<name> array')
_SCALAR_NAMES = {bool: 'boolean', int: 'integer', float: 'double', str: 'string'}


def default_text(spec) -> str:
    """Return the default as it would be written after ``-p name:=`` (``''`` for empty)."""
    return value_text(spec.default)


def value_text(value) -> str:
    """Return ``value`` as it is typed after ``-p name:=`` (8190.0, true, [0.8, 0.8], '')."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return repr(value) if value == '' or any(c in value for c in ' ,[]') else value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(value_text(v) for v in value) + ']'
    return str(value)


def spec_notes(spec) -> List[str]:
    """Return the constraint, range and read-only notes of one parameter."""
    notes = []
    if spec.constraints:
        notes.append(f'allowed: {spec.constraints}')
    if spec.value_range is not None:
        lo, hi = spec.value_range
        notes.append(f'range {value_text(lo)} to {value_text(hi)}')
    if spec.read_only:
        notes.append('read-only: set at start')
    return notes


def format_help(executable: str, purpose: str, specs: Iterable) -> str:
    """Return the ``--help`` text: purpose, usage, one block per parameter."""
    wrap = textwrap.TextWrapper(width=_WIDTH, initial_indent='      ',
                                subsequent_indent='      ', break_on_hyphens=False)
    lines = [f'{executable}: ' + textwrap.fill(' '.join(purpose.split()), _WIDTH,
                                               initial_indent=' ' * (len(executable) + 2)
                                               ).lstrip(),
             '',
             f'usage: ros2 run sma_control {executable} [--ros-args -p NAME:=VALUE ...'
             f' --params-file FILE]',
             f'       ros2 run sma_control {executable} -h | --help',
             '',
             'parameters (NAME: TYPE = DEFAULT [UNIT]):']
    for spec in specs:
        unit = f' [{spec.unit}]' if spec.unit else ''
        lines.append(f'  {spec.name}: {type_name(spec)} = {default_text(spec)}{unit}')
        text = spec.description
        notes = spec_notes(spec)
        if notes:
            text += ' (' + '; '.join(notes) + ')'
        lines.extend(wrap.wrap(text))
    lines += ['',
              'An integer given for a double at start is taken as that double '
              '(-p x:=5 is 5.0);',
              "at run time rclpy refuses it: write 'ros2 param set <node> x 5.0'.",
              'A parameter the executable does not declare is refused at start.']
    return '\n'.join(lines) + '\n'


def module_help(module: ModuleType, executable: str) -> str:
    """Return the help text of the executable whose ``main`` is in ``module``."""
    purpose, specs = module_convention(module)
    return format_help(executable, purpose, specs)


def module_convention(module: ModuleType):
    """Return ``(PURPOSE, SPECS)`` of ``module``; TypeError naming what is missing."""
    missing = [n for n in ('PURPOSE', 'SPECS') if not hasattr(module, n)]
    if missing:
        raise TypeError(f'{module.__name__} must define {" and ".join(missing)} '
                        f'(see sma_control.rosutil.cli)')
    return module.PURPOSE, tuple(module.SPECS)


def exit_on_help(module_name: str, argv: Optional[Sequence[str]] = None) -> None:
    """If ``-h``/``--help`` was given, print ``module_name``'s help and exit 0."""
    argv = sys.argv if argv is None else argv
    if help_requested(argv):
        sys.stdout.write(module_help(sys.modules[module_name], executable_name(argv)))
        sys.stdout.flush()
        sys.exit(0)


def console_scripts() -> dict:
    """Return ``{executable: 'module:function'}`` of the installed package."""
    from importlib.metadata import distribution
    eps = distribution(DISTRIBUTION).entry_points
    return {ep.name: ep.value for ep in eps if ep.group == 'console_scripts'}
