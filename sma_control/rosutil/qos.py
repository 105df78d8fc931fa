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
from typing import Dict, Sequence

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


def matching_qos(offered: Sequence[QoSProfile], depth: int = SENSOR_QOS.depth) -> QoSProfile:
    """
    Return a subscription QoS every one of the ``offered`` publisher profiles serves.

    As ``ros2 bag record`` chooses: RELIABLE only if every publisher is
    reliable (a reliable reader gets nothing from a best-effort writer),
    TRANSIENT_LOCAL only if every publisher keeps its history for late
    joiners; KEEP_LAST ``depth`` either way.
    """
    reliable = bool(offered) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def _duration(d) -> Dict[str, int]:
    sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(q: QoSProfile) -> Dict[str, object]:
    """Return ``q`` as rosbag2 (metadata version 9) stores an offered QoS profile."""
    return {
        'history': q.history.name.lower(),
        'depth': int(q.depth),
        'reliability': q.reliability.name.lower(),
        'durability': q.durability.name.lower(),
        'deadline': _duration(q.deadline),
        'lifespan': _duration(q.lifespan),
        'liveliness': q.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(q.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(q.avoid_ros_namespace_conventions),
    }
