"""
``excite``: the paper's identification experiment, recorded to a rosbag2 bag.

Open loop, it drives ``current_command`` and records ``force``, ``current``
and ``current_command`` into a new rosbag2 bag (mcap or sqlite3) that
``ros2 bag`` and ``identify`` read.  The node only translates topics,
timers, parameters and the bag: the experiment (``design:=prs``: the PRS;
``design:=auto``: a staircase, then a PRS designed from what it found) is
``sma_control.ident.experiment``, the start (matching, then 0 A until the
plant's first ``current`` arrives) ``sma_control.ident.excite_start``, the
bag ``sma_control.ident.bag_writer`` and what ran, in the bag's
``custom_data``, ``sma_control.ident.excite_record``.

Two ways to pace the commands (``mode``):

* ``event`` (default): one command per force sample, sent as soon as the
  sample arrives: lockstep with ``sim_plant lockstep:=true``, the rig's own
  rate on ``hardware``.  A force message is logged at its acquisition stamp
  and the current and command that answer it just after that stamp (on
  simulated time the /clock of the next sample can reach this node before
  this sample's ``current``: the node clock would misfile it by a sample).
* ``timer``: a command every 1/``sample_rate`` s of the node clock; every
  message is logged at the node clock's time of arrival, as ``ros2 bag
  record`` would.

The bag is created at start (an existing one is never overwritten) and
closed on completion, SIGINT or SIGTERM, so it is readable up to the
interruption; the node then sends 0 A.  Killed outright (SIGKILL, a power
cut), it keeps what it recorded up to its last chunk, at most 300 messages
or 0.5 s before the end (``rosbag_writer.ChunkPolicy``).
"""
import time
from typing import Optional

from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float64

from sma_control.ident.auto_design import AutoOptions
from sma_control.ident.bag_io import decode_force
from sma_control.ident.bag_writer import BagWriteError, ExperimentBag, STORAGES
from sma_control.ident.excitation import PrsDesign
from sma_control.ident.excite_start import Discovery, StartGate
from sma_control.ident.experiment import DesignError, Experiment, ExperimentPlan
from sma_control.ident.staircase import StaircaseDesign
from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import ConfigurationError, main_for

MODES = ('event', 'timer')
#: s, the longest wait for the readers to acknowledge the last 0 A before the node goes
ZERO_ACK_WAIT = 0.5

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


def _plan(v: Values) -> ExperimentPlan:
    """Return the experiment the parameters describe."""
    return ExperimentPlan(
        design=v['design'],
        prs=PrsDesign(samples=v['samples'], levels=tuple(v['levels']), hold_min=v['hold_min'],
                      hold_max=v['hold_max'], sample_rate=v['sample_rate'], seed=v['seed']),
        staircase=StaircaseDesign(max_current=v['max_current'], steps=v['staircase_steps'],
                                  hold=v['staircase_hold'], sample_rate=v['sample_rate']),
        auto=AutoOptions(band_levels=v['band_levels'], holds=tuple(v['auto_holds'])),
        max_current=v['max_current'], paced_by_force=v['mode'] == 'event')


def _validate(v: Values) -> Optional[str]:
    if v['storage'] not in STORAGES:
        return f"storage must be 'mcap' or 'sqlite3', got {v['storage']!r}"
    if v['mode'] not in MODES:
        return f"mode must be 'event' or 'timer', got {v['mode']!r}"
    return _plan(v).validate()


class ExciteNode(Node):
    """Send the experiment's commands, record force/current/current_command, close the bag."""

    def __init__(self) -> None:
        super().__init__('excite', **node_options())
        self.bag: Optional[ExperimentBag] = None
        self.params = ParameterSet(self, SPECS, _validate, self._apply)
        v = self.params.values
        self.experiment = Experiment(_plan(v))
        self.path = v['output'] or time.strftime('excite_%Y%m%d-%H%M%S')
        self.event_mode = v['mode'] == 'event'
        self.finished = False
        name = self.resolve_topic_name
        self.start = StartGate(time.monotonic(), v['start_timeout'], name(topics.FORCE),
                               name(topics.CURRENT_COMMAND))
        self._pending_force: Optional[bytes] = None   # event mode: arrived while matching
        self._hold_answers = 0     # currents recorded before the first experiment command
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._open_bag(v['storage'])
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
        self.get_logger().info(f'recording to {self.path} ({v["storage"]}, {v["mode"]} '
                               f'mode, {self.experiment.plan.describe()})')

    def _apply(self, values: Values) -> None:
        pass   # every parameter is read-only: the experiment is fixed at start

    # -- bag -------------------------------------------------------------------------
    def _open_bag(self, storage: str) -> None:
        name = self.resolve_topic_name
        try:
            self.bag = ExperimentBag(self.path, storage, name(topics.FORCE),
                                     name(topics.CURRENT), name(topics.CURRENT_COMMAND),
                                     stamps=self.event_mode)
        except BagWriteError as exc:
            raise ConfigurationError(str(exc)) from None

    def _close_bag(self) -> None:
        """Store the record in custom_data (metadata.yaml) and close the bag."""
        self.bag.set_custom_data(self.experiment.record.custom_data())
        self.bag.close()

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _recording(self) -> bool:
        return self.bag is not None and self.bag.is_open

    # -- callbacks -------------------------------------------------------------------
    def _on_force(self, raw: bytes) -> None:
        if self.finished or not self._recording():
            return
        self.start.on_force()
        if self.event_mode and self.experiment.complete:
            self._finish('done')
            return
        if not self._started():
            if self.event_mode and self.start.phase == 'matching':
                self._pending_force = raw    # answered once everything is matched
            elif self.event_mode:
                self._hold()
            return
        stamp = self.bag.write_force(raw, self._now_ns())
        force = decode_force(raw)[1] if self.experiment.designing else float('nan')
        self.experiment.on_force(stamp, force)
        if self.event_mode:
            self._next()

    def _on_current(self, raw: bytes) -> None:
        self.start.on_current()
        if self.start.started and self._recording() and not self.finished:
            self.bag.write_current(raw, self._now_ns())
            self.experiment.on_current()
            if self.experiment.sent == 0:
                self._hold_answers += 1      # filed, but answers no experiment command
            if not self.event_mode and self._answered_all():
                self._finish('done')

    def _answered_all(self) -> bool:
        """Timer mode: every command sent and as many answers to them recorded."""
        e = self.experiment
        return e.complete and e.currents - self._hold_answers >= e.sent

    def _on_tick(self) -> None:
        if self.finished or not self._recording():
            return
        if not self._started():
            if self.start.phase == 'holding':
                self._hold()
            return
        if self.experiment.complete:
            # the last answer may still be under way: it ends the run when it comes
            # (_on_current), or FINISH_WAIT after the last command (_on_wall_tick)
            if self._answered_all():
                self._finish('done')
            return
        self._next()

    def _on_wall_tick(self) -> None:
        """Start timeout, the wait for the last answer, progress diagnostics."""
        now = time.monotonic()
        if self._pending_force is not None and not self.finished:
            self._started()
            if self.start.phase != 'matching':
                raw, self._pending_force = self._pending_force, None
                self._on_force(raw)
        reason = self.start.abandon_reason(now, self.pub.get_subscription_count() >= 1)
        if reason:
            self._abandon(reason)
        if not self.finished and self.experiment.last_answer_overdue(now):
            self._finish('done')
        if self.start.started and not self.finished:
            e = self.experiment
            self.diagnostics.update_values(
                sent=e.sent, samples=e.record.samples,
                staircase_samples=e.record.staircase_samples, phase=e.phase,
                force_recorded=e.forces, current_recorded=e.currents)
        if self._recording():
            self.bag.tick()      # a chunk never waits long for the next message

    # -- experiment ------------------------------------------------------------------
    def _started(self) -> bool:
        """Advance the start (matching, holding 0 A); return True once the experiment runs."""
        gate = self.start
        if gate.started:
            return True
        before = gate.phase
        current_matched = self._current_sub.get_publisher_count() >= 1
        unmatched = [self.resolve_topic_name(topic) for topic, matched in
                     ((topics.FORCE, self._force_sub.get_publisher_count() >= 1),
                      (topics.CURRENT, current_matched)) if not matched]
        warning = gate.poll(time.monotonic(), Discovery(
            self.pub.get_subscription_count() >= 1, unmatched, current_matched))
        if warning:
            self.get_logger().warning(warning)
        if gate.phase == 'holding' and before == 'matching':
            self.diagnostics.set(OK, 'holding 0 A until the plant answers with current',
                                 {'bag': self.path})
        if gate.started:
            self.diagnostics.set(OK, 'recording', {'bag': self.path})
            self.get_logger().info('plant found: experiment starts')
        return gate.started

    def _hold(self) -> None:
        """Answer with 0 A, not recorded: the plant's answers do not reach excite yet."""
        self.pub.publish(Float64(data=self.start.hold()))

    def _next(self) -> None:
        """Send the experiment's next command, or finish when it is complete."""
        try:
            step = self.experiment.next_command()
        except DesignError as exc:
            self._finish('design:=auto stopped after the staircase')
            raise ConfigurationError(f'design:=auto: {exc}; the staircase is kept in '
                                     f'{self.path}') from None
        for line in step.log:
            self.get_logger().info(line)
        if step.command is None:
            self._finish('done')
            return
        self.pub.publish(Float64(data=float(step.command)))
        self.bag.write_command(step.command, self._now_ns())

    def _finish(self, why: str) -> None:
        if self.finished:
            return
        self.finished = True
        self._send_zero()
        if self._recording():
            self.bag.write_command(0.0, self._now_ns())
            self._close_bag()
        self.diagnostics.set(OK, why, {'bag': self.path})
        e = self.experiment
        self.get_logger().info(
            f'{why}: {e.sent} commands{e.parts()}, {e.forces} force and '
            f'{e.currents} current samples recorded in {self.path}')
        self.context.try_shutdown()

    def _send_zero(self) -> None:
        """
        Publish 0 A and wait (at most ZERO_ACK_WAIT) until every reader has it.

        The node is destroyed right after: a reliable message still in the
        writer's history then never reaches the rig (CI: the responder's last
        command was 0.4 A after a SIGTERM), and only its watchdog would stop it.
        """
        self.pub.publish(Float64(data=0.0))
        self.pub.wait_for_all_acked(Duration(seconds=ZERO_ACK_WAIT))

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
            self._send_zero()
        except Exception:   # noqa: BLE001  (context may be gone; the bag matters more)
            pass
        if self._recording():
            self.bag.write_command(0.0, self._now_ns())
            self.experiment.interrupt()
            self._close_bag()
            self.diagnostics.level = WARN
            print(f'[excite] interrupted after {self.experiment.sent} of '
                  f'{self.experiment.planned} commands; bag closed: {self.path}', flush=True)


main = main_for(ExciteNode)
