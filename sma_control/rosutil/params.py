"""
Declarative, validated ROS parameters.

A node lists its parameters once as :class:`ParamSpec` rows.  ``ParameterSet``
declares them with descriptors (description, range, read-only), keeps the
current values, and accepts a change (``ros2 param set``, a params file, an
atomic set of many) only if the node's ``validate`` function accepts the
whole candidate set: an invalid set is refused with its reason and changes
nothing.  The node rebuilds its pure-python configuration in ``apply``.

At start, an integer override for a double parameter
(``-p current_gain:=8190``) is taken as that double; after the node's last
``ParameterSet`` is declared, an override (``-p``, or a ``--params-file``
entry under a key rcl applies to this node) naming a parameter the node does
not declare is refused with the nearest declared name, so a typo never runs
silently on a default.  Both read the overrides through public rclpy API: a
node with a ``ParameterSet`` is created with ``node_options()``.
"""
from dataclasses import dataclass
import difflib
import weakref
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange,
                                ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from sma_control.rosutil.cli import executable_name
from sma_control.rosutil.errors import ConfigurationError

Values = Dict[str, Any]
Validator = Callable[[Values], Optional[str]]

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (its type is the parameter's type), documentation."""

    name: str
    default: Any
    description: str
    read_only: bool = False
    value_range: Optional[Tuple[float, float]] = None
    constraints: str = ''
    element_type: Optional[type] = None  # for an empty array default
    unit: str = ''                       # SI unit ('' for a number without one, a name)

    def parameter_type(self) -> int:
        """Return the rcl ParameterType of this parameter."""
        if isinstance(self.default, (list, tuple)):
            elem = self.element_type or type(self.default[0])
            return _ARRAY_TYPES[elem]
        return _TYPES[type(self.default)]

    def declared_default(self) -> Any:
        """
        Return what to declare the parameter with: its default, or its type if unset.

        rclpy types a bare ``[]`` as a byte array: an empty array default is
        declared with its array type instead, and ``ParameterSet`` then gives
        it the empty value of that type if no params file or ``-p`` did.
        """
        if isinstance(self.default, (list, tuple)) and not self.default:
            return Parameter.Type(self.parameter_type())
        return self.default

    def descriptor(self) -> ParameterDescriptor:
        """Build the ParameterDescriptor users see with ``ros2 param describe``."""
        desc = ParameterDescriptor(
            name=self.name,
            type=self.parameter_type(),
            description=self.description + (f' [{self.unit}]' if self.unit else ''),
            read_only=self.read_only,
            additional_constraints=self.constraints,
        )
        if self.value_range is not None:
            lo, hi = self.value_range
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
            elif isinstance(self.default, float):
                desc.floating_point_range = [
                    FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        return desc


def _plain(value: Any) -> Any:
    """Turn rclpy array values (array.array, tuples) into lists."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return list(value)
    except TypeError:
        return value


#: rclpy's own clock-source parameter: settable at start only (see ParameterSet)
USE_SIM_TIME = 'use_sim_time'


#: parameters rclpy declares by itself (the clock source, the type description
#: service, per-topic QoS overrides): neither taken nor refused here
_RCLPY_OWNED = (USE_SIM_TIME, 'start_type_description_service')
_RCLPY_PREFIXES = ('qos_overrides.',)


def node_options(**kwargs: Any) -> Dict[str, Any]:
    """
    Return the keyword arguments for ``Node.__init__`` of a node with a ``ParameterSet``.

    ``automatically_declare_parameters_from_overrides``: rclpy declares every
    override (``-p``, a ``--params-file`` entry under a key rcl applies to
    this node, ``parameter_overrides=``) at creation, with its own matching
    of names, namespaces and wildcards, so that ``ParameterSet`` reads them
    through public API (``list_parameters``, ``get_parameter``) and
    redeclares each with its descriptor.
    """
    return {'automatically_declare_parameters_from_overrides': True, **kwargs}


#: what rclpy says when an override has no type (an empty list: ``-p name:=[]``)
_UNTYPED = 'PARAMETER_NOT_SET'
#: the reason a user reads for it
EMPTY_LIST_REASON = ('an empty list (-p name:=[] or name: [] in a params file) has no type in '
                     'ROS 2, so no node can declare it: leave the parameter out for its '
                     'default, or give at least one element')


def create_node(node_class: Callable[..., Node], *args: Any, **kwargs: Any) -> Node:
    """
    Call ``node_class(*args, **kwargs)``; an untyped override is a ConfigurationError.

    With ``node_options()`` rclpy declares every override when the node is
    created, and an empty list has no type it could be declared with: rclpy
    raises ValueError there, before any ``ParameterSet`` can say which
    parameter.  This turns that into the package's one-line refusal.
    """
    try:
        return node_class(*args, **kwargs)
    except ValueError as exc:
        if _UNTYPED in str(exc):
            raise ConfigurationError(f'invalid parameters: {EMPTY_LIST_REASON}') from None
        raise


class _Overrides:
    """The overrides rclpy declared at a node's creation, until a ParameterSet takes them."""

    def __init__(self, node: Node) -> None:
        names = node.list_parameters([], 0).names
        self.left: Dict[str, Parameter] = {
            name: node.get_parameter(name) for name in names
            if name not in _RCLPY_OWNED and not name.startswith(_RCLPY_PREFIXES)}

    def take(self, node: Node, name: str) -> Optional[Parameter]:
        """Undeclare the override ``name`` (so it is declared with its spec); return it."""
        given = self.left.pop(name, None)
        if given is not None:
            node.undeclare_parameter(name)
        return given


_OVERRIDES: 'weakref.WeakKeyDictionary[Node, _Overrides]' = weakref.WeakKeyDictionary()


def _overrides(node: Node) -> _Overrides:
    """Return ``node``'s overrides (read once, before its first ParameterSet declares)."""
    if node not in _OVERRIDES:
        _OVERRIDES[node] = _Overrides(node)
    return _OVERRIDES[node]


def _as_double(spec: ParamSpec, given: Optional[Parameter]) -> Optional[Any]:
    """Return an integer override of a double (array) parameter as that double, else None."""
    if given is None:
        return None
    wanted = spec.parameter_type()
    if wanted == ParameterType.PARAMETER_DOUBLE and given.type_ == Parameter.Type.INTEGER:
        return float(given.value)
    if (wanted == ParameterType.PARAMETER_DOUBLE_ARRAY
            and given.type_ == Parameter.Type.INTEGER_ARRAY):
        return [float(v) for v in given.value]
    return None


def nearest_name(name: str, known: Iterable[str]) -> Optional[str]:
    """Return the declared name closest to ``name`` (also by its last dotted part), or None."""
    best, score = None, 0.0
    for candidate in sorted(known):
        ratio = max(difflib.SequenceMatcher(None, name, candidate).ratio(),
                    difflib.SequenceMatcher(None, name, candidate.rsplit('.', 1)[-1]).ratio())
        if ratio > score:
            best, score = candidate, ratio
    return best if score >= 0.6 else None


def unknown_parameters(node: Node) -> List[str]:
    """Return one message per override naming a parameter ``node`` does not declare."""
    declared = [n for n in node.list_parameters([], 0).names if n not in _overrides(node).left]
    messages = []
    for name in sorted(_overrides(node).left):
        near = nearest_name(name, declared)
        messages.append(f'unknown parameter {name!r}'
                        + (f' (did you mean {near!r}?)' if near else ''))
    return messages


def refuse_unknown_parameters(node: Node) -> None:
    """Raise ConfigurationError if an override names a parameter ``node`` does not declare."""
    messages = unknown_parameters(node)
    if messages:
        raise ConfigurationError(
            '; '.join(messages) + f"; '{executable_name()} --help' lists the parameters")


class ParameterSet:
    """
    Declare ``specs`` on ``node`` and guard every change with ``validate``.

    ``last``: no other parameters follow on this node, so overrides naming
    an undeclared parameter are refused here, before ``validate`` and
    ``apply`` and before the node does anything else (False for a node that
    declares a second set later; that set checks).
    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec], validate: Validator,
                 apply: Callable[[Values], None], last: bool = True) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._validate = validate
        self._apply = apply
        overrides = _overrides(node)
        rows, doubles = [], []
        for spec in specs:
            as_double = _as_double(spec, overrides.take(node, spec.name))
            if as_double is None:     # rclpy applies the override, type-checked
                rows.append((spec.name, spec.declared_default(), spec.descriptor()))
            else:
                doubles.append((spec.name, as_double, spec.descriptor()))
        try:
            declared = node.declare_parameters('', rows)
            declared += node.declare_parameters('', doubles, ignore_override=True)
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            # e.g. '-p offset:=7' for a double: a message, not a traceback
            raise ConfigurationError(f'invalid parameters: {exc}') from exc
        unset = [Parameter(p.name, Parameter.Type(self._specs[p.name].parameter_type()), [])
                 for p in declared if p.value is None]
        if unset:
            node.set_parameters(unset)
        self.values: Values = {p.name: _plain(p.value) if p.value is not None else []
                               for p in declared}
        if last:
            refuse_unknown_parameters(node)
        reason = validate(dict(self.values))
        if reason:
            raise ConfigurationError(f'invalid parameters: {reason}')
        apply(dict(self.values))
        node.add_on_set_parameters_callback(self._on_set)

    def names(self) -> Iterable[str]:
        """Return the declared parameter names."""
        return self._specs.keys()

    def _on_set(self, params: List[Parameter]) -> SetParametersResult:
        candidate = dict(self.values)
        for p in params:
            if p.name == USE_SIM_TIME and p.value != self._node.get_parameter(p.name).value:
                reason = (f'{USE_SIM_TIME} is fixed at start (-p {USE_SIM_TIME}:=true): '
                          f'switching the clock of a running node would stall its timers '
                          f'and watchdog')
                self._node.get_logger().warning(f'parameter change refused: {reason}')
                return SetParametersResult(successful=False, reason=reason)
            if p.name not in self._specs:
                continue  # other rclpy-owned parameters
            spec = self._specs[p.name]
            if spec.read_only:
                return SetParametersResult(
                    successful=False, reason=f'{p.name} is read-only')
            candidate[p.name] = _plain(p.value)
        reason = self._validate(candidate)
        if reason:
            self._node.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        self.values = candidate
        self._apply(dict(candidate))
        return SetParametersResult(successful=True)
