"""
Soak: the installed ``controller`` and ``sim_plant`` closed at 1 kHz for 5 minutes.

Promises checked: resident memory of each node grows by less than 5 MiB
after a 30 s warm-up, neither node dies, and no force sample is lost: the
number of samples the plant took between its activation and its
deactivation (its ``samples`` diagnostic) equals the number the controller
received and answered (its ``force samples`` diagnostic).  The test itself
subscribes to nothing at 1 kHz, so it takes no CPU from the loop: it drives
the plant's lifecycle, reads ``/diagnostics`` and ``/proc``.

The loop needs about 1.3 cores (sim_plant 79 %, controller 48 % of a core
at 1 kHz).  Given them, it loses nothing (298777 of 298777 samples in
300 s); on a shared machine where the nodes wait for a CPU about as long
as they run, 0.06-4.7 % were lost in runs of 90-300 s at load averages
5-12 (docs/reliability.md, known limits).  So every run prints, and a
failure says, how much CPU each process used and how long it waited for
one (run-queue delay): a loss while the nodes hardly waited is a bug.

``SMA_SOAK_SECONDS`` shortens the run for a local check; CI runs the full
300 s (marked ``slow``).
"""
import os
import time
from typing import Dict, Tuple

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from std_msgs.msg import Float64

from ros_services import LifecycleClient
from sma_control.rosutil.node_process import (cpu_seconds, cpu_wait_seconds, NodeProcess,
                                              RosTestNode, rss_bytes)
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SECONDS = float(os.environ.get('SMA_SOAK_SECONDS', '300'))
WARMUP = min(30.0, SECONDS / 5.0)
RATE = 1000.0
MIB = 1024 * 1024


def cpu_use(pids: Dict[str, int]) -> Dict[str, Tuple[float, float]]:
    """(CPU used, time waited for a CPU) of each process so far [s]."""
    return {k: (cpu_seconds(pid), cpu_wait_seconds(pid)) for k, pid in pids.items()}


def shares(before: Dict[str, Tuple[float, float]], after: Dict[str, Tuple[float, float]],
           wall: float) -> str:
    """Each process's CPU use and wait for a CPU, as % of a core over ``wall`` s."""
    return ', '.join(f'{k} used {100 * (after[k][0] - before[k][0]) / wall:.0f} % '
                     f'and waited {100 * (after[k][1] - before[k][1]) / wall:.0f} %'
                     for k in before)


def test_one_khz_for_five_minutes_loses_no_sample_and_no_memory():
    diag: Dict[str, Dict[str, str]] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            diag[s.name.rsplit('/', 1)[-1]] = {kv.key: kv.value for kv in s.values}

    with NodeProcess('controller') as ctl, \
            NodeProcess('sim_plant', params={'sample_rate': RATE, 'autostart': False}) as sim, \
            RosTestNode('soak') as ros:
        ros.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 100)
        reference = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)

        lifecycle = LifecycleClient(ros, '/sim_plant')   # discovered before the load

        def transition(tid: int) -> bool:
            return lifecycle.transition(tid)

        assert ros.spin_until(lambda: reference.get_subscription_count() > 0, 30.0), \
            ctl.output()
        reference.publish(Float64(data=5.0))
        assert transition(Transition.TRANSITION_CONFIGURE), sim.output()
        ros.spin_for(2.0)                        # the controller and the plant discover
        assert transition(Transition.TRANSITION_ACTIVATE), sim.output()
        start = time.monotonic()
        pids = {'sim_plant': sim.proc.pid, 'controller': ctl.proc.pid}
        test_pid = {'test': os.getpid()}
        cpu_start = cpu_use({**pids, **test_pid})
        ros.spin_for(WARMUP)
        base = {k: rss_bytes(pid) for k, pid in pids.items()}
        peak = dict(base)
        while time.monotonic() - start < SECONDS:
            ros.spin_for(5.0)
            assert sim.alive() and ctl.alive(), sim.output() + ctl.output()
            peak = {k: max(peak[k], rss_bytes(pid)) for k, pid in pids.items()}
            reference.publish(Float64(data=5.0 if int(time.monotonic() - start) % 20 < 10
                                      else 6.0))
        timeouts = int(diag.get('controller', {}).get('force timeouts', 0))
        cpu = shares(cpu_start, cpu_use({**pids, **test_pid}), time.monotonic() - start)
        assert transition(Transition.TRANSITION_DEACTIVATE)
        stopped = time.monotonic()
        # the controller times out (0.5 s) and reports its final counts at once
        assert ros.spin_until(lambda: time.monotonic() - stopped > 2.0
                              and 'samples' in diag.get('sim_plant', {})
                              and int(diag['controller']['force timeouts']) > timeouts,
                              10.0), diag
    taken = int(diag['sim_plant']['samples'])
    answered = int(diag['controller']['force samples'])
    achieved = float(diag['sim_plant'].get('sample_rate_achieved_Hz', 'nan'))
    load = os.getloadavg()
    figures = (f'plant achieved {achieved:.0f} Hz; CPU (% of a core): {cpu}; load average '
               f'{load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; waits near or above the use '
               f'mean an overloaded machine')
    assert taken > 0.5 * RATE * SECONDS, f'{taken} samples in {SECONDS:g} s ({figures})'
    growth = {k: (peak[k] - base[k]) / MIB for k in base}
    print(f'soak {SECONDS:g} s: {taken} samples ({taken / SECONDS:.0f} per s), '
          f'{answered} answered, RSS growth after warm-up [MiB]: {growth}; {figures}')
    assert answered == taken, f'{taken - answered} of {taken} force samples lost ({figures})'
    assert all(g < 5.0 for g in growth.values()), growth
