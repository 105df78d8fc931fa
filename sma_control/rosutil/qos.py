"""
QoS profiles shared by every node of the package.

Sensor and command topics are RELIABLE / VOLATILE / KEEP_LAST: a reliable
publisher is received by both reliable and best-effort subscribers, so a
default ``ros2 topic echo`` or ``ros2 bag record`` sees every sample, and on
one machine a 20 Hz-1 kHz stream costs nothing extra for reliability.

Depth: a reader whose process is descheduled for longer than ``depth``
samples loses the oldest ones.  At 1 kHz on a loaded 2-core machine, stalls
of tens to hundreds of milliseconds are common: in 45 s soaks of the closed
loop (test/test_reliability_soak.py, A/B alternated) depth 10 lost 1.2 % and
2.0 % of the force samples, depth 500 none.  500 is
half a second at 1 kHz, the default watchdog time of the rig and the
controller, so a node that falls behind by less than its watchdog loses
nothing.  It costs memory only (500 small messages) and changes no latency.
"""
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)

#: force, current, current_command, reference, ~/state
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=500,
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
