"""
CPU cost of one control sample, in process: the core law and the node's force callback.

What the controller adds to the middleware's latency is the work of its
force callback; this measures it directly (best of 5 loops of ``--n``
calls), next to the echo node's callback (bench/echo_node.py: republish the
value, no computation), so the difference is what the control law, the
safety checks and the ``~/state`` message cost.  Publishers are real rclpy
publishers with no subscriber.  End-to-end latency over DDS is
bench/bench_latency.py.

    python bench/bench_controller_callback.py [--n 20000] [--cpu]

``--cpu`` times with this thread's CPU clock instead of the wall clock: on a
machine shared with other jobs the time slices they take are not counted,
so before/after comparisons stay meaningful under load.
"""
import argparse
import time
from typing import Callable, List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first
import rclpy
from echo_node import EchoNode
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64

from sma_control.core.controller import GainScheduledPI
from sma_control.core.parameters import config_from_parameters
from sma_control.nodes.controller_node import ControllerNode

LINEAR = {'model.a1': [-0.9656], 'model.b1': 0.0284, 'model.force_scale': 8.87501825,
          'model.current_scale': 0.4, 'model.input': 'current'}


def best_time(call: Callable[[], None], n: int, repeats: int = 5,
              clock: Callable[[], float] = time.perf_counter) -> float:
    """Return the best mean time of one ``call`` [us] over ``repeats`` loops of ``n``."""
    best = float('inf')
    for _ in range(repeats):
        start = clock()
        for _ in range(n):
            call()
        best = min(best, (clock() - start) / n)
    return best * 1e6


def main(argv: Optional[List[str]] = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, default=20000, help='calls per timing loop')
    parser.add_argument('--cpu', action='store_true',
                        help="time with the thread's CPU clock (shared, loaded machines)")
    args = parser.parse_args(argv)
    clock = time.thread_time if args.cpu else time.perf_counter
    print('machine: ' + ', '.join(f'{k} {v}' for k, v in benchlib.machine().items()))
    rows = []
    for name, values in (('core step, paper TVP (current_squared)', {}),
                         ('core step, paper TVP + feedforward', {'feedforward': True}),
                         ('core step, paper linear', LINEAR)):
        pi = GainScheduledPI(config_from_parameters(values))
        rows.append((name, best_time(lambda: pi.step(5.0, 6.0), args.n, clock=clock)))
    rclpy.init()
    try:
        controller, echo = ControllerNode(), EchoNode()
        controller._on_reference(Float64(data=6.0))
        msg = WrenchStamped()
        msg.wrench.force.z = 5.0
        rows.append(('controller node force callback (incl. ~/state)',
                     best_time(lambda: controller._on_force(msg), args.n, clock=clock)))
        rows.append(('echo node force callback',
                     best_time(lambda: echo._on_force(msg), args.n, clock=clock)))
        controller.destroy_node()
        echo.destroy_node()
    finally:
        rclpy.shutdown()
    print('\n| what | us per sample |\n|---|---|')
    for name, us in rows:
        print(f'| {name} | {us:.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
