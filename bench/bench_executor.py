"""
What the executor costs per force sample: SingleThreadedExecutor against EventsExecutor.

One process holds the node under test (the ``controller`` with its
defaults and a 6 N reference, or ``bench/echo_node.py``) in the executor
being measured, and a feeder node outside any executor that publishes one
stamped force sample at a time over DDS and spins the executor until the
node has answered it.  Per sample that is the whole receive path: the
middleware's delivery, the executor's wake-up and dispatch, the callback
and its publishes.  Printed per (node, executor): the process CPU per
sample (every thread: DDS and the executor) and the round trip's p50 and
p99.  The four combinations run in turn, ``--reps`` times, so a drift of
the machine's load touches all of them alike; the table gives the medians
over the repetitions and the spread (min-max) of the p50.

    python bench/bench_executor.py [--samples 2000] [--reps 3]

End-to-end across processes (the latency a rig sees): ``bench_latency.py
--nodes controller@events controller@single``.
"""
import argparse
import statistics
import time
from typing import Callable, Dict, List, Optional, Tuple

import benchlib  # noqa: I100 - sets the DDS domain first
from echo_node import EchoNode
from geometry_msgs.msg import WrenchStamped
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64

from sma_control.nodes.controller_node import ControllerNode
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import EXECUTORS

REFERENCE = 6.0     # N, inside the controller's default reference_limits


class CountingEcho(EchoNode):
    """The echo node, counting the samples it answered."""

    def __init__(self) -> None:
        super().__init__()
        self.answered = 0

    def _on_force(self, msg: WrenchStamped) -> None:
        self.answered += 1
        super()._on_force(msg)


def _node(kind: str) -> Tuple[Node, Callable[[], int]]:
    """Return the node under test and a count of the samples it answered."""
    if kind == 'echo':
        echo = CountingEcho()
        return echo, lambda: echo.answered
    controller = ControllerNode()
    return controller, lambda: controller._supervisor.counts['samples']


def run(kind: str, executor: str, samples: int) -> Tuple[float, float, float]:
    """Return (CPU us per sample, p50 us, p99 us) of ``samples`` round trips."""
    rclpy.init()
    try:
        node, answered = _node(kind)
        feeder = Node('feeder')
        force = feeder.create_publisher(WrenchStamped, 'force', SENSOR_QOS)
        reference = feeder.create_publisher(Float64, 'reference', SENSOR_QOS)
        spinner = EXECUTORS[executor]()
        spinner.add_node(node)
        end = time.monotonic() + 30.0
        while (force.get_subscription_count() == 0 or reference.get_subscription_count() == 0) \
                and time.monotonic() < end:
            spinner.spin_once(timeout_sec=0.05)
        for _ in range(10):
            spinner.spin_once(timeout_sec=0.02)
        reference.publish(Float64(data=REFERENCE))
        for _ in range(10):
            spinner.spin_once(timeout_sec=0.02)
        msg = WrenchStamped()
        msg.wrench.force.z = 5.0
        trips: List[float] = []
        cpu0 = time.process_time()
        for _ in range(samples):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
            before = answered()
            start = time.perf_counter()
            force.publish(msg)
            while answered() == before:
                spinner.spin_once(timeout_sec=0.05)
            trips.append(time.perf_counter() - start)
        cpu = (time.process_time() - cpu0) / samples
        stats = benchlib.percentiles([t * 1e9 for t in trips])     # ms
        return cpu * 1e6, stats['p50'] * 1e3, stats['p99'] * 1e3
    finally:
        rclpy.shutdown()


def main(argv: Optional[List[str]] = None) -> int:
    """Run every (node, executor) pair ``--reps`` times in turn and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=2000, help='round trips per run')
    parser.add_argument('--reps', type=int, default=3, help='runs of each combination')
    args = parser.parse_args(argv)
    benchlib.print_machine()
    results: Dict[Tuple[str, str], List[Tuple[float, float, float]]] = {}
    for rep in range(args.reps):
        for kind in ('controller', 'echo'):
            for executor in EXECUTORS:
                r = run(kind, executor, args.samples)
                results.setdefault((kind, executor), []).append(r)
                print(f'  rep {rep} {kind:10s} {executor:6s}: CPU {r[0]:.1f} us/sample, '
                      f'p50 {r[1]:.1f} us, p99 {r[2]:.1f} us', flush=True)
    rows = []
    for (kind, executor), runs in results.items():
        p50s = [r[1] for r in runs]
        rows.append([kind, executor, len(runs), statistics.median(r[0] for r in runs),
                     statistics.median(p50s), f'{min(p50s):.1f}-{max(p50s):.1f}',
                     statistics.median(r[2] for r in runs)])
    print()
    print(benchlib.table(['node', 'executor', 'runs', 'CPU us/sample', 'p50 us',
                          'p50 spread us', 'p99 us'], rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
