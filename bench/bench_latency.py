"""
Control latency across processes: force sample published -> its command received.

Three processes: a *source* publishes ``force`` at a fixed rate (and the
constant ``reference``), with ``header.stamp`` = the wall-clock instant just
before ``publish()``; the node under test turns each sample into a
``current_command``; this process receives the commands and keeps the
middleware's own reception timestamp (``MessageInfo.received_timestamp``),
so its executor's delay is not counted.  The source does nothing but sleep
and publish, so its timing is not disturbed by a spinning executor (a Python
thread spinning rclpy holds the GIL for milliseconds at a time).

Latency = reception instant of command k - publish instant of sample k.
Commands are matched to samples exactly, so a dropped sample is counted as
missed and never shifts the others: the controller's ``~/state`` carries the
stamp of the sample each command answers, the echo node's command carries the
sample's value (which names it).  The
node under test is the installed ``controller`` (ament-index lookup, as
``ros2 run``) or ``bench/echo_node.py`` (the floor: the same callback path
with no computation), in A/B pairs alternated within one call so that their
ratio survives a noisy machine.

    python bench/bench_latency.py                  # 20 Hz and 1 kHz, 2 pairs, 60 s at 1 kHz
    python bench/bench_latency.py --nodes controller@events controller@single   # executors
    python bench/bench_latency.py --seconds-1k 10  # shorter
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first
from geometry_msgs.msg import WrenchStamped
from sma_control.rosutil.node_process import cpu_seconds, NodeProcess, RosTestNode
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray

from sma_control.rosutil.qos import SENSOR_QOS

#: this process's reader keeps every command it is sent: a miss is the node's
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                       reliability=ReliabilityPolicy.RELIABLE)
REFERENCE = 5.0     # N, inside the controller's default reference_limits
WARMUP = 1.0        # s of samples before measuring (discarded)
PAUSE = 0.3         # s between warm-up and measurement: shorter than force_timeout


def sample_value(k: int) -> float:
    """Force of sample k [N]: a 3-4 N sawtooth whose value also names k (mod 1000)."""
    return 3.0 + (k % 1000) * 1e-3


@dataclass
class RunResult:
    """One node at one rate."""

    node: str
    rate: float
    sent: int
    received: int
    latencies_ns: List[int]
    cpu_percent: float
    source_cpu_percent: float
    late_publishes: int          # samples the source published > 1 period late
    duplicates: int              # commands beyond one per answered sample
    stats: Dict[str, float] = field(default_factory=dict)

    @property
    def missed(self) -> int:
        """Count the samples that got no command."""
        return max(0, self.sent - self.received)


# --- the source process -----------------------------------------------------------------
def _sleep_until(deadline_ns: int) -> None:
    left = deadline_ns - time.monotonic_ns()
    if left > 0:
        time.sleep(left / 1e9)


def _stream(pub, rate: float, n: int, first: int, stamps: List[int]) -> int:
    """Publish n samples at ``rate``; append publish stamps; return how many were late."""
    period_ns = int(round(1e9 / rate))
    msg = WrenchStamped()
    msg.header.frame_id = 'load_cell'
    late = 0
    start = time.monotonic_ns() + 1_000_000
    for k in range(n):
        deadline = start + k * period_ns
        _sleep_until(deadline)
        if time.monotonic_ns() - deadline > period_ns:
            late += 1
        msg.wrench.force.z = sample_value(first + k)
        t = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
        pub.publish(msg)
        stamps.append(t)
    return late


def source_main(rate: float, seconds: float, node_pid: int, out: str) -> int:
    """Wait for the node under test, warm it up, stream the measured window, save stamps."""
    with RosTestNode('latency_source') as ros:
        force = ros.node.create_publisher(WrenchStamped, 'force', SENSOR_QOS)
        reference = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)
        if not ros.spin_until(lambda: force.get_subscription_count() > 0, 30.0):
            return 3
        ros.spin_for(0.2)           # let the node's other readers match too
        reference.publish(Float64(data=REFERENCE))
        warm: List[int] = []
        _stream(force, rate, max(1, int(rate * WARMUP)), 0, warm)
        reference.publish(Float64(data=REFERENCE))
        _sleep_until(time.monotonic_ns() + int(PAUSE * 1e9))
        stamps: List[int] = []
        cpu0 = cpu_seconds(node_pid)
        own0 = cpu_seconds(os.getpid())
        t0 = time.monotonic()
        late = _stream(force, rate, max(1, int(round(rate * seconds))), len(warm), stamps)
        t1 = time.monotonic()
        result = {'warmup': len(warm), 'stamps': stamps, 'late': late,
                  'node_cpu': cpu_seconds(node_pid) - cpu0,
                  'source_cpu': cpu_seconds(os.getpid()) - own0,
                  'wall': t1 - t0, 'measure_start': stamps[0]}
        ros.spin_for(0.2)           # let reliable retransmissions finish before leaving
    with open(out, 'w') as f:
        json.dump(result, f)
    return 0


# --- the receiving side -----------------------------------------------------------------
def node_process(node: str) -> NodeProcess:
    """
    Start the node under test: the installed controller or the echo script.

    ``controller@single`` (or ``echo@events``, ...) spins that executor
    (``SMA_EXECUTOR``, rosutil/runner.py) instead of the node's own.
    """
    kind, _, executor = node.partition('@')
    env = {'SMA_EXECUTOR': executor} if executor else None
    if kind == 'echo':
        script = os.path.join(benchlib.BENCH, 'echo_node.py')
        return NodeProcess('echo', command=[sys.executable, script], env=env)
    return NodeProcess('controller', env=env)


def match_samples(kind: str, values: List[float], sources: List[int], states: List[tuple],
                  warmup: int, stamps: List[int]) -> List[Optional[int]]:
    """
    Return, per received command, the index of its measured sample (None: not measured).

    ``sources`` are the commands' publish instants.  The controller's
    ``~/state`` (stamp, publish instant, command) is published right after
    each command and carries the force stamp, which names the sample; the echo
    node's command carries the sample's value, which names it modulo 1000.
    Either way a sample the node dropped is simply absent, never mismatched.
    """
    out: List[Optional[int]] = []
    if kind == 'echo':
        k = 0                                       # next candidate, in all-sample numbering
        for v in values:
            key = int(round((v - 3.0) * 1e3)) % 1000
            while k < warmup + len(stamps) + 1000 and k % 1000 != key:
                k += 1
            out.append(k - warmup if warmup <= k < warmup + len(stamps) else None)
            k += 1
        return out
    by_us = {int(round(t / 1e3)): i for i, t in enumerate(stamps)}
    out = [None] * len(values)
    j = 0
    for stamp, sent_at, command in states:
        # the command published just before this state, in the same callback (the
        # watchdog's 0 A commands have no state and stay unmatched)
        while j + 1 < len(values) and sources[j + 1] <= sent_at:
            j += 1
        if j >= len(values) or sources[j] > sent_at or values[j] != command:
            continue
        us = int(round(stamp * 1e6))
        out[j] = next((by_us[u] for u in (us, us - 1, us + 1) if u in by_us), None)
    return out


def match_by_order(received: List[int], stamps: List[int]) -> List[Optional[int]]:
    """
    Match commands to samples by order, for a run without ``~/state``.

    Only exact when no sample was dropped: then the commands received from
    the first measured stamp on are the answers in order.  Commands after
    ``last stamp + 0.3 s`` are the controller's watchdog (it fires after
    0.375 s of silence), not answers.
    """
    start, end = stamps[0], stamps[-1] + 300_000_000
    window = [j for j, t in enumerate(received) if start <= t <= end]
    out: List[Optional[int]] = [None] * len(received)
    if len(window) == len(stamps):
        for i, j in enumerate(window):
            out[j] = i
    return out


def run_once(node: str, rate: float, seconds: float, state: bool = True) -> RunResult:
    """
    Start ``node`` and a source, record every command, stop both; return the figures.

    ``state`` False: the controller's ``~/state`` has no subscriber (as when
    nobody records it) and commands are matched by order, which needs a run
    without a single dropped sample; otherwise the run has no latency figures.
    """
    received: List[int] = []
    values: List[float] = []
    sources: List[int] = []
    states: List[tuple] = []

    def on_command(msg: Float64, info) -> None:
        stamp = info.get('received_timestamp', 0) if isinstance(info, dict) else 0
        received.append(stamp or time.time_ns())
        sources.append(info.get('source_timestamp', 0) if isinstance(info, dict) else 0)
        values.append(msg.data)

    def on_state(msg: Float64MultiArray, info) -> None:
        states.append((msg.data[0], info['source_timestamp'], msg.data[8]))

    kind = node.partition('@')[0]
    with tempfile.TemporaryDirectory() as tmp, RosTestNode('latency_probe') as ros, \
            node_process(node) as proc:
        commands = ros.node.create_subscription(Float64, 'current_command', on_command,
                                                PROBE_QOS)
        watch = state and kind != 'echo'
        state_sub = (ros.node.create_subscription(Float64MultiArray, '/controller/state',
                                                  on_state, PROBE_QOS) if watch else None)
        # every reply path matched before the first sample, or early replies are lost
        if not ros.spin_until(lambda: commands.get_publisher_count() > 0 and (
                not watch or state_sub.get_publisher_count() > 0), 30.0):
            raise RuntimeError(f'{kind} did not come up:\n{proc.output()}')
        out = os.path.join(tmp, 'source.json')
        source = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), '--source', str(rate), str(seconds),
             str(proc.proc.pid), out])
        while source.poll() is None:
            ros.spin_for(0.05)
        ros.spin_for(0.5)           # drain
        if source.returncode != 0 or not proc.alive():
            raise RuntimeError(f'{kind} run failed (source exit {source.returncode}):\n'
                               f'{proc.output()}')
        with open(out) as f:
            src = json.load(f)
    stamps = src['stamps']
    if kind == 'echo' or state:
        index = match_samples(kind, values, sources, states, src['warmup'], stamps)
    else:
        index = match_by_order(received, stamps)
    latencies = [received[j] - stamps[i] for j, i in enumerate(index) if i is not None]
    answered = len({i for i in index if i is not None})
    if kind != 'echo' and not state and answered == 0:
        # order matching failed: count the answers in the window, no latency figures
        answered = sum(1 for t in received if stamps[0] <= t <= stamps[-1] + 300_000_000)
    result = RunResult(node=node, rate=rate, sent=len(stamps), received=answered,
                       latencies_ns=latencies,
                       cpu_percent=100.0 * src['node_cpu'] / src['wall'],
                       source_cpu_percent=100.0 * src['source_cpu'] / src['wall'],
                       late_publishes=src['late'],
                       duplicates=len(latencies) - answered)
    result.stats = benchlib.percentiles(latencies)
    return result


def main(argv: Optional[List[str]] = None) -> int:
    """Run the paired benchmark and print its tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[20.0, 1000.0])
    parser.add_argument('--pairs', type=int, default=2,
                        help='A/B pairs per rate (order alternates pair to pair)')
    parser.add_argument('--seconds-20', type=float, default=30.0,
                        help='measured window at rates below 100 Hz [s]')
    parser.add_argument('--seconds-1k', type=float, default=60.0,
                        help='measured window at rates of 100 Hz and above [s]')
    parser.add_argument('--nodes', nargs=2, default=['controller', 'echo'],
                        metavar=('A', 'B'),
                        help='the pair: controller | echo, each optionally @single or @events '
                             '(that executor instead of the node\'s own)')
    parser.add_argument('--no-state', action='store_true',
                        help='do not subscribe to the controller\'s ~/state (match commands '
                             'by order: latency only for runs without a dropped sample)')
    parser.add_argument('--source', nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.source:
        rate, seconds, pid, out = args.source
        return source_main(float(rate), float(seconds), int(pid), out)

    benchlib.print_machine()
    results: List[RunResult] = []
    for rate in args.rates:
        seconds = args.seconds_20 if rate < 100 else args.seconds_1k
        for pair in range(args.pairs):
            order = args.nodes if pair % 2 == 0 else args.nodes[::-1]
            for node in order:
                r = run_once(node, rate, seconds, state=not args.no_state)
                results.append(r)
                print(f'  {node:17s} {rate:6g} Hz pair {pair}: p50 {r.stats["p50"]:.3f} ms, '
                      f'missed {r.missed}/{r.sent}', flush=True)

    rows = [[r.node, f'{r.rate:g}', f'{r.sent / r.rate:g}', r.sent, r.missed,
             r.stats['p50'], r.stats['p99'], r.stats['max'], r.cpu_percent,
             r.source_cpu_percent, r.late_publishes, r.duplicates] for r in results]
    print()
    print(benchlib.table(['node', 'rate Hz', 's', 'samples', 'missed', 'p50 ms', 'p99 ms',
                          'max ms', 'node CPU %', 'source CPU %', 'late pubs',
                          'duplicates'], rows))
    print()
    summary = []
    a, b = args.nodes
    for rate in args.rates:
        ra = [r for r in results if r.rate == rate and r.node == a]
        rb = [r for r in results if r.rate == rate and r.node == b]
        for key in ('p50', 'p99'):
            ratio = benchlib.median_ratio([r.stats[key] for r in ra], [r.stats[key] for r in rb])
            summary.append([f'{rate:g}', key, f'{a}/{b}',
                            'n/a' if ratio is None else f'{ratio:.2f}', len(ra)])
    print(benchlib.table(['rate Hz', 'statistic', 'ratio', 'median of pairs', 'pairs'],
                         summary))
    missed_1k = sum(r.missed for r in results if r.rate >= 100)
    print(f'\nmissed samples at >= 100 Hz, all runs: {missed_1k}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
