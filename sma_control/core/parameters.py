"""
The controller's parameter names, their defaults, and params-file reading.

One table shared by the ``controller`` node (which declares these names),
``identify`` (which writes them) and the demo (which runs the core without
ROS), so that a name or a default is written once.  No ROS imports here.
"""
import math
import re
from typing import Any, Dict, Mapping, Optional, Tuple

import yaml

from sma_control.core.controller_kinds import (AnyConfig, FILE_FEEDFORWARD, kind_of, REGISTRY,
                                               validate_any_config)
from sma_control.core.gains import PAPER_POLES
from sma_control.core.supervisor import SupervisorConfig, validate_supervisor_config
from sma_control.core.units import GRAM_FORCE
from sma_control.core.wire_model import parameter_number as _number

#: The paper's TVP model with y in gf above the 295 gf preload and u = I^2 in
#: mA^2 (see config/paper_tvp.yaml for why this interpretation).
DEFAULTS: Dict[str, Any] = {
    'model.b1': 1.64e-4,
    'model.a1': [-0.9665, -3.0e-4],
    'model.force_offset': 295.0 * GRAM_FORCE,
    'model.force_scale': GRAM_FORCE,
    'model.current_offset': 0.0,
    'model.current_scale': 1.0e-3,
    'model.input': 'current_squared',
    'poles': list(PAPER_POLES),
    'current_limits': [0.0, 0.4],
    'error_deadband': 0.0,
    'feedforward': False,
    'model.kind': 'tvp',
    # the hysteresis model (sma_control.core.hysteresis.PARAMETERS): unset until
    # a file of that kind sets them; force_offset, current_offset and
    # current_scale are the names above, with the hysteresis model's meaning
    'model.sample_time': 0.0,
    'model.tau': 0.0,
    'model.thresholds': [],
    'model.weights': [],
    'model.reversible_weights': [],
    # the hysteresis law's options (sma_control.core.hysteresis_control)
    'feedforward_pole': 0.95,
    'reference_lead': 1.0,
    'lead_step': 0.1,
    'slope_floor': 10.0,
    'tracking_poles': [0.2, 0.3],
    'tracking_rate': 0.02,
}

#: Names that are controller parameters but not part of ControllerConfig.
NODE_DEFAULTS: Dict[str, Any] = {
    'max_current': 0.4,
    'reference_limits': [0.0, 12.0],
    'force_timeout': 0.5,
    'heating_fraction': 0.9,
    'heating_timeout': 20.0,
    'heating_min_rise': 0.5,
    'sample_period_tolerance': 0.1,
    'sample_period_limit': 0.5,
    # hunting in a hold (sma_control.core.hunting)
    'hunting_fraction': 0.25,
    'hunting_window': 10.0,
}


def law_options(kind: str) -> Dict[str, Any]:
    """
    Return every option of the law of identify's ``kind`` (tvp, linear, hysteresis), as written.

    ``feedforward`` as identify writes it for the kind, the kind's own
    options at their defaults: a file or an ``apply_to`` push carries them
    all, so the law that runs is the written one, whatever ran before.
    """
    model_kind = 'tvp' if kind == 'linear' else kind
    return {'feedforward': FILE_FEEDFORWARD[kind],
            **{name: DEFAULTS[name] for name in kind_of(model_kind).options}}


def law_entries(kind: str) -> Tuple[str, ...]:
    """
    Return the names of a whole law of ``model.kind`` ``kind``: model, poles, options.

    Every parameter file the package ships or writes holds them all
    (``model.kind`` first); the controller applies a file that arrives one
    entry at a time (``ros2 param load``) only once all of them are there.
    """
    k = kind_of(kind)
    return k.entries + ('poles', 'feedforward') + k.options


def config_from_parameters(values: Mapping[str, Any],
                           defaults: Mapping[str, Any] = DEFAULTS) -> AnyConfig:
    """
    Build the configuration of ``model.kind`` from parameter values (missing names: ``defaults``).

    The model is the kind's own (``WireModel.from_parameters``, the kinds:
    ``controller_kinds.REGISTRY``).  Values are taken as given (no
    validation): pass the result to ``validate_any_config`` to learn whether
    it is usable, or use ``validate_model_parameters``, which also explains an
    unknown kind or an unset entry.  Raises ValueError (``ModelError``) for an
    unknown kind or an entry of a type the model cannot hold.
    """
    v = dict(defaults)
    v.update(values)
    kind = kind_of(v['model.kind'])
    return kind.config(
        model=kind.model.from_parameters(v),
        poles=tuple(_number(p) for p in v['poles']),
        current_limits=tuple(_number(c) for c in v['current_limits']),
        error_deadband=_number(v['error_deadband']),
        feedforward=v['feedforward'],
        **{name: _option(v[name]) for name in kind.options},
    )


def validate_model_parameters(values: Mapping[str, Any],
                              defaults: Mapping[str, Any] = DEFAULTS) -> Optional[str]:
    """
    Return why the law's parameters in ``values`` (either kind) cannot run, or None.

    The kind, the entries its model cannot do without (a hysteresis model's
    have no usable default), the model and the law's options; the node's own
    limits are checked by the node.
    """
    v = dict(defaults)
    v.update(values)
    kind = v['model.kind']
    required = REGISTRY[kind].required if isinstance(kind, str) and kind in REGISTRY else ()
    unset = [name for name in required if _unset(v.get(name))]
    if unset:
        return (f"model.kind is {kind} but {', '.join(unset)} "
                f"{'is' if len(unset) == 1 else 'are'} not set: load a file written by "
                f'identify -p model:={kind}')
    try:
        config = config_from_parameters(v, {})
    except ValueError as exc:
        return str(exc)
    except TypeError:
        return 'poles, current_limits and tracking_poles must be arrays of numbers'
    return validate_any_config(config)


def validate_parameters(values: Mapping[str, Any]) -> Optional[str]:
    """
    Return why the controller's parameter set ``values`` cannot run, or None.

    One rule for the whole set, at start and for every change at run time:
    the law's configuration (either kind), the node's limits, and the
    operating range (the kind's ``range_check``: for the tvp kind
    ``operating_range.py``, no overflow over reference_limits).
    Missing names take their defaults.
    """
    values = {**DEFAULTS, **NODE_DEFAULTS, **values}
    max_current = _number(values['max_current'])
    if not math.isfinite(max_current) or max_current <= 0.0:
        return f'max_current must be > 0 A, got {values["max_current"]}'
    reason = validate_model_parameters(values)
    if reason:
        return reason
    config = config_from_parameters(values)
    lo, hi = config.current_limits
    if lo < 0.0:
        return f'current_limits min must be >= 0 A, got {lo}'
    if hi > max_current:
        return (f'current_limits max {hi} A exceeds max_current {max_current} A '
                f'(the rated current, read-only): lower current_limits, '
                f'e.g. current_limits:=[{lo}, {max_current}]')
    supervisor = supervisor_config_from_parameters(values)
    reason = validate_supervisor_config(supervisor)
    if reason:
        return reason
    return kind_of(config.kind).range_check(config, supervisor.reference_limits)


def supervisor_config_from_parameters(values: Mapping[str, Any],
                                      defaults: Mapping[str, Any] = NODE_DEFAULTS
                                      ) -> SupervisorConfig:
    """Build the supervisor's limits from parameter values (taken as given, no validation)."""
    v = dict(defaults)
    v.update(values)
    try:
        reference_limits = tuple(_number(r) for r in v['reference_limits'])
    except TypeError:
        reference_limits = ()
    return SupervisorConfig(reference_limits=reference_limits,
                            force_timeout=_number(v['force_timeout']),
                            heating_fraction=_number(v['heating_fraction']),
                            heating_timeout=_number(v['heating_timeout']),
                            heating_min_rise=_number(v['heating_min_rise']),
                            sample_period_tolerance=_number(v['sample_period_tolerance']),
                            sample_period_limit=_number(v['sample_period_limit']),
                            hunting_fraction=_number(v['hunting_fraction']),
                            hunting_window=_number(v['hunting_window']))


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


def _unset(value: Any) -> bool:
    """Tell whether a hysteresis entry still has its placeholder default (empty, 0, None)."""
    if value is None:       # a ROS array parameter declared without a value
        return True
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return value == 0.0
    return hasattr(value, '__len__') and not isinstance(value, str) and len(value) == 0


def _option(value: Any) -> Any:
    """Read a law option: a number, or an array of numbers (as a tuple)."""
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return tuple(_number(x) for x in value)
    return _number(value)
