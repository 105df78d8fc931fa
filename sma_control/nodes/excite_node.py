"""
``excite``: the paper's identification experiment, recorded to a rosbag2 bag.

Open loop, it drives ``current_command`` with a multi-level pseudo-random
sequence (``sma_control.ident.excitation``) and records ``force``,
``current`` and ``current_command`` into a rosbag2 bag (mcap by default,
sqlite3 on request) that ``ros2 bag`` and ``identify`` read.

Two ways to pace the commands (``mode``):

* ``event`` (default): one command per force sample, sent as soon as the
  sample arrives, so it runs in lockstep with ``sim_plant lockstep:=true``
  (which advances only when the command for the last sample came) and at the
  rig's own rate on ``hardware``.  The force samples are the time base: a
  force message is logged at its acquisition stamp and the current and
  command that answer it just after that stamp.  On simulated time the
  /clock update of the next sample can reach this node before the ``current``
  message of this one, so the node clock would misfile it by a sample.
* ``timer``: a command every 1/``sample_rate`` s of the node clock, whatever
  the force source does; everything is logged at the node clock's time of
  arrival, as ``ros2 bag record`` would.

Two experiments (``design``):

* ``prs`` (default): the PRS over ``levels`` with holds of ``hold_min`` to
  ``hold_max``, ``samples`` commands.
* ``auto``: first a staircase from 0 to ``max_current`` and back
  (``sma_control.ident.staircase``), recorded in the same bag; when it ends
  the node finds where the force moves and how fast it settles, prints it,
  designs the main PRS from it (``sma_control.ident.auto_design``: levels in
  that band plus 0 A, holds of ``auto_holds`` settling times) and runs its
  ``samples`` commands.

What ran (design, both parts' lengths, the stamp where the main part starts,
the findings) is stored in the bag's ``metadata.yaml`` ``custom_data``
(``sma_control.ident.excite_record``).  The bag is created at start (an
existing one is never overwritten) and closed on completion, SIGINT or
SIGTERM, so it is readable up to the interruption; the node then sends 0 A.

The first command goes out only when it and its answers can be recorded:
``current_command`` has a subscriber and the ``force`` and ``current``
subscriptions are matched to a publisher (a ``current`` message published
before discovery matched it would never reach the bag), or, for the
latter, ``MATCH_TIMEOUT`` passed (then with a warning).  In event mode the
force sample that arrived meanwhile is answered then.
"""
from dataclasses import replace
import time
from typing import List, Optional

from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64

from sma_control.ident.auto_design import (AutoOptions, describe_design,
                                           design_from_findings)
from sma_control.ident.bag_io import decode_force
from sma_control.ident.bag_writer import BagWriteError, ExperimentBag, STORAGES
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.excite_record import DESIGNS, ExciteRecord
from sma_control.ident.staircase import (StaircaseDesign, StaircaseError, analyse_staircase,
                                         format_findings)
from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from sma_control.rosutil.params import ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import ConfigurationError, main_for

MODES = ('event', 'timer')
#: wall time after the last command to wait for its current/force answer [s]
FINISH_WAIT = 1.0
#: wall time to wait, once a plant answers, for the force and current subscriptions to be
#: matched to a publisher; then the experiment starts anyway, with a warning [s]
MATCH_TIMEOUT = 5.0

#: excite's experiment when no parameter says otherwise
DEFAULT_DESIGN = PrsDesign()
#: design:=auto's probe and its use when no parameter says otherwise
DEFAULT_STAIRCASE = StaircaseDesign()
DEFAULT_AUTO = AutoOptions()

PURPOSE = ("The identification experiment: drive 'current_command' open loop with a "
           'multi-level pseudo-random sequence (levels, hold_min..hold_max; design:=auto: '
           'a staircase first, then a sequence designed from it) and record '
           "'force', 'current' and 'current_command' into a new rosbag2 bag for identify. "
           'It drives a real rig if one is active: levels never exceed max_current. 0 A '
           'at the end and on SIGINT/SIGTERM; the bag stays readable.')

SPECS = [
    ParamSpec('output', '', "bag folder to create ('' -> excite_YYYYmmdd-HHMMSS); never "
              'overwritten', read_only=True),
    ParamSpec('storage', 'mcap', "rosbag2 storage: 'mcap' or 'sqlite3'", read_only=True,
              constraints='mcap | sqlite3'),
    ParamSpec('mode', 'event', "'event': one command per force sample (lockstep); 'timer': "
              'a command every 1/sample_rate s', read_only=True, constraints='event | timer'),
    ParamSpec('design', 'prs', "'prs': the PRS over levels with hold_min..hold_max; 'auto': "
              'a staircase first, then a PRS designed from what it found', read_only=True,
              constraints='prs | auto'),
    ParamSpec('samples', DEFAULT_DESIGN.samples,
              'number of commands of the (main) PRS (= force samples recorded in event mode; '
              'design:=auto records the staircase before them)', read_only=True,
              value_range=(2, 1_000_000_000)),
    ParamSpec('sample_rate', DEFAULT_DESIGN.sample_rate, 'command rate in timer mode; '
              'converts hold times to samples in both modes', read_only=True,
              value_range=(0.1, 100000.0), unit='Hz'),
    ParamSpec('levels', list(DEFAULT_DESIGN.levels), 'current levels the sequence jumps '
              'between', read_only=True, unit='A'),
    ParamSpec('hold_min', DEFAULT_DESIGN.hold_min, 'shortest time a level is held',
              read_only=True, value_range=(0.0, 3600.0), unit='s'),
    ParamSpec('hold_max', DEFAULT_DESIGN.hold_max, 'longest time a level is held',
              read_only=True, value_range=(0.0, 3600.0), unit='s'),
    ParamSpec('seed', DEFAULT_DESIGN.seed, 'seed of the pseudo-random sequence', read_only=True,
              value_range=(0, 2 ** 31 - 1)),
    ParamSpec('max_current', 0.4, 'no level may exceed this; the top stair of design:=auto',
              read_only=True, value_range=(0.0, 10.0), unit='A'),
    ParamSpec('staircase_steps', DEFAULT_STAIRCASE.steps, 'design:=auto: stairs from 0 to '
              'max_current (then as many back down to 0)', read_only=True,
              value_range=(2, 1000)),
    ParamSpec('staircase_hold', DEFAULT_STAIRCASE.hold, 'design:=auto: time each stair is '
              'held', read_only=True, value_range=(0.0, 3600.0), unit='s'),
    ParamSpec('band_levels', DEFAULT_AUTO.band_levels, 'design:=auto: main-sequence levels '
              'spread over the band where the force moves (0 A is added)', read_only=True,
              value_range=(2, 100)),
    ParamSpec('auto_holds', list(DEFAULT_AUTO.holds), 'design:=auto: shortest and longest '
              'main-sequence hold, in settling times (the staircase\'s 63 % time)',
              read_only=True),
    ParamSpec('start_timeout', 30.0, 'give up (exit 2, bag removed) if no force sample '
              'arrives within this wall time; 0 waits forever', read_only=True,
              value_range=(0.0, 86400.0), unit='s'),
]


def _staircase(v: Values) -> StaircaseDesign:
    return StaircaseDesign(max_current=v['max_current'], steps=v['staircase_steps'],
                           hold=v['staircase_hold'], sample_rate=v['sample_rate'])


def _auto_options(v: Values) -> AutoOptions:
    return AutoOptions(band_levels=v['band_levels'], holds=tuple(v['auto_holds']))


def _validate(v: Values) -> Optional[str]:
    if v['storage'] not in STORAGES:
        return f"storage must be 'mcap' or 'sqlite3', got {v['storage']!r}"
    if v['mode'] not in MODES:
        return f"mode must be 'event' or 'timer', got {v['mode']!r}"
    if v['design'] not in DESIGNS:
        return f"design must be 'prs' or 'auto', got {v['design']!r}"
    if v['design'] == 'auto':   # levels and holds come from the staircase
        return _staircase(v).validate() or _auto_options(v).validate()
    levels = v['levels']
    if len(set(levels)) < 2:
        return f'levels needs at least two different currents, got {list(levels)}'
    bad = [x for x in levels if not 0.0 <= x <= v['max_current']]
    if bad:
        return (f'levels {bad} outside [0, max_current = {v["max_current"]:g}] A: the wire '
                f'must never be driven above its rated current')
    if v['hold_min'] > v['hold_max']:
        return f'hold_min {v["hold_min"]:g} s exceeds hold_max {v["hold_max"]:g} s'
    if round(v['hold_min'] * v['sample_rate']) < 1:
        return 'hold_min must be at least one sample period'
    return None


class ExciteNode(Node):
    """Send the commands, record force/current/current_command, close the bag."""

    def __init__(self) -> None:
        super().__init__('excite')
        self.bag: Optional[ExperimentBag] = None
        self.params = ParameterSet(self, SPECS, _validate, self._apply)
        v = self.params.values
        self.record = ExciteRecord(design=v['design'], samples=v['samples'],
                                   sample_rate=v['sample_rate'], seed=v['seed'])
        # the commands to send, in order; design:=auto appends the main part to the
        # staircase once the staircase has been analysed
        self.sequence: List[float] = []
        self._designing = v['design'] == 'auto'
        self._probe: List[float] = []           # design:=auto: the staircase's force answers
        self._latest_force = float('nan')
        self._latest_stamp_ns: Optional[int] = None
        self._first_stamp_ns: Optional[int] = None
        if self._designing:
            staircase = _staircase(v)
            self.sequence = staircase.sequence().tolist()
            self.record = replace(self.record, staircase_samples=staircase.samples,
                                  staircase={'steps': staircase.steps, 'hold': staircase.hold,
                                             'max_current': staircase.max_current})
        else:
            self._use_main(PrsDesign(samples=v['samples'], levels=tuple(v['levels']),
                                     hold_min=v['hold_min'], hold_max=v['hold_max'],
                                     sample_rate=v['sample_rate'], seed=v['seed']))
        self.path = v['output'] or time.strftime('excite_%Y%m%d-%H%M%S')
        self.event_mode = v['mode'] == 'event'
        self.sent = 0                   # commands sent
        self.forces = 0                 # force samples recorded
        self.currents = 0
        self.finished = False
        self.started = False
        self._force_seen = False        # a force sample arrived (start_timeout)
        self._pending_force: Optional[bytes] = None   # event mode: sample k = 0, unanswered
        self._match_since: Optional[float] = None
        self._finish_at: Optional[float] = None
        self._t0 = time.monotonic()
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._open_bag(v['storage'])
        self._store_record()
        self.diagnostics = DiagnosticsPublisher(self)
        self.diagnostics.set(OK, 'waiting for force samples', {'bag': self.path})
        self.pub = self.create_publisher(Float64, topics.CURRENT_COMMAND, SENSOR_QOS)
        # current before force: when both are ready the executor serves current
        # first, so the current answering sample k is filed before sample k+1
        self._current_sub = self.create_subscription(Float64, topics.CURRENT,
                                                     self._on_current, SENSOR_QOS, raw=True)
        self._force_sub = self.create_subscription(WrenchStamped, topics.FORCE,
                                                   self._on_force, SENSOR_QOS, raw=True)
        if not self.event_mode:
            self.create_timer(1.0 / v['sample_rate'], self._on_tick)
        self.create_timer(0.05, self._on_wall_tick, clock=self._wall)
        if self._designing:
            what = (f'design auto: a staircase of {self.record.staircase_samples} samples '
                    f'(0-{v["max_current"]:g} A in {v["staircase_steps"]} stairs of '
                    f'{v["staircase_hold"]:g} s, up and down), then {v["samples"]} samples '
                    f'designed from it')
        else:
            what = f'{v["samples"]} samples, levels {list(v["levels"])} A'
        self.get_logger().info(f'recording to {self.path} ({v["storage"]}, {v["mode"]} '
                               f'mode, {what})')

    def _apply(self, values: Values) -> None:
        pass   # every parameter is read-only: the experiment is fixed at start

    def _use_main(self, design: PrsDesign) -> None:
        """Append the main PRS to the commands and record it."""
        self.sequence.extend(design.sequence().tolist())
        self.record = replace(self.record, levels=tuple(design.levels),
                              hold_min=design.hold_min, hold_max=design.hold_max)
        self._store_record()

    def _store_record(self) -> None:
        """Put the record in the bag's custom_data (written to metadata.yaml on close)."""
        if self.bag is not None:
            self.bag.set_custom_data(self.record.custom_data())

    # -- bag -------------------------------------------------------------------------
    def _open_bag(self, storage: str) -> None:
        name = self.resolve_topic_name
        try:
            self.bag = ExperimentBag(self.path, storage, name(topics.FORCE),
                                     name(topics.CURRENT), name(topics.CURRENT_COMMAND),
                                     stamps=self.event_mode)
        except BagWriteError as exc:
            raise ConfigurationError(str(exc)) from None

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _recording(self) -> bool:
        return self.bag is not None and self.bag.is_open

    # -- callbacks -------------------------------------------------------------------
    def _on_force(self, raw: bytes) -> None:
        if self.finished or not self._recording():
            return
        self._force_seen = True
        if self.event_mode:
            if self.sent >= len(self.sequence) and not self._designing:
                self._finish('done')
                return
            if not self.started:
                if not self._ready_to_start():
                    self._pending_force = raw    # answered once everything is matched
                    return
                self._pending_force = None
                self._start()
        elif not self.started:
            return
        stamp = self.bag.write_force(raw, self._now_ns())
        self.forces += 1
        self._latest_stamp_ns = stamp
        if self._first_stamp_ns is None:
            self._first_stamp_ns = stamp
        if self._designing:
            self._latest_force = decode_force(raw)[1]
        if self.event_mode:
            if self._designing:
                if self.forces > 1:   # force sample k + 1 answers staircase command k
                    self._probe.append(self._latest_force)
                if self.sent == len(self.sequence):
                    self._design_main()
            self._command(self.sequence[self.sent])

    def _on_current(self, raw: bytes) -> None:
        if self.started and self._recording() and not self.finished:
            self.bag.write_current(raw, self._now_ns())
            self.currents += 1

    def _on_tick(self) -> None:
        if self.finished or not self._recording():
            return
        if not self.started:
            if not self._ready_to_start():
                return
            self._start()
        if self._designing:
            if self.sent > 0:   # the newest force answers the previous staircase command
                self._probe.append(self._latest_force)
            if self.sent == len(self.sequence):
                self._design_main()
        if self.sent >= len(self.sequence):
            self._finish('done')
            return
        self._command(self.sequence[self.sent])

    def _on_wall_tick(self) -> None:
        """Start timeout, the wait for the last answer, progress diagnostics."""
        now = time.monotonic()
        timeout = self.params.values['start_timeout']
        if (self._pending_force is not None and not self.started and not self.finished
                and self._ready_to_start()):
            self._on_force(self._pending_force)
        if not self.started and timeout > 0 and now - self._t0 > timeout:
            if not self._force_seen:
                self._abandon(f'no force samples on {self.resolve_topic_name(topics.FORCE)} '
                              f'within {timeout:g} s: is hardware or sim_plant running?')
            if self.pub.get_subscription_count() < 1:
                self._abandon(f'force samples arrive, but nothing subscribes to '
                              f'{self.resolve_topic_name(topics.CURRENT_COMMAND)} within '
                              f'{timeout:g} s: is hardware or sim_plant running?')
        if self.sent >= len(self.sequence) and not self.finished and not self._designing:
            if self._finish_at is None:
                self._finish_at = now + FINISH_WAIT
            elif now >= self._finish_at:
                self._finish('done')
        if self.started and not self.finished:
            self.diagnostics.update_values(
                sent=self.sent, samples=self.record.samples,
                staircase_samples=self.record.staircase_samples,
                phase='staircase' if self.sent < self.record.staircase_samples else 'main',
                force_recorded=self.forces, current_recorded=self.currents)

    # -- experiment ------------------------------------------------------------------
    def _ready_to_start(self) -> bool:
        """
        Return True once the first command can go out and its answers be recorded.

        The command publisher must have a subscriber (else the command is
        lost), and the force and current subscriptions a publisher: answers
        published before discovery matched them never reach the bag.  After
        MATCH_TIMEOUT without the latter, start anyway with a warning.
        """
        if self.pub.get_subscription_count() < 1:
            return False
        unmatched = [self.resolve_topic_name(topic) for topic, sub in
                     ((topics.FORCE, self._force_sub), (topics.CURRENT, self._current_sub))
                     if sub.get_publisher_count() < 1]
        if not unmatched:
            return True
        now = time.monotonic()
        if self._match_since is None:
            self._match_since = now
        if now - self._match_since < MATCH_TIMEOUT:
            return False
        self.get_logger().warning(
            f'no publisher of {" and ".join(unmatched)} matched within {MATCH_TIMEOUT:g} s: '
            f'starting anyway; what it publishes before it is matched is not recorded')
        return True

    def _start(self) -> None:
        self.started = True
        self.diagnostics.set(OK, 'recording', {'bag': self.path})
        self.get_logger().info('plant found: experiment starts')

    def _design_main(self) -> None:
        """design:=auto: analyse the staircase, print the findings, append the main PRS."""
        v = self.params.values
        stairs = self.record.staircase_samples
        try:
            findings = analyse_staircase(self.sequence[:stairs], self._probe, v['sample_rate'])
            main = design_from_findings(findings, v['max_current'], v['samples'],
                                        v['sample_rate'], v['seed'], _auto_options(v))
        except (StaircaseError, ValueError) as exc:
            self.record = replace(self.record, error=str(exc))
            self._store_record()
            self._finish('design:=auto stopped after the staircase')
            raise ConfigurationError(f'design:=auto: {exc}; the staircase is kept in '
                                     f'{self.path}') from None
        self._designing = False
        rate = self._measured_rate()
        if rate and abs(rate / v['sample_rate'] - 1.0) > 0.2:
            findings.notes.append(
                f'the force samples came at {rate:.4g} Hz, not sample_rate = '
                f'{v["sample_rate"]:g} Hz: every time here is off by that ratio (the holds '
                f'in samples are consistent); set sample_rate:={rate:.4g}')
        self.record = replace(self.record, main_start_ns=self._latest_stamp_ns,
                              findings=findings.as_dict())
        self._use_main(main)
        for line in f'{format_findings(findings)}\n{describe_design(main)}'.splitlines():
            self.get_logger().info(line)

    def _measured_rate(self) -> Optional[float]:
        """Force samples per second of the stamps so far (event mode), None if unknown."""
        if not self.event_mode or self._first_stamp_ns is None or self.forces < 3:
            return None
        span = (self._latest_stamp_ns - self._first_stamp_ns) * 1e-9
        return (self.forces - 1) / span if span > 0 else None

    def _command(self, value: float) -> None:
        self.pub.publish(Float64(data=float(value)))
        self.bag.write_command(value, self._now_ns())
        self.sent += 1

    def _finish(self, why: str) -> None:
        if self.finished:
            return
        self.finished = True
        self.pub.publish(Float64(data=0.0))
        if self._recording():
            self.bag.write_command(0.0, self._now_ns())
            self.bag.close()
        self.diagnostics.set(OK, why, {'bag': self.path})
        self.get_logger().info(
            f'{why}: {self.sent} commands{self._parts()}, {self.forces} force and '
            f'{self.currents} current samples recorded in {self.path}')
        self.context.try_shutdown()

    def _planned(self) -> int:
        return self.record.staircase_samples + self.record.samples

    def _parts(self) -> str:
        stairs = self.record.staircase_samples
        if not stairs:
            return ''
        return f' ({min(self.sent, stairs)} staircase + {max(0, self.sent - stairs)} main)'

    def _abandon(self, reason: str) -> None:
        """Nothing was recorded: remove the empty bag and exit with an error."""
        self.finished = True
        self.diagnostics.set(ERROR, reason)
        if self.bag is not None:
            self.bag.discard()
        raise ConfigurationError(reason)

    def on_shutdown(self) -> None:
        """SIGINT/SIGTERM or the end: 0 A, and the bag closed so it is readable."""
        if self.finished:
            return
        self.finished = True
        try:
            self.pub.publish(Float64(data=0.0))
        except Exception:   # noqa: BLE001  (context may be gone; the bag matters more)
            pass
        if self._recording():
            self.bag.write_command(0.0, self._now_ns())
            if self._designing:
                self.record = replace(self.record, error='interrupted during the staircase')
                self._store_record()
            self.bag.close()
            self.diagnostics.level = WARN
            print(f'[excite] interrupted after {self.sent} of {self._planned()} commands; '
                  f'bag closed: {self.path}', flush=True)


main = main_for(ExciteNode)
