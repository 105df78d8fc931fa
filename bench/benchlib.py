"""
What every benchmark script shares: the machine line, percentiles, tables.

Benchmarks start the *installed* executables through
``sma_control.rosutil.node_process`` (the same ament-index lookup as
``ros2 run``, shared with the tests, beside the process counters
``cpu_seconds`` and ``rss_bytes``), so the figures are those of what a
user runs.  Nothing here is timed by a test: scripts print.
"""
import datetime
import os
import platform
from typing import Dict, List, Optional, Sequence

import numpy as np
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.join(REPO, 'bench')

# Same isolation as the tests: loopback discovery, a domain of our own unless given.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))


def machine() -> Dict[str, str]:
    """CPU model, cores, Python, rclpy and the date, for the head of every table."""
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        from importlib.metadata import version
        rclpy_version = version('ros-rclpy')
    except Exception:  # noqa: B902 - report, never fail, on a missing distribution
        rclpy_version = 'unknown'
    return {
        'cpu': cpu,
        'cores': str(os.cpu_count()),
        'python': platform.python_version(),
        'rclpy': rclpy_version,
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'date': datetime.datetime.now().strftime('%Y-%m-%d %H:%M'),
    }


def print_machine() -> None:
    """Print the machine line."""
    m = machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
          f"rclpy {m['rclpy']}, {m['rmw']}, {m['date']}")


def percentiles(values_ns: Sequence[int]) -> Dict[str, float]:
    """Return p50, p99 and max of nanosecond values, in milliseconds."""
    if len(values_ns) == 0:
        return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan')}
    a = np.asarray(values_ns, dtype=float) / 1e6
    return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
            'max': float(np.max(a))}


def table(header: Sequence[str], rows: List[Sequence[object]]) -> str:
    """Format rows as a Markdown table, so that the output pastes into bench/README.md."""
    def cell(v: object) -> str:
        if isinstance(v, float):
            return f'{v:.3g}' if abs(v) < 1e4 else f'{v:.0f}'
        return str(v)
    lines = ['| ' + ' | '.join(header) + ' |',
             '|' + '|'.join('---' for _ in header) + '|']
    lines += ['| ' + ' | '.join(cell(v) for v in row) + ' |' for row in rows]
    return '\n'.join(lines)


def median_ratio(a: Sequence[float], b: Sequence[float]) -> Optional[float]:
    """Median of the pairwise ratios a[i]/b[i] (paired runs), or None."""
    pairs = [x / y for x, y in zip(a, b) if y > 0 and np.isfinite(x) and np.isfinite(y)]
    return float(np.median(pairs)) if pairs else None


class RigProbe:
    """Force stamps [ns] and the latest diagnostic values of one rig node, as received."""

    def __init__(self, node, rig_name: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from sma_control.rosutil.qos import SENSOR_QOS

        self.stamps: List[int] = []
        self.diag: Dict[str, str] = {}
        self._rig_name = rig_name
        node.create_subscription(WrenchStamped, 'force', self._on_force, SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_force(self, msg) -> None:
        self.stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name.endswith(self._rig_name):
                self.diag.update({kv.key: kv.value for kv in status.values})


def parse_overrides(items: Sequence[str]) -> Dict[str, object]:
    """Turn ``NAME:=VALUE`` items into parameters (values read as YAML, as ROS reads them)."""
    out = {}
    for item in items:
        name, sep, value = item.partition(':=')
        if not sep:
            raise SystemExit(f'-p needs NAME:=VALUE, got {item!r}')
        out[name] = yaml.safe_load(value)
    return out
