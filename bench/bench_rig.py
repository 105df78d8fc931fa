"""
Rig nodes' timing: sampling jitter and command-to-wire latency.

Sampling: the installed ``sim_plant`` (wall time) and ``hardware`` (serial
driver, against ``sma_hw.emulator`` on a pty in this process) sample at
``sample_rate``; the table gives the node's own figures from /diagnostics
(achieved rate, RMS and max deviation of the timer intervals from the period,
deadline misses = intervals over 1.5 periods) and the spread of the
intervals between consecutive ``header.stamp`` s as a consumer sees them.

Command-to-wire: this process publishes ``current_command`` values at 20 Hz
and the emulator timestamps the serial frame that carries each one (same
monotonic clock), so the latency covers DDS, the node's callback, the
limits, the calibration and the serial round trip.

    python bench/bench_rig.py                # 20 s per run, 20 and 100 Hz
    python bench/bench_rig.py --seconds 5
"""
import argparse
import os
import time
from typing import Dict, List, Optional

import benchlib  # noqa: I100 - sets the DDS domain first
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
import numpy as np
from std_msgs.msg import Float64

from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.emulator import RigEmulator


def hardware_params(emu: RigEmulator, rate: float) -> Dict[str, object]:
    """Parameters of ``hardware`` for the emulated board."""
    s = emu.scales
    return {'driver': 'serial', 'serial.port': emu.port, 'autostart': True,
            'force_gain': 1.0 / s.counts_per_newton, 'force_offset': float(s.adc_zero),
            'current_gain': s.counts_per_amp, 'sample_rate': rate, 'command_timeout': 5.0}


def sampling(node: str, rate: float, seconds: float) -> Dict[str, object]:
    """Run ``node`` at ``rate`` for ``seconds``; return its timing figures."""
    emu = RigEmulator('paper_rig').start() if node == 'hardware' else None
    params = hardware_params(emu, rate) if emu else {'sample_rate': rate}
    try:
        with RosTestNode('rig_bench') as ros, NodeProcess(node, params=params) as proc:
            probe = benchlib.RigProbe(ros.node, node)
            stamps = probe.stamps
            if not ros.spin_until(lambda: len(stamps) > 10, 30.0):
                raise RuntimeError(f'{node} did not sample:\n{proc.output()}')
            ros.spin_for(1.0)
            first = len(stamps)
            ros.spin_for(seconds)
            window = np.diff(np.array(stamps[first:], dtype=float)) / 1e6   # ms
            ros.spin_for(1.2)                  # one more diagnostics period
    finally:
        if emu:
            emu.stop()
    period = 1e3 / rate
    diag = probe.diag
    return {'node': node, 'rate': rate,
            'achieved': float(diag.get('sample_rate_achieved_Hz', 'nan')),
            'jitter_rms': float(diag.get('jitter_rms_ms', 'nan')),
            'jitter_max': float(diag.get('jitter_max_ms', 'nan')),
            'misses': diag.get('deadline_misses', '?'), 'samples': diag.get('samples', '?'),
            'stamp_std': float(np.std(window)),
            'stamp_max': float(np.max(np.abs(window - period)))}


def sleep_loop(rate: float, seconds: float) -> Dict[str, float]:
    """Baseline: a plain ``time.sleep`` loop at ``rate`` in this process, no ROS."""
    ticks = []
    next_tick = time.monotonic()
    for _ in range(int(rate * seconds)):
        next_tick += 1.0 / rate
        time.sleep(max(0.0, next_tick - time.monotonic()))
        ticks.append(time.monotonic())
    window = np.diff(np.array(ticks)) * 1e3
    return {'std': float(np.std(window)),
            'max': float(np.max(np.abs(window - 1e3 / rate)))}


def command_latency(count: int) -> Dict[str, float]:
    """Publish ``count`` distinct commands; time each until its serial frame."""
    with RigEmulator('paper_rig') as emu, RosTestNode('rig_bench') as ros, \
            NodeProcess('hardware', params=hardware_params(emu, 20.0)) as proc:
        pub = ros.node.create_publisher(Float64, 'current_command', SENSOR_QOS)
        if not ros.spin_until(lambda: pub.get_subscription_count() > 0, 30.0):
            raise RuntimeError(f'hardware did not come up:\n{proc.output()}')
        ros.spin_for(1.0)
        counts_per_amp = emu.scales.counts_per_amp
        sent: Dict[int, float] = {}
        for k in range(count):
            code = 100 + (k % 2000)                    # distinct DAC codes name the command
            sent[code] = time.monotonic()
            pub.publish(Float64(data=code / counts_per_amp))
            ros.spin_for(0.05)
        ros.spin_for(0.5)
        latencies = []
        for t, amps in list(emu.received):
            code = int(round(amps * counts_per_amp))
            if code in sent and t >= sent[code]:
                latencies.append(int((t - sent.pop(code)) * 1e9))
    out = benchlib.percentiles(latencies)
    out['matched'] = len(latencies)
    return out


def main(argv: Optional[List[str]] = None) -> int:
    """Print the sampling and latency tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='measured time per run')
    parser.add_argument('--rates', type=float, nargs='+', default=[20.0, 100.0])
    parser.add_argument('--commands', type=int, default=200)
    args = parser.parse_args(argv)
    benchlib.print_machine()
    print('load average at start: %.2f %.2f %.2f' % os.getloadavg())
    rows = []
    for node in ('sim_plant', 'hardware'):
        for rate in args.rates:
            r = sampling(node, rate, args.seconds)
            rows.append([r['node'] + (' (serial, emulator)' if node == 'hardware' else ''),
                         f'{rate:g}', r['achieved'], r['jitter_rms'], r['jitter_max'],
                         r['misses'], r['samples'], r['stamp_std'], r['stamp_max']])
            print(f'  {node} at {rate:g} Hz done', flush=True)
    for rate in args.rates:
        r = sleep_loop(rate, args.seconds)
        rows.append(['baseline: time.sleep loop, no ROS', f'{rate:g}', '', '', '', '', '',
                     r['std'], r['max']])
    print(f'\nsampling, {args.seconds:g} s per run (node figures: /diagnostics window of '
          'the last 200 intervals; stamp figures: every interval of the run)')
    print(benchlib.table(['node', 'sample_rate Hz', 'achieved Hz', 'jitter RMS ms',
                          'jitter max ms', 'deadline misses', 'samples',
                          'stamp interval std ms', 'stamp interval max dev ms'], rows))
    lat = command_latency(args.commands)
    print(f'\ncommand -> serial frame at the emulator, {lat["matched"]} commands at 20 Hz')
    print(benchlib.table(['p50 ms', 'p99 ms', 'max ms'], [[lat['p50'], lat['p99'], lat['max']]]))
    print('load average at end: %.2f %.2f %.2f' % os.getloadavg())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
