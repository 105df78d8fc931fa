"""
Several wires under one lockstep clock: samples/s per wire and /clock steps.

The installed ``sim_plant`` in lockstep, once as a single wire and once per
wire count with ``wires:=[w0, w1, ...]``; this process answers every wire's
force sample with a deterministic P law (the loop node of
``test/test_sim_plant_node.py``) and counts, over ``--seconds`` of wall time
after the start: force samples per wire, ``/clock`` messages and how many
stepped backward or repeated, the plant's lockstep timeouts and CPU.

    python bench/bench_wires.py                  # 1 (single), 1, 2, 4 wires, 10 s each
    python bench/bench_wires.py --wires 1 2 --seconds 5
"""
import argparse
import os
import sys
import time
from typing import Dict, List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import cpu_seconds, NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS


def law(force: float) -> float:
    """Return the command of a P law around 0.25 A (as the tests' loop node)."""
    return min(max(0.25 + 0.08 * (7.0 - force), 0.0), 0.4)


def run(count: Optional[int], seconds: float) -> Dict[str, object]:
    """Run ``count`` wires (None: a single-wire sim_plant) for ``seconds``; return figures."""
    names = [f'w{i}' for i in range(count or 1)]
    params: Dict[str, object] = {'lockstep': True, 'lockstep_timeout': 1.0}
    ros_args: List[str] = []
    if count is None:
        ros_args = ['-r', f'__ns:=/{names[0]}']
    else:
        params['wires'] = names
    with NodeProcess('sim_plant', params=params, ros_args=ros_args) as plant, \
            RosTestNode('bench_wires') as ros:
        samples = {w: 0 for w in names}
        clocks: List[int] = []
        timeouts: Dict[str, str] = {}
        for wire in names:
            pub = ros.node.create_publisher(Float64, f'/{wire}/current_command', SENSOR_QOS)

            def on_force(msg: WrenchStamped, wire=wire, pub=pub) -> None:
                samples[wire] += 1
                pub.publish(Float64(data=law(msg.wrench.force.z)))

            ros.node.create_subscription(WrenchStamped, f'/{wire}/force', on_force, SENSOR_QOS)

        def on_diag(msg: DiagnosticArray) -> None:
            for status in msg.status:
                wire = status.name.partition('/')[0]
                if wire in samples:
                    values = {kv.key: kv.value for kv in status.values}
                    timeouts[wire] = values.get('lockstep_timeouts', '?')

        ros.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
        ros.node.create_subscription(
            Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
            SENSOR_QOS)
        if not ros.spin_until(lambda: all(samples.values()), 30.0):
            raise RuntimeError(f'no samples from every wire:\n{plant.output()}')
        s0, c0, cpu0, t0 = dict(samples), len(clocks), cpu_seconds(plant.proc.pid), \
            time.monotonic()
        ros.spin_for(seconds)
        wall = time.monotonic() - t0
        cpu = cpu_seconds(plant.proc.pid) - cpu0
        per_wire = [(samples[w] - s0[w]) / wall for w in names]
        window = clocks[c0:]
        ros.spin_for(1.2)                      # the diagnostics of the end
        back = sum(b <= a for a, b in zip(window, window[1:]))
        return {'wires': 'single' if count is None else count,
                'samples/s per wire': f'{min(per_wire):.0f}-{max(per_wire):.0f}',
                'real-time factor': f'{min(per_wire) / 20.0:.1f}',
                '/clock msgs': len(window), 'backward or repeated': back,
                'lockstep timeouts': sum(int(v) for v in timeouts.values() if v.isdigit()),
                'sim_plant CPU %': f'{100.0 * cpu / wall:.0f}'}


def main(argv: Optional[List[str]] = None) -> int:
    """Run, print."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--wires', type=int, nargs='+', default=[1, 2, 4])
    parser.add_argument('--seconds', type=float, default=10.0, help='wall time per run')
    args = parser.parse_args(argv)
    benchlib.print_machine()
    rows = [run(None, args.seconds)] + [run(n, args.seconds) for n in args.wires]
    header = list(rows[0])
    print(benchlib.table(header, [[r[h] for h in header] for r in rows]))
    print(f'load average at end: {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
