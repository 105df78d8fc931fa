"""
The controller's parameters, derived from the kinds' schemas, parsed once; params files.

``controller_rows()`` is every name the ``controller`` node declares, merged
over the kinds of ``controller_kinds.REGISTRY`` (each kind's rows live in
its own module, ``kind_schema.py``) plus the node's own limits below;
``DEFAULTS``/``NODE_DEFAULTS`` are their defaults.  ``parse`` turns a set of
values into the configuration that runs, or the reason it cannot: the node,
the engine and tune call it once per candidate set.  ``load_params_file`` is
the one reader of a ``--params-file``.  No ROS imports here.
"""
import math
import re
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import yaml

from sma_control.core.controller_kinds import (AnyConfig, FILE_FEEDFORWARD, KINDS, kind_of,
                                               REGISTRY, validate_any_config)
from sma_control.core.bounds import FORCE_LIMIT
from sma_control.core.kind_schema import option_rows, ParamRow
from sma_control.core.supervisor import SupervisorConfig, validate_supervisor_config
from sma_control.core.wire_model import parameter_number as _number

#: the node's own limits (the supervisor's, defaults: SupervisorConfig's fields) and the
#: rated current
NODE_ROWS: Tuple[ParamRow, ...] = option_rows(SupervisorConfig, {
    'reference_limits': dict(
        meaning='[min, max]; a reference outside is clamped (WARN)',
        constraints=f'min < max, within [-{FORCE_LIMIT:g}, {FORCE_LIMIT:g}]',
        element_type=float, unit='N'),
    'force_timeout': dict(
        meaning='no finite force sample for this long -> 0 A and ERROR',
        value_range=(1e-3, 3600.0), unit='s'),
    'heating_fraction': dict(
        meaning='heating without effect: the watch runs while current_command is at or '
        'above this fraction of current_limits max', value_range=(0.01, 1.0)),
    'heating_timeout': dict(
        meaning='heating without effect: a high command this long while the force, short of '
        'the reference, rises less than heating_min_rise -> WARN',
        value_range=(0.1, 3600.0), unit='s'),
    'heating_min_rise': dict(
        meaning='heating without effect: the force rise that restarts the watch',
        value_range=(0.001, 1000.0), unit='N'),
    'sample_period_tolerance': dict(
        meaning='the period of the force stamps (median of the last 21 intervals) may be '
        'this fraction off model.sample_time before WARN (a kind with a sample time: '
        'hysteresis, pi)', constraints='0 < tolerance < sample_period_limit',
        value_range=(0.0, 100.0)),
    'sample_period_limit': dict(
        meaning='beyond this fraction off model.sample_time: 0 A and ERROR until the period '
        'is back within it', constraints='> sample_period_tolerance',
        value_range=(0.0, 100.0)),
    'hunting_fraction': dict(
        meaning='hunting: while the reference is still, a current_command swinging more than '
        'this fraction of current_limits max p-p in each half of hunting_window, the force '
        'crossing the reference back and forth -> WARN', value_range=(0.01, 1.0)),
    'hunting_window': dict(
        meaning='hunting: the window of a still reference the swing is measured over (after '
        'half a window of the step\'s transient)',
        value_range=(0.1, 3600.0), unit='s'),
}) + (ParamRow('max_current', 0.4, 'rated current of the wire; caps current_limits',
               value_range=(0.0, 10.0), unit='A'),)

#: parameters the node declares read-only (set at start)
READ_ONLY = ('max_current',)


def _merged(name: str, rows: List[Tuple[str, ParamRow]]) -> ParamRow:
    """
    Return one row for a name several kinds declare (the first kind's default and type).

    A meaning (or constraint) every kind shares is said once; otherwise each
    kind's is said after its name (``tvp: ...; hysteresis: ...``), except
    the constraint of a name only one kind has.
    """
    first = rows[0][1]
    everyone = len(rows) == len(KINDS)

    def said(attr: str, tag_one: bool) -> str:
        groups: Dict[str, List[str]] = {}      # text -> the kinds that say it
        for kind, row in rows:
            if getattr(row, attr):
                groups.setdefault(getattr(row, attr), []).append(kind)
        if not groups:
            return ''
        if len(groups) == 1 and (everyone or (len(rows) == 1 and not tag_one)):
            return next(iter(groups))
        return '; '.join(f"{', '.join(kinds)}: {text}" for text, kinds in groups.items())

    if name == 'model.kind':
        return replace(first, meaning='model and law: ' + '; '.join(
            row.meaning for _, row in rows), constraints=' | '.join(KINDS), required=False)
    ranges = [row.value_range for _, row in rows if row.value_range is not None]
    # the meaning says whose a name is; a rule of one kind's name needs no tag
    return replace(first, meaning=said('meaning', True), constraints=said('constraints', False),
                   value_range=ranges[0] if ranges else None,
                   required=all(row.required for _, row in rows))


def law_rows() -> Tuple[ParamRow, ...]:
    """Return one row per law parameter of any kind: model entries, common, options."""
    by_name: Dict[str, List[Tuple[str, ParamRow]]] = {}
    for kind in REGISTRY.values():
        for row in kind.rows():
            by_name.setdefault(row.name, []).append((kind.name, row))
    return tuple(_merged(name, rows) for name, rows in by_name.items())


def controller_rows() -> Tuple[ParamRow, ...]:
    """Return every parameter of the ``controller`` node: the law's of every kind, its own."""
    return law_rows() + NODE_ROWS


#: the law parameters' defaults (a name several kinds share: the first kind's, tvp)
DEFAULTS: Dict[str, Any] = {row.name: row.default for row in law_rows()}

#: the node's own parameters' defaults (not part of a law's config)
NODE_DEFAULTS: Dict[str, Any] = {row.name: row.default for row in NODE_ROWS}


@dataclass(frozen=True)
class ControllerParameters:
    """What a valid controller parameter set runs: the law, the supervisor's limits."""

    law: AnyConfig
    limits: SupervisorConfig
    max_current: float     # A, the rated current


def law_options(model_fit: str) -> Dict[str, Any]:
    """
    Return every option of the law of identify's ``model_fit`` (tvp, linear, hysteresis).

    ``feedforward`` as identify writes it for the fit, the ``model.kind``'s
    own options at their defaults: a file or an ``apply_to`` push carries
    them all, so the law that runs is the written one, whatever ran before.
    """
    kind = 'tvp' if model_fit == 'linear' else model_fit
    return {'feedforward': FILE_FEEDFORWARD[model_fit],
            **{name: DEFAULTS[name] for name in kind_of(kind).options}}


def law_entries(kind: str) -> Tuple[str, ...]:
    """
    Return the names of a whole law of ``model.kind`` ``kind``: model, poles, options.

    Every parameter file the package ships or writes holds them all
    (``model.kind`` first); the controller applies a file that arrives one
    entry at a time (``ros2 param load``) only once all of them are there.
    """
    return kind_of(kind).law_names()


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
    args = {'current_limits': tuple(_number(c) for c in v['current_limits']),
            'error_deadband': _number(v['error_deadband']), 'feedforward': v['feedforward']}
    if kind.model is not None:       # a kind without a model (pi) has no poles either
        args['model'] = kind.model.from_parameters(v)
        args['poles'] = tuple(_number(p) for p in v['poles'])
    # an option's config field is its name without a 'model.' prefix
    args.update({name.rsplit('.', 1)[-1]: _option(v[name]) for name in kind.options})
    return kind.config(**args)


def parse_law(values: Mapping[str, Any],
              defaults: Mapping[str, Any] = DEFAULTS) -> Union[AnyConfig, str]:
    """
    Return the law configuration of ``values`` (either kind), or why it cannot run.

    The kind, the entries its model cannot do without (a hysteresis model's
    have no usable default), the model and the law's options; the node's own
    limits are ``parse``'s.  Missing names: ``defaults``.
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
    return validate_any_config(config) or config


def parse(values: Mapping[str, Any]) -> Union[ControllerParameters, str]:
    """
    Return what the controller's parameter set ``values`` runs, or why it cannot.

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
    config = parse_law(values)
    if isinstance(config, str):
        return config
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
    reason = kind_of(config.kind).range_check(config, supervisor.reference_limits)
    return reason or ControllerParameters(config, supervisor, max_current)


def validate_model_parameters(values: Mapping[str, Any],
                              defaults: Mapping[str, Any] = DEFAULTS) -> Optional[str]:
    """Return why the law's parameters in ``values`` cannot run, or None (``parse_law``)."""
    result = parse_law(values, defaults)
    return result if isinstance(result, str) else None


def validate_parameters(values: Mapping[str, Any]) -> Optional[str]:
    """Return why the controller's parameter set ``values`` cannot run, or None (``parse``)."""
    result = parse(values)
    return result if isinstance(result, str) else None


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


class ParamsFileError(ValueError):
    """A controller parameter file that cannot be read, names no parameter, or cannot run."""


def read_controller_file(path, check: bool = False, node_name: str = 'controller',
                         namespace: str = '/') -> Dict[str, Any]:
    """
    Return the controller parameters a params file gives ``namespace/node_name``: the one reader.

    ``load_params_file`` reads it; a name the controller does not declare is
    refused (as the node refuses it); ``check``: the set, over the defaults,
    must also pass ``parse`` (the controller's own validation).  Raises
    :class:`ParamsFileError` naming the file.
    """
    try:
        values = load_params_file(path, node_name, namespace)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ParamsFileError(f'cannot read controller parameters {path}: {exc}') from exc
    declared = {row.name for row in controller_rows()}
    unknown = sorted(set(values) - declared - {'use_sim_time'})
    if unknown:
        raise ParamsFileError(f'{path}: {unknown} are not controller parameters')
    if check:
        parsed = parse(values)
        if isinstance(parsed, str):
            raise ParamsFileError(f"{path} fails the controller's validation: {parsed}")
    return values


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
