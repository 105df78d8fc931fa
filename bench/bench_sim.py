"""
Simulator speed: samples per second and real-time factor.

Open loop: ``SmaWire`` directly (``step`` + ``measure`` per sample, a
pseudo-random current between 0 and 0.4 A), for each preset at 20 Hz and
1 kHz sampling.  Real-time factor = simulated seconds / wall seconds.

Closed loop in lockstep: the installed ``sim_plant`` (``lockstep:=true``,
``use_sim_time:=true``) with the installed ``controller`` (``use_sim_time``)
and a constant reference from this process; the plant advances one sample
as soon as the command for the previous one arrives, so the rate is set by
the round trip plant -> controller -> plant.  Two floors beside it: the echo
node (``bench/echo_node.py``, no computation) in the controller's place, and
the bare pair, ``bench/lockstep_plant_node.py`` (a plant with no physics, no
``/clock``, no diagnostics: one force out, one command in) with the echo
node, the least two rclpy processes do in lockstep.  The three are run in
alternated order, ``--pairs`` times.

    python bench/bench_sim.py                 # open loop + 2 rounds of 10 s runs
    python bench/bench_sim.py --seconds 5 --pairs 1
"""
import argparse
import os
import random
import sys
import time
from typing import Dict, List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first
from sma_control.rosutil.node_process import cpu_seconds, NodeProcess, RosTestNode
from std_msgs.msg import Float64

from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.plant.presets import preset, PRESETS
from sma_hw.plant.wire import SmaWire

REFERENCE = 6.0   # N


def open_loop(name: str, rate: float, samples: int, seed: int = 1) -> Dict[str, float]:
    """Step one wire ``samples`` times at ``rate``; return samples/s and the real-time factor."""
    wire = SmaWire(preset(name), seed=seed)
    rng = random.Random(seed)
    dt = 1.0 / rate
    hold = max(1, int(rate * 0.5))             # a new current level every 0.5 s
    currents = [rng.uniform(0.0, 0.4) for _ in range(samples // hold + 1)]
    t0 = time.perf_counter()
    for k in range(samples):
        wire.step(currents[k // hold], dt)
        wire.measure()
    wall = time.perf_counter() - t0
    return {'samples_per_s': samples / wall, 'rtf': samples * dt / wall}


KINDS = ('controller', 'echo', 'bare')


def _echo_process(sim_time: bool = True) -> NodeProcess:
    # on simulated time like the controller, so that both also take /clock
    script = os.path.join(benchlib.BENCH, 'echo_node.py')
    return NodeProcess('echo', command=[sys.executable, script],
                       params={'use_sim_time': sim_time})


def _plant_process(kind: str, rate: float) -> NodeProcess:
    if kind == 'bare':
        script = os.path.join(benchlib.BENCH, 'lockstep_plant_node.py')
        return NodeProcess('lockstep_plant', command=[sys.executable, script],
                           params={'sample_rate': rate})
    return NodeProcess('sim_plant', params={'lockstep': True, 'use_sim_time': True,
                                            'sample_rate': rate})


def lockstep(kind: str, rate: float, seconds: float) -> Dict[str, float]:
    """
    Run one lockstep loop for ``seconds`` of wall time.

    ``kind``: controller (sim_plant + controller), echo (sim_plant + echo
    node) or bare (lockstep_plant_node + echo node, neither on /clock).
    """
    with RosTestNode('sim_bench') as ros:
        probe = benchlib.RigProbe(ros.node, 'sim_plant')
        stamps, diag = probe.stamps, probe.diag
        ref = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)
        loop = (NodeProcess('controller', params={'use_sim_time': True})
                if kind == 'controller' else _echo_process(kind != 'bare'))
        with loop, _plant_process(kind, rate) as sim:
            if kind == 'controller':
                if not ros.spin_until(lambda: ref.get_subscription_count() > 0, 30.0):
                    raise RuntimeError(f'controller did not come up:\n{loop.output()}')
                ref.publish(Float64(data=REFERENCE))
            if not ros.spin_until(lambda: len(stamps) > 10, 30.0):
                raise RuntimeError(f'lockstep did not start:\n{sim.output()}\n{loop.output()}')
            ros.spin_for(1.0)                  # warm-up
            s0 = stamps[-1]
            c0 = (cpu_seconds(sim.proc.pid), cpu_seconds(loop.proc.pid))
            t0 = time.monotonic()
            ros.spin_for(seconds)
            wall = time.monotonic() - t0
            s1 = stamps[-1]
            c1 = (cpu_seconds(sim.proc.pid), cpu_seconds(loop.proc.pid))
            if kind != 'bare':
                ros.spin_until(lambda: 'lockstep_timeouts' in diag, 3.0)
            if not (sim.alive() and loop.alive()):
                raise RuntimeError(f'a node died:\n{sim.output()}\n{loop.output()}')
    # samples from the stamps: the probe's own reader may skip a few, the clock does not
    samples = max(1.0, (s1 - s0) * 1e-9 * rate)
    return {'samples_per_s': samples / wall, 'rtf': (s1 - s0) * 1e-9 / wall,
            'sim_cpu': 100.0 * (c1[0] - c0[0]) / wall,
            'loop_cpu': 100.0 * (c1[1] - c0[1]) / wall,
            'plant_us': 1e6 * (c1[0] - c0[0]) / samples,
            'loop_us': 1e6 * (c1[1] - c0[1]) / samples,
            'cpu_us': 1e6 * (c1[0] - c0[0] + c1[1] - c0[1]) / samples,
            'timeouts': diag.get('lockstep_timeouts', '?')}


def main(argv: Optional[List[str]] = None) -> int:
    """Run both benchmarks and print their tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=20000, help='open-loop samples per run')
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='lockstep: measured wall time per run [s]')
    parser.add_argument('--pairs', type=int, default=2, help='lockstep A/B pairs')
    parser.add_argument('--rate', type=float, default=20.0,
                        help='lockstep sample_rate (simulated sample period = 1/rate)')
    parser.add_argument('--skip-lockstep', action='store_true')
    args = parser.parse_args(argv)

    benchlib.print_machine()
    rows = []
    for name in PRESETS:
        for rate in (20.0, 1000.0):
            r = open_loop(name, rate, args.samples)
            rows.append([name, f'{rate:g}', args.samples, r['samples_per_s'], r['rtf']])
    print('\nopen loop (SmaWire.step + measure, one process)')
    print(benchlib.table(['preset', 'sample rate Hz', 'samples', 'samples/s',
                          'real-time factor'], rows))
    if args.skip_lockstep:
        return 0

    rows = []
    results: Dict[str, List[Dict[str, float]]] = {kind: [] for kind in KINDS}
    for pair in range(args.pairs):
        for kind in (KINDS if pair % 2 == 0 else tuple(reversed(KINDS))):
            r = lockstep(kind, args.rate, args.seconds)
            results[kind].append(r)
            rows.append([kind, pair, f'{args.rate:g}', r['samples_per_s'], r['rtf'],
                         r['sim_cpu'], r['loop_cpu'], r['plant_us'], r['loop_us'],
                         r['timeouts']])
            print(f'  lockstep {kind} pair {pair}: {r["samples_per_s"]:.0f} samples/s',
                  flush=True)
    print(f'\nlockstep, paper_rig preset, {args.seconds:g} s of wall time per run (controller: '
          'sim_plant + controller; echo: sim_plant + echo node; bare: lockstep_plant_node + '
          'echo node, neither on /clock)')
    print(benchlib.table(['loop', 'round', 'sample rate Hz', 'samples/s',
                          'real-time factor', 'plant CPU %', 'loop node CPU %',
                          'plant CPU us/sample', 'loop node CPU us/sample',
                          'lockstep timeouts'], rows))
    rates = {kind: [r['samples_per_s'] for r in results[kind]] for kind in KINDS}
    ratio = benchlib.median_ratio(rates['controller'], rates['echo'])
    if ratio is not None:
        print(f'\nlockstep samples/s, controller/echo (median of rounds): {ratio:.2f}')
    ratio = benchlib.median_ratio(rates['bare'], rates['controller'])
    if ratio is not None:
        print(f'lockstep time per sample, sim_plant + controller against the bare '
              f'plant-and-echo pair (median of rounds): {ratio:.2f}x')
    cpu = {kind: [r['cpu_us'] for r in results[kind]] for kind in KINDS}
    ratio = benchlib.median_ratio(cpu['controller'], cpu['bare'])
    if ratio is not None:
        print(f'CPU per sample (both processes), sim_plant + controller against the bare '
              f'pair (median of rounds): {ratio:.2f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
