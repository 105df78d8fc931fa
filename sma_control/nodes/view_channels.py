"""
The channels ``view`` serves: one per loop topic, JSON with a JSON schema.

A channel mirrors its ROS message field by field (``/force`` has
``wrench.force.z``, ``/reference`` has ``data``), so a Foxglove message path
such as ``/force.wrench.force.z`` means the same on a bag opened directly and
on the live view.  The one exception is the controller's ``~/state``: a bag
holds it as a bare ``data[14]`` array, the view serves it as an object with
one member per ``STATE_FIELDS`` name (``/controller/state.kp``), which is
why it is worth a server.  JSON has no NaN: a value that is NaN or infinite
on the ROS side (a state field not computed on that sample) is ``null``.

Channel names are the ROS topic names relative to the view's namespace,
with a leading slash (``/force`` whether the loop runs in ``/`` or in
``/left_wire``), so one layout serves every wire.
"""
from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64, Float64MultiArray

from sma_control.core.supervisor import STATE_FIELDS
from sma_control.rosutil import topics

Converter = Callable[[Any], Dict[str, Any]]

_NUMBER = {'type': ['number', 'null']}
_TIME = {'type': 'object', 'properties': {'sec': {'type': 'integer'},
                                          'nanosec': {'type': 'integer'}}}
_HEADER = {'type': 'object', 'properties': {'stamp': _TIME, 'frame_id': {'type': 'string'}}}
_VECTOR = {'type': 'object', 'properties': {axis: _NUMBER for axis in 'xyz'}}


def number(value: float):
    """Return ``value`` as JSON can carry it: a float, or None for NaN and infinities."""
    value = float(value)
    return value if math.isfinite(value) else None


def _header(header) -> Dict[str, Any]:
    return {'stamp': {'sec': header.stamp.sec, 'nanosec': header.stamp.nanosec},
            'frame_id': header.frame_id}


def _vector(v) -> Dict[str, Any]:
    return {'x': number(v.x), 'y': number(v.y), 'z': number(v.z)}


def wrench_json(msg: WrenchStamped) -> Dict[str, Any]:
    """Return a ``force`` sample as its ROS fields."""
    return {'header': _header(msg.header),
            'wrench': {'force': _vector(msg.wrench.force), 'torque': _vector(msg.wrench.torque)}}


def float64_json(msg: Float64) -> Dict[str, Any]:
    """Return a ``std_msgs/Float64`` as ``{'data': value}``."""
    return {'data': number(msg.data)}


def state_json(msg: Float64MultiArray) -> Dict[str, Any]:
    """Return a ``~/state`` row as ``{field name: value}`` (STATE_FIELDS)."""
    return {name: number(v) for name, v in zip(STATE_FIELDS, msg.data)}


def diagnostics_json(msg: DiagnosticArray) -> Dict[str, Any]:
    """Return a DiagnosticArray as its ROS fields (``level`` as a number)."""
    return {'header': _header(msg.header),
            'status': [{'level': s.level[0] if isinstance(s.level, bytes) else int(s.level),
                        'name': s.name, 'message': s.message, 'hardware_id': s.hardware_id,
                        'values': [{'key': kv.key, 'value': kv.value} for kv in s.values]}
                       for s in msg.status]}


_FLOAT_SCHEMA = {'type': 'object', 'properties': {'data': _NUMBER}}
_WRENCH_SCHEMA = {'type': 'object', 'properties': {
    'header': _HEADER,
    'wrench': {'type': 'object', 'properties': {'force': _VECTOR, 'torque': _VECTOR}}}}
_STATE_SCHEMA = {'type': 'object', 'properties': {name: _NUMBER for name in STATE_FIELDS}}
_KEY_VALUE = {'type': 'object', 'properties': {'key': {'type': 'string'},
                                               'value': {'type': 'string'}}}
_DIAGNOSTICS_SCHEMA = {'type': 'object', 'properties': {
    'header': _HEADER,
    'status': {'type': 'array', 'items': {'type': 'object', 'properties': {
        'level': {'type': 'integer'}, 'name': {'type': 'string'},
        'message': {'type': 'string'}, 'hardware_id': {'type': 'string'},
        'values': {'type': 'array', 'items': _KEY_VALUE}}}}}}


@dataclass(frozen=True)
class ViewChannel:
    """One loop topic as the view serves it."""

    ros_topic: str          # as a node of the loop's namespace names it (relative or absolute)
    msg_type: type
    schema_name: str
    schema: Dict[str, Any]
    convert: Converter

    @property
    def channel(self) -> str:
        """Return the channel's name: the topic relative to the namespace, with a slash."""
        return '/' + self.ros_topic.lstrip('/')


#: the controller's ``~/state`` as another node of its namespace names it
STATE_TOPIC = 'controller/' + topics.STATE[2:]

#: every channel the view serves, in the order it advertises them
CHANNELS: Tuple[ViewChannel, ...] = (
    ViewChannel(topics.FORCE, WrenchStamped, 'geometry_msgs/msg/WrenchStamped',
                _WRENCH_SCHEMA, wrench_json),
    ViewChannel(topics.REFERENCE, Float64, 'std_msgs/msg/Float64', _FLOAT_SCHEMA, float64_json),
    ViewChannel(topics.CURRENT_COMMAND, Float64, 'std_msgs/msg/Float64', _FLOAT_SCHEMA,
                float64_json),
    ViewChannel(topics.CURRENT, Float64, 'std_msgs/msg/Float64', _FLOAT_SCHEMA, float64_json),
    ViewChannel(STATE_TOPIC, Float64MultiArray, 'sma_control/ControllerState', _STATE_SCHEMA,
                state_json),
    ViewChannel(topics.DIAGNOSTICS, DiagnosticArray, 'diagnostic_msgs/msg/DiagnosticArray',
                _DIAGNOSTICS_SCHEMA, diagnostics_json),
)


def schema_paths(schema: Dict[str, Any], prefix: str = '') -> Tuple[str, ...]:
    """Return every leaf path of a channel's schema (``wrench.force.z``; arrays as ``[]``)."""
    kind = schema.get('type')
    if kind == 'object':
        out: Tuple[str, ...] = ()
        for name, sub in schema.get('properties', {}).items():
            out += schema_paths(sub, f'{prefix}.{name}' if prefix else name)
        return out
    if kind == 'array':
        return schema_paths(schema['items'], prefix + '[]')
    return (prefix,)
