"""
QoS profiles shared by every node of the package.

Sensor and command topics are RELIABLE / VOLATILE / KEEP_LAST: a reliable
publisher is received by both reliable and best-effort subscribers, so a
default ``ros2 topic echo`` or ``ros2 bag record`` sees every sample, and on
one machine a 20 Hz-1 kHz stream costs nothing extra for reliability.
"""
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)

#: force, current, current_command, reference, ~/state
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /diagnostics (as diagnostic_updater does)
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
