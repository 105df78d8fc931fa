"""
excite against a lockstep responder written here (a real rclpy node over DDS).

The responder plays a minimal sim_plant: it publishes /clock and a force
sample, and publishes the next one only after the command for the previous
one arrived (answering each command with ``current``), so the test checks
excite's one-command-per-sample contract without the plant model.
"""
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import executable_path, NodeProcess, RosTestNode
from sma_control.ident.bag_io import read_bag
from sma_control.ident.excitation import prs_levels
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros
PERIOD_NS = 50_000_000


def held(commands, planned):
    """Return how many 0 A commands excite held before the experiment (run to its end)."""
    n = len(commands) - planned - 1          # and the final 0 A
    assert n >= 1 and commands[:n] == [0.0] * n, commands[:n + 3]
    return n


class Responder:
    """Lockstep: sample k at k*50 ms; force = gain * (last applied current)."""

    def __init__(self, ros: RosTestNode, gain: float = 10.0) -> None:
        n = ros.node
        self.ros = ros
        self.gain = gain
        self.k = 0
        self.applied = 0.0
        self.commands = []
        self.force_pub = n.create_publisher(WrenchStamped, 'force', SENSOR_QOS)
        self.current_pub = n.create_publisher(Float64, 'current', SENSOR_QOS)
        self.clock_pub = n.create_publisher(Clock, '/clock', SENSOR_QOS)
        n.create_subscription(Float64, 'current_command', self._on_command, SENSOR_QOS)

    def ready(self) -> bool:
        return (self.force_pub.get_subscription_count() > 0
                and self.current_pub.get_subscription_count() > 0)

    def sample(self) -> None:
        t = self.k * PERIOD_NS
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(t, 10 ** 9)
        self.clock_pub.publish(clock)
        msg = WrenchStamped()
        msg.header.stamp = clock.clock
        msg.header.frame_id = 'cell'
        msg.wrench.force.z = self.gain * self.applied
        self.force_pub.publish(msg)

    def _on_command(self, msg: Float64) -> None:
        self.commands.append(msg.data)
        self.applied = msg.data
        self.current_pub.publish(Float64(data=msg.data))
        self.k += 1
        self.sample()


def _run(tmp_path, params, stop_after=None, gain=10.0):
    out = tmp_path / 'bag'
    with RosTestNode('responder') as ros:
        plant = Responder(ros, gain)
        with NodeProcess('excite', params={'output': str(out), 'use_sim_time': True,
                                           **params}) as proc:
            assert ros.spin_until(plant.ready, 20.0), proc.output()
            ros.spin_for(0.3)
            plant.sample()
            # + 1: excite holds 0 A until the responder's first current came (not recorded)
            done = (lambda: not proc.alive()) if stop_after is None else (
                lambda: len(plant.commands) >= stop_after + 1)
            ok = ros.spin_until(lambda: done() or not proc.alive(), 60.0)
            if stop_after is not None:
                proc.signal(signal.SIGINT)
                ros.spin_until(lambda: not proc.alive(), 10.0)
            proc.proc.wait(10)
            assert ok, proc.output()
            return out, plant, proc.proc.returncode, proc.output()


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_excite_lockstep_records_one_command_per_sample(tmp_path, storage):
    out, plant, code, log = _run(tmp_path, {'samples': 120, 'storage': storage, 'seed': 7})
    assert code == 0, log
    expected = prs_levels(120, [0.0, 0.1, 0.2, 0.3, 0.4], 20, 100, seed=7)
    # the responder publishes current only to answer a command: 0 A until one came
    h = held(plant.commands, 120)
    assert plant.commands[h:h + 120] == pytest.approx(list(expected))
    assert plant.commands[-1] == 0.0               # the run ends at 0 A
    assert (out / 'metadata.yaml').exists()
    assert 'version: 9' in (out / 'metadata.yaml').read_text()
    series = read_bag(str(out))
    assert series.storage == storage
    assert len(series.force.value) == 120 and len(series.current.value) == 120
    assert series.force.stamp_ns[0] == h * PERIOD_NS      # the held samples are not recorded
    assert np.all(np.diff(series.force.stamp_ns) == PERIOD_NS)
    # the force answering command k is 10*u[k]: the bag pairs them as the convention says
    from sma_control.ident.align import align
    a = align(series.force.stamp_ns, series.force.value, series.current.log_ns,
              series.current.value)
    assert a.held == 0
    assert np.allclose(a.force[1:], 10.0 * a.current[:-1])


class LateCurrent(Responder):
    """A plant whose ``current`` publisher appears late: answers before that are lost."""

    def __init__(self, ros: RosTestNode) -> None:
        super().__init__(ros)
        ros.node.destroy_publisher(self.current_pub)
        self.current_pub = None
        self.lost = 0

    def ready(self) -> bool:
        return self.force_pub.get_subscription_count() > 0

    def advertise_current(self) -> None:
        self.current_pub = self.ros.node.create_publisher(Float64, 'current', SENSOR_QOS)

    def _on_command(self, msg: Float64) -> None:
        self.commands.append(msg.data)
        self.applied = msg.data
        if self.current_pub is None:
            self.lost += 1
        else:
            self.current_pub.publish(Float64(data=msg.data))
        self.k += 1
        self.sample()


def test_first_command_waits_until_current_is_matched(tmp_path):
    """The first force sample is answered only once the current subscription is matched."""
    out = tmp_path / 'bag'
    with RosTestNode('late_plant') as ros:
        plant = LateCurrent(ros)
        with NodeProcess('excite', params={'output': str(out), 'use_sim_time': True,
                                           'samples': 200}) as proc:
            assert ros.spin_until(plant.ready, 20.0), proc.output()
            ros.spin_for(0.3)
            plant.sample()                  # sample 0, while nothing publishes current
            ros.spin_for(1.5)
            assert plant.commands == [], 'a command was sent before current was matched'
            plant.advertise_current()
            assert ros.spin_until(lambda: not proc.alive(), 60.0), proc.output()
            assert proc.proc.wait(10) == 0, proc.output()
    assert plant.lost == 0
    series = read_bag(str(out))
    assert len(series.force.value) == 200
    assert len(series.current.value) == 200          # every answer recorded
    held(plant.commands, 200)                        # 0 A until a current came, the final 0 A


class DeafCurrent(Responder):
    """A plant whose first ``current`` answers are lost, as before its publisher matched."""

    def __init__(self, ros: RosTestNode, deaf: int = 3) -> None:
        super().__init__(ros)
        self.deaf = deaf

    def _on_command(self, msg: Float64) -> None:
        if self.deaf > 0:       # what a publisher not yet matched to excite does
            self.deaf -= 1
            self.commands.append(msg.data)
            self.applied = msg.data
            self.k += 1
            self.sample()
            return
        super()._on_command(msg)


@pytest.mark.parametrize('mode', ['event', 'timer'])
def test_the_experiment_starts_only_once_a_current_answer_arrived(tmp_path, mode):
    """The plant loses its first answers though excite sees it matched: 0 A till one came."""
    from sma_control.ident.align import align

    out = tmp_path / 'bag'
    with RosTestNode('deaf_plant') as ros:
        plant = DeafCurrent(ros)
        # timer mode ticks on the wall clock (the responder's /clock moves only per command)
        with NodeProcess('excite', params={'output': str(out), 'mode': mode, 'samples': 80,
                                           'use_sim_time': mode == 'event',
                                           'seed': 3}) as proc:
            assert ros.spin_until(plant.ready, 20.0), proc.output()
            ros.spin_for(0.3)
            plant.sample()
            assert ros.spin_until(lambda: not proc.alive(), 60.0), proc.output()
            assert proc.proc.wait(10) == 0, proc.output()
    assert plant.deaf == 0
    h = held(plant.commands, 80)
    assert h >= 4, plant.commands[:8]                   # 3 lost answers, then one that came
    expected = prs_levels(80, [0.0, 0.1, 0.2, 0.3, 0.4], 20, 100, seed=3)
    assert plant.commands[h:h + 80] == pytest.approx(list(expected))
    series = read_bag(str(out))
    # the first current that is not a 0 A answer to the hold answers the first command.
    # A 0 A answer to a hold command still under way at the start arrives after it and
    # is filed first (seen in timer mode, where it is filed at its arrival): a true
    # record, never more of them than holds were sent (docs/reliability.md, "Timer mode
    # files every message at its arrival"); expected[0] is 0.4 A here
    lead = int(np.argmax(series.current.value != 0.0))
    assert len(series.current.value) >= 80 and expected[0] > 0.0
    assert series.current.value[lead] == expected[0]
    assert lead <= h, (lead, h, mode)
    if mode == 'event':       # force-paced: every sample and every answer, on one grid
        assert len(series.force.value) == len(series.current.value) == 80
        a = align(series.force.stamp_ns, series.force.value, series.current.log_ns,
                  series.current.value)
        assert (a.dropped, a.held, len(a.t)) == (0, 0, 80)


def test_without_a_current_publisher_it_starts_after_the_match_timeout_and_says_so(tmp_path):
    from sma_control.ident.excite_start import MATCH_TIMEOUT
    out = tmp_path / 'bag'
    with RosTestNode('late_plant') as ros:
        plant = LateCurrent(ros)            # never advertises current
        with NodeProcess('excite', params={'output': str(out), 'use_sim_time': True,
                                           'samples': 20}) as proc:
            assert ros.spin_until(plant.ready, 20.0), proc.output()
            ros.spin_for(0.3)
            start = time.monotonic()
            plant.sample()
            assert ros.spin_until(lambda: plant.commands, MATCH_TIMEOUT + 10.0)
            assert time.monotonic() - start >= MATCH_TIMEOUT - 0.5
            assert ros.spin_until(lambda: not proc.alive(), 30.0), proc.output()
    assert 'no publisher of /current matched within 5 s: starting anyway' in proc.output()
    assert len(plant.commands) == 21


def test_independent_reader_accepts_excite_bag(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out, _, code, log = _run(tmp_path, {'samples': 40})
    assert code == 0, log
    with open(next(out.glob('*.mcap')), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
    assert topics == {'/force': 40, '/current': 40, '/current_command': 41}


def test_sigint_closes_bag_readable_up_to_interruption(tmp_path):
    out, plant, code, log = _run(tmp_path, {'samples': 100000}, stop_after=60)
    assert 'interrupted after' in log, log
    series = read_bag(str(out))
    assert 60 <= len(series.force.value) < 100000
    assert plant.commands[-1] == 0.0


def test_existing_output_refused_and_left_alone(tmp_path):
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    with NodeProcess('excite', params={'output': str(out)}) as proc:
        code = proc.proc.wait(30)
    assert code == 2
    assert 'exists; refusing to overwrite' in proc.output()
    assert [p.name for p in out.iterdir()] == ['keep.txt']


def test_output_in_a_missing_or_unwritable_folder_refused_at_start(tmp_path):
    for folder, message in ((tmp_path / 'nope', 'does not exist (create it first)'),
                            ('/sys', 'cannot write in folder /sys (')):
        res = subprocess.run([executable_path('excite'), '--ros-args', '-p',
                              f'output:={folder}/bag'], capture_output=True, text=True,
                             timeout=30, cwd=tmp_path)
        assert res.returncode == 2
        assert f'[excite] error: output {folder}/bag: ' in res.stderr and message in res.stderr
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize('params, message', [
    ({'levels': [0.0, 0.5]}, 'outside [0, max_current = 0.4] A'),
    ({'storage': 'rosbag'}, "storage must be 'mcap' or 'sqlite3'"),
    ({'mode': 'sometimes'}, "mode must be 'event' or 'timer'"),
    ({'hold_min': 6.0}, 'hold_min 6 s exceeds hold_max 5 s'),
    ({'design': 'magic'}, "design must be 'prs' or 'auto'"),
    ({'design': 'auto', 'staircase_hold': 0.2}, 'a stair needs at least 10'),
    ({'design': 'auto', 'max_current': 0.0}, 'the staircase needs max_current > 0 A'),
    ({'design': 'auto', 'auto_holds': [3.0, 1.0]}, 'auto_holds must be two'),
])
def test_invalid_parameters_refused_before_anything_is_written(tmp_path, params, message):
    out = tmp_path / 'bag'
    with NodeProcess('excite', params={'output': str(out), **params}) as proc:
        code = proc.proc.wait(30)
    assert code == 2 and message in proc.output(), proc.output()
    assert not out.exists()


def test_no_plant_gives_up_and_removes_empty_bag(tmp_path):
    out = tmp_path / 'bag'
    start = time.monotonic()
    with NodeProcess('excite', params={'output': str(out), 'start_timeout': 1.0}) as proc:
        code = proc.proc.wait(30)
    assert code == 2 and 'no force samples' in proc.output()
    assert not out.exists()
    assert time.monotonic() - start < 30


def test_timer_mode_against_sim_plant_on_wall_time(tmp_path):
    # mode:=timer sends a command every 1/sample_rate s whatever the plant does
    # (a rig with its own sampling); here against the real sim_plant.
    from sma_control.ident.excitation import PrsDesign

    out = tmp_path / 'bag'
    with NodeProcess('sim_plant', params={'sample_rate': 20.0}) as plant, \
            NodeProcess('excite', params={'output': str(out), 'mode': 'timer', 'samples': 30,
                                          'sample_rate': 20.0, 'seed': 5}) as ex:
        code = ex.proc.wait(60)
        assert code == 0, ex.output() + plant.output()
    series = read_bag(str(out), current_topics=('current_command',))
    expected = PrsDesign(samples=30, sample_rate=20.0, seed=5).sequence()
    assert list(series.current.value[:30]) == pytest.approx(list(expected))
    span = (series.current.log_ns[29] - series.current.log_ns[0]) * 1e-9
    assert span == pytest.approx(29 / 20.0, abs=0.5)       # 20 Hz on the wall clock
    assert len(series.force.value) >= 20                      # the plant was recorded too


# -- design:=auto ------------------------------------------------------------------------
AUTO = {'design': 'auto', 'staircase_steps': 2, 'staircase_hold': 1.0, 'samples': 60,
        'seed': 4, 'max_current': 0.3}


def test_design_auto_sends_the_staircase_then_the_designed_prs(tmp_path):
    from sma_control.ident.excite_record import read_record
    from sma_control.ident.excitation import PrsDesign
    from sma_control.ident.staircase import StaircaseDesign

    out, plant, code, log = _run(tmp_path, AUTO)
    assert code == 0, log
    stairs = StaircaseDesign(max_current=0.3, steps=2, hold=1.0).sequence()
    h = held(plant.commands, 160)
    assert plant.commands[h:h + 100] == pytest.approx(list(stairs))
    assert 'force moves in 0.000-0.300 A' in log and 'main sequence: levels' in log, log
    assert '160 commands (100 staircase + 60 main)' in log
    record = read_record(str(out))
    assert (record.design, record.staircase_samples, record.samples) == ('auto', 100, 60)
    assert record.main_start_ns == (h + 100) * PERIOD_NS    # the sample main[0] answers
    assert record.findings['band'] == [0.0, 0.3] and record.error == ''
    assert record.levels == pytest.approx((0.0, 0.075, 0.15, 0.225, 0.3))   # levels ignored
    main = PrsDesign(samples=60, levels=record.levels, hold_min=record.hold_min,
                     hold_max=record.hold_max, sample_rate=20.0, seed=4).sequence()
    assert plant.commands[h + 100:h + 160] == pytest.approx(list(main))
    assert max(plant.commands) <= 0.3 and plant.commands[-1] == 0.0
    assert len(read_bag(str(out)).force.value) == 160


def test_design_auto_says_when_the_plant_samples_at_another_rate(tmp_path):
    out, plant, code, log = _run(tmp_path, {**AUTO, 'sample_rate': 10.0})   # responder: 20 Hz
    assert code == 0, log
    assert 'the force samples came at 20 Hz, not sample_rate = 10 Hz' in log, log
    assert 'set sample_rate:=20' in log


def test_design_auto_on_a_flat_plant_stops_with_the_reason_and_keeps_the_staircase(tmp_path):
    from sma_control.ident.excite_record import read_record

    out, plant, code, log = _run(tmp_path, AUTO, gain=0.0)
    assert code == 2, log
    assert 'design:=auto: the force did not move during the staircase' in log, log
    assert 'the staircase is kept in' in log
    record = read_record(str(out))
    assert 'did not move' in record.error and record.main_start_ns is None
    assert len(read_bag(str(out)).force.value) == 101
    assert plant.commands[-1] == 0.0 and held(plant.commands, 100) >= 1


def test_design_auto_interrupted_in_the_staircase_says_so(tmp_path):
    from sma_control.ident.excite_record import RecordError, main_start_index, read_record

    out, plant, code, log = _run(tmp_path, {**AUTO, 'staircase_hold': 10.0}, stop_after=60)
    assert 'interrupted after' in log and 'of 1060 commands' in log, log
    record = read_record(str(out))
    assert record.error == 'interrupted during the staircase'
    with pytest.raises(RecordError, match='no main part'):
        main_start_index(None, record)
    assert plant.commands[-1] == 0.0


def answers_per_sample(path: str) -> str:
    """Say where a bag has other than one current and one command after a force sample."""
    series = read_bag(path)
    commands = read_bag(path, current_topics=('current_command',)).current
    f = np.asarray(series.force.stamp_ns)
    odd = []
    for name, log in (('current', series.current.log_ns), ('command', commands.log_ns)):
        counts = np.bincount(np.searchsorted(f, np.asarray(log), side='right'),
                             minlength=len(f) + 1)
        bad = [(int(k) - 1, int(counts[k])) for k in np.flatnonzero(counts != 1)]
        odd.append(f'{name}: {len(log)} for {len(f)} samples; (sample, count) where not '
                   f'one: {bad[:20]}')
    return '; '.join(odd)


@pytest.mark.parametrize('preset, hold, band, settling', [
    ('paper_rig', 10.0, (0.10, 0.40), (1.5, 3.0)),
    ('flexinol_ht', 20.0, (0.25, 0.40), (4.0, 10.0)),
])
def test_design_auto_on_sim_plant_in_lockstep(tmp_path, preset, hold, band, settling):
    # the whole experiment against the simulated wire on simulated time; identify reads it
    import subprocess

    from sma_control.rosutil.node_process import executable_path
    from sma_control.ident.align import align
    from sma_control.ident.excite_record import main_part, read_record

    out = tmp_path / 'bag'
    stairs = 17 * int(hold * 20)
    with NodeProcess('sim_plant', params={'preset': preset, 'seed': 2, 'lockstep': True,
                                          'use_sim_time': True}) as plant, \
            NodeProcess('excite', params={'output': str(out), 'use_sim_time': True,
                                          'design': 'auto', 'staircase_hold': hold,
                                          'samples': 1500, 'seed': 1}) as ex:
        code = ex.proc.wait(120)
        assert code == 0, ex.output() + plant.output()
    log = ex.output()
    record = read_record(str(out))
    f = record.findings
    assert f['band'] == pytest.approx(list(band)), log
    assert settling[0] < f['settling_time'] < settling[1], log
    assert f'force moves in {band[0]:.3f}-{band[1]:.3f} A' in log
    assert (record.staircase_samples, record.samples) == (stairs, 1500)
    assert min(record.levels) == 0.0 and max(record.levels) <= 0.4
    assert all(x == 0.0 or x >= band[0] for x in record.levels)
    series = read_bag(str(out))
    aligned = align(series.force.stamp_ns, series.force.value, series.current.log_ns,
                    series.current.value)
    # excite held 0 A until sim_plant's current reached it: every force sample and the
    # current answering it are in the bag, no leading sample dropped
    assert (len(aligned.t), aligned.dropped) == (stairs + 1500, 0), log
    # one current per sample, except 0 A answers to the hold delivered late: when
    # excite's current reader matched sim_plant's writer late, the reliable protocol
    # delivers the backlog at once, the first one starts the experiment and the rest
    # are filed just after its first sample (seen: 5006 for 4900 in CI, 8304 for 8300
    # here; docs/reliability.md, "Late answers to the hold")
    f = np.asarray(series.force.stamp_ns)
    after = np.searchsorted(f, series.current.log_ns, side='right') - 1
    assert after.min() >= 0, answers_per_sample(str(out))     # none before the first sample
    per_sample = np.bincount(after, minlength=len(f))
    extra = int(per_sample[0]) - 1
    assert per_sample[0] >= 1, answers_per_sample(str(out))
    assert list(series.current.value[:extra]) == [0.0] * extra, answers_per_sample(str(out))
    # every answer is in the bag: one current per sample after the first ...
    assert int(per_sample[1:].sum()) == len(f) - 1, answers_per_sample(str(out))
    # ... but force and current are two topics, delivered in no common order
    # (docs/reliability.md): a current that reaches excite after a later force sample
    # is filed late, leaving its own sample without one (align holds the previous
    # value there).  Seen in CI: the current of sample 5892 filed after sample 5898
    # (a reliable resend), 1 in 8300; the 3 allowed are the held samples below.
    late = np.flatnonzero(per_sample[1:] == 0)
    assert len(late) <= 3 and per_sample[1:].max() <= 1 + len(late), \
        answers_per_sample(str(out))
    assert aligned.held <= 3, aligned.notes
    main = main_part(aligned, record)
    assert len(main.t) == 1500
    assert set(np.round(main.current, 6)) <= set(np.round(record.levels, 6))
    for part, samples in (('auto', 1500), ('whole', len(aligned.t))):
        res = subprocess.run([executable_path('identify'), '--ros-args', '-p', f'bag:={out}',
                              '-p', 'model:=linear', '-p', f'part:={part}'],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        assert f'{samples} samples at 20 Hz' in res.stdout, res.stdout
        assert ('staircase samples before it are left out' in res.stdout) == (part == 'auto')


def test_design_auto_in_timer_mode_against_sim_plant_on_wall_time(tmp_path):
    # timer mode pairs each staircase command with the newest force when the next is due
    from sma_control.ident.excite_record import read_record

    out = tmp_path / 'bag'
    with NodeProcess('sim_plant', params={'sample_rate': 50.0}) as plant, \
            NodeProcess('excite', params={'output': str(out), 'mode': 'timer',
                                          'sample_rate': 50.0, 'design': 'auto',
                                          'staircase_steps': 2, 'staircase_hold': 1.0,
                                          'samples': 25}) as ex:
        code = ex.proc.wait(60)
        assert code == 0, ex.output() + plant.output()
    record = read_record(str(out))
    assert record.staircase_samples == 250 and record.main_start_ns is not None
    assert record.findings['band'][1] == pytest.approx(0.4), ex.output()
    series = read_bag(str(out), current_topics=('current_command',))
    assert len(series.current.value) == 250 + 25 + 1        # and the final 0 A
    stamps = series.force.stamp_ns
    assert stamps[0] < record.main_start_ns <= stamps[-1]


@pytest.mark.parametrize('mode', ['event', 'timer'])
def test_on_the_hardware_node_every_sample_and_answer_is_recorded(tmp_path, mode):
    # hardware (serial driver, the rig emulator) publishes current for every command it
    # applies (and the current held at a sample no command preceded): excite holds 0 A
    # until one came, then records the whole experiment
    from sma_hw.emulator import RigEmulator

    out = tmp_path / 'bag'
    with RigEmulator('paper_rig') as emu:
        s = emu.scales
        rig = {'driver': 'serial', 'serial.port': emu.port, 'autostart': True,
               'force_gain': 1.0 / s.counts_per_newton, 'force_offset': float(s.adc_zero),
               'current_gain': s.counts_per_amp, 'max_current': 0.4, 'sample_rate': 20.0}
        with NodeProcess('hardware', params=rig) as hw, \
                NodeProcess('excite', params={'output': str(out), 'mode': mode,
                                              'samples': 40, 'seed': 2}) as ex:
            code = ex.proc.wait(60)
            assert code == 0, ex.output() + hw.output()
    series = read_bag(str(out))
    commands = read_bag(str(out), current_topics=('current_command',)).current.value
    expected = prs_levels(40, [0.0, 0.1, 0.2, 0.3, 0.4], 20, 100, seed=2)
    assert list(commands[:40]) == pytest.approx(list(expected)) and commands[40] == 0.0
    # the first answer is in; before it only the 0 A the rig held (published at a sample
    # that no command preceded, as on an idle rig)
    values = [float(v) for v in series.current.value]
    first = next(i for i, v in enumerate(values) if v == pytest.approx(expected[0]))
    assert values[:first] == [0.0] * first, values[:first + 1]
    if mode == 'event':      # the first current answers the first sample: none dropped
        # (no align, and no bound by the second sample: a loaded machine can delay the
        # rig's wall-clock timer, which then takes two samples microseconds apart)
        # The rig publishes one current or more in every sample interval (an answer that
        # comes after the next sample follows the value it held and published there).
        # excite files a current just after the newest force sample *it received*, and
        # force and current are two topics whose messages DDS delivers in no common
        # order: a current that reaches excite after the next force sample is filed one
        # interval late (CI: none in the first interval, two in the second). So every
        # current is in the bag, but not always in the interval it was published in.
        f, c = series.force.stamp_ns, series.current.log_ns
        assert len(f) == 40 and len(c) >= 40 and f[0] <= c[0]
    else:
        assert len(series.current.value) >= 40
