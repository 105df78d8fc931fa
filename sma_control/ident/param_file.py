"""
The controller parameter file identify writes: loads as-is with ``--params-file``.

The parameters go under ``/**`` so the file applies to the controller whatever
its name or namespace.  Every float is written with a decimal point or an
exponent with one (``1.0e-05``): rcl types a YAML scalar by its text, and
``0`` or ``1e-05`` could become an integer or fail to set a double
parameter.  Provenance (bag, samples, fit statistics, sampling time) is
written as comments so the file stays a plain parameter file.
"""
import math
from typing import Dict, List, Sequence, Union

Value = Union[float, str, bool, Sequence[float]]


def yaml_float(value: float) -> str:
    """Render a finite float so that rcl parses it as a double."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'parameter value {value} is not finite')
    text = repr(value)
    if 'e' in text and '.' not in text.split('e')[0]:
        mantissa, exponent = text.split('e')
        text = f'{mantissa}.0e{exponent}'
    elif '.' not in text and 'e' not in text:
        text += '.0'
    return text


def _render(value: Value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_float(v) for v in value) + ']'
    return yaml_float(value)


def params_text(params: Dict[str, Value], comments: List[str]) -> str:
    """YAML text: comment lines, then ``/**: ros__parameters:`` with nested names."""
    lines = [f'# {c}'.rstrip() for c in comments]
    lines += ['/**:', '  ros__parameters:']
    groups: Dict[str, Dict[str, Value]] = {}
    for name, value in params.items():
        head, _, tail = name.partition('.')
        if tail:
            groups.setdefault(head, {})[tail] = value
        else:
            groups.setdefault('', {})[head] = value
    for head, items in groups.items():
        indent = '    '
        if head:
            lines.append(f'    {head}:')
            indent = '      '
        for key, value in items.items():
            lines.append(f'{indent}{key}: {_render(value)}')
    return '\n'.join(lines) + '\n'


def leading_comments(path: str) -> List[str]:
    """Return the comment lines at the top of a parameter file (without '# '), for provenance."""
    lines = []
    with open(path) as f:
        for line in f:
            if not line.startswith('#'):
                break
            lines.append(line[1:].rstrip('\n').removeprefix(' '))
    return lines
