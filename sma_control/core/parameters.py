"""
The controller's parameter names, their defaults, and params-file reading.

One table shared by the ``controller`` node (which declares these names),
``identify`` (which writes them) and the demo (which runs the core without
ROS), so that a name or a default is written once.  No ROS imports here.
"""
import math
import re
from typing import Any, Dict, Mapping

import yaml

from sma_control.core.controller import ControllerConfig
from sma_control.core.model import ModelConfig

#: The paper's TVP model with y in gf above the 295 gf preload and u = I^2 in
#: mA^2 (see config/paper_tvp.yaml for why this interpretation).
GF = 9.80665e-3  # N per gram-force
DEFAULTS: Dict[str, Any] = {
    'model.b1': 1.64e-4,
    'model.a1': [-0.9665, -3.0e-4],
    'model.force_offset': 295.0 * GF,
    'model.force_scale': GF,
    'model.current_offset': 0.0,
    'model.current_scale': 1.0e-3,
    'model.input': 'current_squared',
    'poles': [0.8, 0.8],
    'current_limits': [0.0, 0.4],
    'error_deadband': 0.0,
    'feedforward': False,
}

#: Names that are controller parameters but not part of ControllerConfig.
NODE_DEFAULTS: Dict[str, Any] = {
    'max_current': 0.4,
    'reference_limits': [0.0, 12.0],
    'force_timeout': 0.5,
}


def config_from_parameters(values: Mapping[str, Any], defaults: Mapping[str, Any] = DEFAULTS):
    """
    Build a ControllerConfig from parameter values (missing names take ``defaults``).

    Values are taken as given (no validation): pass the result to
    ``validate_config`` to learn whether it is usable.
    """
    v = dict(defaults)
    v.update(values)
    model = ModelConfig(
        b1=_number(v['model.b1']),
        a1=tuple(_number(c) for c in v['model.a1']),
        force_offset=_number(v['model.force_offset']),
        force_scale=_number(v['model.force_scale']),
        current_offset=_number(v['model.current_offset']),
        current_scale=_number(v['model.current_scale']),
        input=str(v['model.input']),
    )
    return ControllerConfig(
        model=model,
        poles=tuple(_number(p) for p in v['poles']),
        current_limits=tuple(_number(c) for c in v['current_limits']),
        error_deadband=_number(v['error_deadband']),
        feedforward=v['feedforward'],
    )


def load_params_file(path, node_name: str = 'controller', namespace: str = '/') -> Dict[str, Any]:
    """
    Return the parameters a ``--params-file`` gives node ``namespace/node_name``, flattened.

    Node keys match as rcl matches them: ``controller`` and ``/controller``
    only in the root namespace, ``/**/controller`` in any, ``/**`` every node;
    matching sections apply in file order, later ones overriding.  Nested
    mappings become dotted names (``model: {b1: ..}`` -> ``model.b1``).
    Raises ValueError naming the file if no section applies to the node.
    """
    with open(path) as f:
        doc = yaml.safe_load(f)
    if not isinstance(doc, dict):
        raise ValueError(f'{path}: not a ROS parameters file (expected a mapping)')
    fqn = '/'.join(('', namespace.strip('/'), node_name.strip('/'))).replace('//', '/')
    found: Dict[str, Any] = {}
    matched = False
    for key, entry in doc.items():
        if not (isinstance(entry, dict) and isinstance(entry.get('ros__parameters'), dict)):
            continue
        if _node_key_pattern(str(key)).fullmatch(fqn):
            found.update(_flatten(entry['ros__parameters']))
            matched = True
    if not matched:
        raise ValueError(f"{path}: no 'ros__parameters' section for node {fqn}")
    return found


def _node_key_pattern(key: str) -> 're.Pattern':
    # '/**' spans any number of namespace levels (also none), '*' one name.
    key = key if key.startswith('/') else '/' + key
    parts = [re.escape(p).replace(r'\*', '[^/]*') for p in key.split('/**')]
    return re.compile('(/.*)?'.join(parts))


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _number(value: Any) -> float:
    # bool is an int: refuse it rather than read true as 1.0.
    if isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
