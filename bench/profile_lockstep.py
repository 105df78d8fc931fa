"""
Where a lockstep sample's time goes: one side of the loop under cProfile.

The lockstep loop of ``bench_sim.py`` (``sim_plant`` with ``controller``,
constant 6 N reference), with one of the two run in this process under
cProfile and the other as its installed executable.  Prints the samples/s
reached (lower than unprofiled: cProfile costs about a microsecond per
Python call), the profiled process's CPU per sample, and the functions
with the most own time, grouped as rclpy/DDS, the node's own code and the
physics (cProfile times are wall time: the rcl wait is shown apart, it is
mostly the idle wait for the other process).

    python bench/profile_lockstep.py --node sim_plant [--seconds 10]
    python bench/profile_lockstep.py --node controller
"""
import argparse
import cProfile
import io
import os
import pstats
import sys
import time
from typing import List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import cpu_seconds, NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS


def _group(filename: str, name: str) -> str:
    if name.endswith('rclpy_pybind11.wait>'):
        return 'rcl wait (blocked, mostly idle until the peer answers)'
    if '/rclpy/' in filename or filename.startswith('~') or '<built-in' in filename:
        return 'rclpy + DDS (C calls, message conversion)'
    if '/sma_hw/plant/' in filename:
        return 'wire physics (sma_hw/plant)'
    if '/sma_control/core/' in filename:
        return 'control core (sma_control/core)'
    if '/sma_control/' in filename or '/sma_hw/' in filename:
        return 'node code (topics, safety, diagnostics)'
    return 'other Python (messages, stdlib)'


def _samples(node) -> int:
    """Return the samples the node handled so far (its own counter)."""
    counts = getattr(node, '_counts', None)
    return counts['samples'] if counts is not None else node._lockstep_samples


def main(argv: Optional[List[str]] = None) -> int:
    """Run, profile, print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--node', choices=('sim_plant', 'controller'), default='sim_plant')
    parser.add_argument('--seconds', type=float, default=10.0, help='profiled wall time')
    parser.add_argument('--top', type=int, default=25)
    args = parser.parse_args(argv)
    benchlib.print_machine()
    with RosTestNode('profile_bench') as ros:
        ref = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)
        ros_args = ['profile_lockstep', '--ros-args', '-p', 'use_sim_time:=true']
        if args.node == 'sim_plant':
            from sma_hw.nodes.sim_plant_node import SimPlantNode
            rclpy.init(args=ros_args + ['-p', 'lockstep:=true'])
            other = NodeProcess('controller', params={'use_sim_time': True})
            node = SimPlantNode()
        else:
            from sma_control.nodes.controller_node import ControllerNode
            rclpy.init(args=ros_args)
            other = NodeProcess('sim_plant', params={'lockstep': True, 'use_sim_time': True})
            node = ControllerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        profile = cProfile.Profile()
        with other:
            deadline = time.monotonic() + 30.0
            while ref.get_subscription_count() < 1 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
                ros.executor.spin_once(timeout_sec=0.0)
            ref.publish(Float64(data=6.0))
            end = time.monotonic() + 2.0          # warm-up
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
                ros.executor.spin_once(timeout_sec=0.0)
            s0 = _samples(node)
            c0 = cpu_seconds(os.getpid())
            t0 = time.monotonic()
            profile.enable()
            while time.monotonic() - t0 < args.seconds:
                executor.spin_once(timeout_sec=0.01)
            profile.disable()
            wall = time.monotonic() - t0
            cpu = cpu_seconds(os.getpid()) - c0
            samples = max(1, _samples(node) - s0)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    print(f'\n{args.node} profiled for {wall:.1f} s: about {samples / wall:.0f} samples/s '
          f'(the node\'s own count), {1e6 * cpu / samples:.0f} us of this process\'s CPU per '
          'sample (cProfile included)')
    stats = pstats.Stats(profile, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())
    groups = {}
    for (filename, _, name), v in stats.stats.items():
        group = _group(filename, name)
        groups[group] = groups.get(group, 0.0) + v[2]
    print('\nown time by group (share of the profiled time)')
    print(benchlib.table(['group', 'us per sample', 'share %'],
                         [[g, 1e6 * t / samples, 100.0 * t / total]
                          for g, t in sorted(groups.items(), key=lambda i: -i[1])]))
    rows = sorted(stats.stats.items(), key=lambda i: -i[1][2])[:args.top]
    print(f'\ntop {args.top} functions by own time')
    print(benchlib.table(['function', 'calls per sample', 'us per sample (own)'],
                         [[f'{os.path.basename(f)}:{line} {name}', v[1] / samples,
                           1e6 * v[2] / samples] for (f, line, name), v in rows]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
