"""
``excite`` killed with SIGKILL keeps what it recorded (issue 17, part 1).

A real ``sim_plant`` and a real ``excite`` over DDS, lockstep (event mode on
simulated time) and timer mode; an independent subscriber in the test
receives every force sample with its wall time of arrival.  At a random
instant (a fixed seed, so the instants repeat) excite is killed with SIGKILL,
as a crash, an OOM kill or a power cut would end it.  Then:

* the folder has no ``metadata.yaml`` (nothing closed it) and ``read_bag``
  reads it, saying ``bag ends early``;
* the bag's force samples follow each other without a gap, and each the
  subscriber received has the same value there;
* every sample the subscriber received from the bag's first one up to 1 s
  before the kill is in the bag (the writer's bound, ``ChunkPolicy``: 300
  messages or 0.5 s);
* ``reindex`` makes the folder whole: rosbags' Reader reads the same samples.
"""
import os
import random
import signal
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rosbags.rosbag2 import Reader

from sma_control.ident.bag_io import read_bag
from sma_control.ident.bag_recovery import RecoveryError, reindex, scan_mcap
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros

#: the writer's promise checked here: samples older than this before the kill are on disk [s]
BOUND_S = 1.0
#: ten kill instants [s after recording started], fixed seed: five per mode
_RNG = random.Random(1717)
DELAYS = [round(_RNG.uniform(1.2, 3.0), 2) for _ in range(10)]
CASES = ([('lockstep', d) for d in DELAYS[0::2]] + [('timer', d) for d in DELAYS[1::2]])
TIMER_RATE = 100.0

PLANTS = {
    'lockstep': {'lockstep': True, 'use_sim_time': True, 'seed': 3},
    'timer': {'sample_rate': TIMER_RATE, 'seed': 3},
}
EXCITES = {
    'lockstep': {'use_sim_time': True, 'samples': 10_000_000, 'seed': 4},
    'timer': {'mode': 'timer', 'sample_rate': TIMER_RATE, 'samples': 10_000_000, 'seed': 4},
}


class Watcher:
    """The independent subscriber: (stamp [ns], force [N], wall time of arrival [s])."""

    def __init__(self, ros: RosTestNode) -> None:
        self.samples = []
        self.sub = ros.node.create_subscription(WrenchStamped, 'force', self._on_force,
                                                SENSOR_QOS)

    def _on_force(self, msg: WrenchStamped) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.samples.append((stamp, msg.wrench.force.z, time.monotonic()))


class Rig:
    """One sim_plant (per mode, kept across kills: its start-up is most of a case's time)."""

    def __init__(self) -> None:
        self.ros = RosTestNode('bag_watcher')
        self.watch = Watcher(self.ros)
        self.mode = None
        self.plant = None

    def use(self, mode: str) -> None:
        if self.mode != mode or not self.plant.alive():
            self.stop_plant()
            self.plant = NodeProcess('sim_plant', params=PLANTS[mode])
            self.mode = mode
            # matched before excite starts: the watcher is there for the first sample
            assert self.ros.spin_until(lambda: self.watch.sub.get_publisher_count() > 0,
                                       30.0), self.plant.output()
        self.watch.samples = []

    def stop_plant(self) -> None:
        if self.plant is not None:
            self.plant.stop()
            self.plant = None

    def close(self) -> None:
        self.stop_plant()
        self.ros.close()


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


def _counts(out) -> dict:
    """Messages per topic in the complete chunks of the bag being recorded."""
    f = out / 'bag.mcap'
    try:
        scan = scan_mcap(f)
    except (OSError, RecoveryError):
        return {}
    return {topic: scan.counts.get(cid, 0) for cid, (_, topic, _, _) in scan.channels.items()}


def _forces_on_disk(out) -> int:
    return sum(n for topic, n in _counts(out).items() if topic.endswith('/force'))


def _record_and_kill(rig: Rig, tmp_path, mode: str, delay: float):
    out = tmp_path / 'bag'
    rig.use(mode)
    ros, watch = rig.ros, rig.watch
    ex = NodeProcess('excite', params={'output': str(out), **EXCITES[mode]})
    try:
        # the delay counts from the first chunk with a force sample on disk (read as it grows)
        started = ros.spin_until(lambda: not ex.alive() or _forces_on_disk(out) > 0, 60.0)
        assert started and ex.alive(), (
            f'excite recorded no force sample in 60 s (counts on disk: {_counts(out)})\n'
            + ex.output() + rig.plant.output())
        ros.spin_for(delay)
        assert ex.alive(), ex.output()
        killed_at = time.monotonic()
        os.kill(ex.proc.pid, signal.SIGKILL)
        ex.proc.wait(10)
        ros.spin_for(0.3)
    finally:
        if ex.alive():
            ex.stop()
    assert ex.proc.returncode == -signal.SIGKILL
    return out, list(watch.samples), killed_at, ex.output()


@pytest.mark.parametrize('mode, delay', CASES)
def test_a_killed_recording_keeps_every_sample_up_to_a_second_before_the_kill(
        rig, tmp_path, mode, delay):
    out, received, killed_at, log = _record_and_kill(rig, tmp_path, mode, delay)
    assert not (out / 'metadata.yaml').exists()         # nothing closed the bag
    series = read_bag(str(out))
    assert series.notes[0].startswith('bag ends early: recorder stopped at '), series.notes
    stamps, values = series.force.stamp_ns, series.force.value
    assert f'; {len(stamps)} samples read' in series.notes[0]
    by_stamp = {s: (v, t) for s, v, t in received}
    if mode == 'lockstep':      # no gap: one sample a period from the bag's first to its last
        period = int(np.median(np.diff(sorted(by_stamp))))
        assert np.all(np.diff(stamps) == period), 'the bag skips samples'
    else:                       # no gap: all the watcher received between them are in it
        between = sorted(s for s in by_stamp if stamps[0] <= s <= stamps[-1])
        assert set(between) <= set(int(s) for s in stamps), 'the bag skips samples'
    # faithful: each bag sample the watcher received has its value there.  The watcher
    # can lose samples under load (sim_plant's reliable writer keeps the last 500 for a
    # reader that does not take them in time: the middleware's, docs/reliability.md)
    known = [k for k, s in enumerate(stamps) if int(s) in by_stamp]
    assert known, 'the watcher received none of the bag\'s samples'
    assert np.array_equal(values[known], [by_stamp[int(stamps[k])][0] for k in known])
    # the bound: all received from the bag's start until 1 s before the kill are in the bag
    due = [s for s, (_, t) in by_stamp.items() if s >= stamps[0] and t <= killed_at - BOUND_S]
    assert due, f'nothing was due: kill {delay} s after the start is too early'
    assert max(due) <= stamps[-1], (
        f'{sum(1 for s in due if s > stamps[-1])} samples received more than {BOUND_S} s '
        f'before the kill are missing from the bag')
    # reindex makes it whole: rosbags reads the same samples, the recorded file unchanged
    before = (out / 'bag.mcap').read_bytes()
    reindex(str(out))
    assert (out / 'bag.mcap').read_bytes() == before
    with Reader(out) as reader:
        force = [c for c in reader.connections if c.topic.endswith('force')]
        assert sum(c.msgcount for c in force) == len(stamps)
        assert sum(1 for _ in reader.messages(connections=force)) == len(stamps)
