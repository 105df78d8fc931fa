"""
A minimal diagnostic updater: diagnostic_updater is not on the package index.

The node sets a level, a message and key-value details whenever its state
changes; the publisher sends them on ``/diagnostics`` at ``period`` and at
once on every change of level, so a fault is never hidden for a period.
A node whose details change every sample gives a ``values`` function
instead: it is called only when a status is sent, not at every update.
"""
from typing import Callable, Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from sma_control.rosutil.qos import DIAGNOSTICS_QOS

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

_LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}

#: ``ros2 topic echo`` cuts a string after this many characters by default: a status
#: message stays within it, and long texts (a rig's identity, an error) go into values
MESSAGE_LIMIT = 128


class DiagnosticsPublisher:
    """Publish one DiagnosticStatus for a node on /diagnostics."""

    def __init__(self, node: Node, hardware_id: str = '', period: float = 1.0,
                 values: Optional[Callable[[], Dict[str, object]]] = None) -> None:
        self._node = node
        self._values = values
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._name = f'{node.get_namespace().rstrip("/")}/{node.get_name()}'.lstrip('/')
        self._hardware_id = hardware_id
        self.level: bytes = OK
        self.message = 'starting'
        self.values: Dict[str, str] = {}
        self._timer = node.create_timer(period, self.publish)

    def set(self, level: bytes, message: str,
            values: Optional[Dict[str, object]] = None) -> None:
        """Record the current status; publish immediately if the level changed."""
        changed = level != self.level or message != self.message
        self.level = level
        self.message = message
        if values:
            self.values.update({k: str(v) for k, v in values.items()})
        if changed:
            self.publish()

    def update_values(self, **values: object) -> None:
        """Update key-value details without changing the level."""
        self.values.update({k: str(v) for k, v in values.items()})

    def publish(self) -> None:
        """Send the current status now."""
        if self._values is not None:
            self.values.update({k: str(v) for k, v in self._values().items()})
        status = DiagnosticStatus()
        status.level = self.level
        status.name = self._name
        status.message = self.message
        status.hardware_id = self._hardware_id
        status.values = [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)

    @staticmethod
    def level_name(level: bytes) -> str:
        """Return 'OK', 'WARN', 'ERROR' or 'STALE'."""
        return _LEVEL_NAMES.get(level, str(level))
