"""
CPU cost of one control sample, in process: the core law and the node's force callback.

Both model kinds: the tvp rows step constant samples (the cost does not
depend on the operating point); the hysteresis rows replay the force and
reference of an in-process closed loop of the shipped flexinol_ht file on
that wire (``sma_loop.engine``, the demo's 0.05 Hz sine), because the
inverse's cost depends on the memory (branch pieces walked, turning points).

What the controller adds to the middleware's latency is the work of its
force callback; this measures it directly (best of 5 loops of ``--n``
calls), next to the echo node's callback (bench/echo_node.py: republish the
value, no computation), so the difference is what the control law, the
safety checks and the ``~/state`` message cost.  Publishers are real rclpy
publishers with no subscriber.  End-to-end latency over DDS is
bench/bench_latency.py.

    python bench/bench_controller_callback.py [--n 20000] [--cpu] [--hysteresis-file FILE]

``--cpu`` times with this thread's CPU clock instead of the wall clock: on a
machine shared with other jobs the time slices they take are not counted,
so before/after comparisons stay meaningful under load.
"""
import argparse
import itertools
import os
import time
from typing import Callable, List, Optional, Tuple

import benchlib  # noqa: I100 - sets the DDS domain first
import rclpy
from echo_node import EchoNode
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64

from sma_control.core.controller import GainScheduledPI
from sma_control.core.controller_kinds import make_controller
from sma_control.core.parameters import config_from_parameters, load_params_file
from sma_control.nodes.controller_node import ControllerNode
from sma_control.trajectories import paper_trajectories
from sma_loop.engine import LoopController, run_loop, WirePlant

#: the shipped hysteresis file the hysteresis rows run (installed share first)
HYSTERESIS_FILE = os.path.join(benchlib.REPO, 'config', 'flexinol_hysteresis.yaml')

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


def closed_loop_samples(params: dict) -> List[Tuple[float, float]]:
    """Return (force, reference) of each sample of the 0.05 Hz sine on flexinol_ht (seed 0)."""
    sine = paper_trajectories()['sine_0.05Hz']
    result = run_loop(LoopController.from_parameters(params), WirePlant('flexinol_ht', 0),
                      sine.waveform, sine.duration)
    return list(zip(result.trace.force, result.trace.reference))


def replay_time(step: Callable[[float, float], None], samples, n: int,
                clock: Callable[[], float] = time.perf_counter) -> float:
    """Return the best mean time [us] of ``step`` over ``n`` replayed samples (5 loops)."""
    feed = itertools.cycle(samples)
    return best_time(lambda: step(*next(feed)), n, clock=clock)


def node_rows(params_file: Optional[str], label: str, n: int, samples=None,
              clock: Callable[[], float] = time.perf_counter):
    """Time the node's force callback with ``params_file`` (None: the node's defaults)."""
    rclpy.init(args=['--ros-args', '--params-file', params_file] if params_file else None)
    try:
        controller = ControllerNode()
        msg = WrenchStamped()
        if samples is None:
            controller._on_reference(Float64(data=6.0))
            msg.wrench.force.z = 5.0
            return [(f'controller node force callback, {label} (incl. ~/state)',
                     best_time(lambda: controller._on_force(msg), n, clock=clock))]
        reference = Float64()
        last = [None]

        def answer(force: float, ref: float) -> None:
            if ref != last[0]:        # the reference node's 20 Hz sample, when it changed
                reference.data = last[0] = ref
                controller._on_reference(reference)
            msg.wrench.force.z = force
            controller._on_force(msg)

        return [(f'controller node force callback, {label} (incl. ~/state and the '
                 f'reference callback)', replay_time(answer, samples, n, clock))]
    finally:
        rclpy.shutdown()


def main(argv: Optional[List[str]] = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, default=20000, help='calls per timing loop')
    parser.add_argument('--cpu', action='store_true',
                        help="time with the thread's CPU clock (shared, loaded machines)")
    parser.add_argument('--hysteresis-file', default=HYSTERESIS_FILE,
                        help='controller file of kind hysteresis (default: %(default)s)')
    args = parser.parse_args(argv)
    clock = time.thread_time if args.cpu else time.perf_counter
    print('machine: ' + ', '.join(f'{k} {v}' for k, v in benchlib.machine().items()))
    rows = []
    for name, values in (('core step, paper TVP (current_squared)', {}),
                         ('core step, paper TVP + feedforward', {'feedforward': True}),
                         ('core step, paper linear', LINEAR)):
        pi = GainScheduledPI(config_from_parameters(values))
        rows.append((name, best_time(lambda: pi.step(5.0, 6.0), args.n, clock=clock)))
    hysteresis = load_params_file(args.hysteresis_file)
    samples = closed_loop_samples(hysteresis)
    law = make_controller(config_from_parameters(hysteresis))
    rows.append((f'core step, hysteresis ({os.path.basename(args.hysteresis_file)}, '
                 f'flexinol_ht sine replay of {len(samples)} samples)',
                 replay_time(law.step, samples, args.n, clock)))
    rows += node_rows(None, 'paper TVP', args.n, clock=clock)
    rows += node_rows(args.hysteresis_file, 'hysteresis sine replay', args.n, samples, clock)
    rclpy.init()
    try:
        echo = EchoNode()
        msg = WrenchStamped()
        msg.wrench.force.z = 5.0
        rows.append(('echo node force callback',
                     best_time(lambda: echo._on_force(msg), args.n, clock=clock)))
        echo.destroy_node()
    finally:
        rclpy.shutdown()
    print('\n| what | us per sample |\n|---|---|')
    for name, us in rows:
        print(f'| {name} | {us:.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
