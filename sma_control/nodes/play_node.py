"""
The ``play`` node: a bag's topics republished with their recorded timing.

``ros2 bag play`` without rosbag2 (which is apt-only): the bag is read with
the package's reader (``sma_control.ident.bag_replay``, rosbags), and every
message is published, as its recorded bytes, at its log time relative to
the first one, divided by ``rate``.  A worker thread sleeps until each
message is due and publishes it; the executor thread only serves the node's
parameters, so a busy callback never delays a message.

``clock:=true`` publishes ``/clock`` with each message's log time just
before the message, as ``ros2 bag play --clock`` does, so nodes started with
``use_sim_time:=true`` run on the bag's time.  A second source of simulated
time would make two clocks: if another node publishes ``/clock`` (a lockstep
``sim_plant`` does), ``clock:=true`` is refused at start, and a /clock
publisher that discovery finds later stops the replay with the same error.
"""
import importlib
import threading
import time
from typing import Dict, List, Optional

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from sma_control.ident.bag_io import BagError
from sma_control.ident.bag_replay import (bag_topics, BagTopic, due, listing, messages,
                                          select_topics, validate_rate)
from sma_control.rosutil import cli, topics as names
from sma_control.rosutil.errors import ConfigurationError
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import DIAGNOSTICS_QOS, SENSOR_QOS
from sma_control.rosutil.runner import main_for

#: seconds ``clock:=true`` waits for discovery before deciding that no other node owns /clock
CLOCK_CHECK = 2.0
#: seconds between the checks, while playing with clock:=true, for a /clock publisher found late
CLOCK_RECHECK = 0.5
#: the longest a worker sleeps at once, so that Ctrl-C stops it at once
_NAP = 0.05
#: seconds without a newly matched subscriber before the first message is sent
SETTLE = 1.0

PURPOSE = ("Replay a rosbag2 bag (folder or .mcap/.db3 file): publish its topics with their "
           "recorded timing (divided by rate), e.g. a recorded 'reference' into a running "
           'controller, or a whole rig session. Messages are published byte for byte as '
           'recorded, on their recorded names (remap with -r /old:=/new), with the loop\'s '
           'QoS. clock:=true also publishes /clock from the bag, as ros2 bag play --clock '
           'does; it is refused when another node (a lockstep sim_plant) publishes /clock.')

SPECS = (
    ParamSpec('bag', '', 'the bag to replay: a folder with metadata.yaml, or a .mcap/.db3 file',
              read_only=True, constraints='required'),
    ParamSpec('rate', 1.0, 'replay speed: 1.0 as recorded, 2.0 twice as fast',
              constraints='> 0', read_only=True),
    ParamSpec('loop', False, 'start again from the first message after the last, until '
              'stopped', read_only=True),
    ParamSpec('topics', [], "topics to replay, as recorded or by name without namespace "
              "('reference' finds /ns/reference); [] = every topic", element_type=str,
              read_only=True),
    ParamSpec('wait', 5.0, 'before the first message, wait at most this long for every '
              f'replayed topic to have a subscriber and {SETTLE:g} s without a new one (then '
              'start anyway; 0: start at once)',
              constraints='>= 0', unit='s', read_only=True),
    ParamSpec('clock', False, 'publish /clock with each message\'s log time before it '
              '(refused if another node publishes /clock)', read_only=True),
)


class ClockConflict(RuntimeError):
    """Another node publishes /clock while this one was asked to (clock:=true)."""


def validate(values: Values) -> Optional[str]:
    """Return why ``values`` cannot run, or None."""
    if not values['bag']:
        return "bag is required: -p bag:=PATH (a bag folder or a .mcap/.db3 file)"
    if not values['wait'] >= 0.0:
        return f"wait must be >= 0 s, not {values['wait']}"
    return validate_rate(values['rate']) or None


def message_class(msgtype: str) -> type:
    """Return the Python class of ``pkg/msg/Type``; ConfigurationError if not installed."""
    try:
        package, kind, name = msgtype.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        raise ConfigurationError(
            f'cannot replay messages of type {msgtype}: its Python package is not '
            f'installed (choose other topics with -p topics:=[...])') from None


def qos_for(topic: str):
    """Return the QoS a replayed topic is published with (the loop's profiles)."""
    return DIAGNOSTICS_QOS if topic.rstrip('/').endswith(names.DIAGNOSTICS) else SENSOR_QOS


class PlayNode(Node):
    """Publish a bag's messages on time from a worker thread; exit when the bag is done."""

    def __init__(self) -> None:
        super().__init__('play', **node_options())
        self._values: Values = {}
        self._params = ParameterSet(self, SPECS, validate, self._values.update)
        v = self._values
        self.exit_requested = False
        self.exit_code = 0
        try:
            available = bag_topics(v['bag'])
            chosen = select_topics(available, list(v['topics']))
        except BagError as exc:
            raise ConfigurationError(str(exc)) from None
        if v['clock']:
            chosen = [t for t in chosen if t.name.lstrip('/') != names.CLOCK.lstrip('/')]
            self._refuse_second_clock()
        if not any(t.count for t in chosen):
            raise ConfigurationError(f'no messages to replay on {[t.name for t in chosen]}; '
                                     f'{listing(available)}')
        self._topics: List[BagTopic] = chosen
        self._pubs: Dict[str, object] = {
            t.name: self.create_publisher(message_class(t.msgtype), t.name, qos_for(t.name))
            for t in chosen}
        self._clock_pub = (self.create_publisher(ClockMsg, names.CLOCK, SENSOR_QOS)
                           if v['clock'] else None)
        self.played = 0
        self._next_clock_check = 0.0
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._play, daemon=True)
        total = sum(t.count for t in chosen)
        self.get_logger().info(
            f"playing {total} messages of {v['bag']} at rate {v['rate']:g}"
            f"{' (looping)' if v['loop'] else ''}{' with /clock' if v['clock'] else ''}: "
            + ', '.join(f'{t.name} ({t.count})' for t in chosen))
        self._worker.start()

    def _clock_owners(self) -> List[str]:
        """Return the other nodes that publish /clock (names once discovery has them)."""
        me = (self.get_name(), self.get_namespace())
        owners = []
        for info in self.get_publishers_info_by_topic(self.resolve_topic_name(names.CLOCK)):
            if (info.node_name, info.node_namespace) == me:
                continue
            known = not info.node_name.startswith('_NODE_NAME_UNKNOWN')
            owners.append(f'{info.node_namespace.rstrip("/")}/{info.node_name}' if known
                          else 'another node')
        return owners

    def _clock_refusal(self, owners: List[str]) -> str:
        return (f"clock:=true refused: {', '.join(sorted(set(owners)))} already publishes "
                f'{self.resolve_topic_name(names.CLOCK)} (a lockstep sim_plant owns simulated '
                'time); two clocks would make time jump: replay without clock:=true, or stop '
                'that node')

    def _refuse_second_clock(self) -> None:
        """Raise ConfigurationError if another node publishes /clock (waits for discovery)."""
        end = time.monotonic() + CLOCK_CHECK
        while True:
            owners = self._clock_owners()
            if owners and ('another node' not in owners or time.monotonic() >= end):
                raise ConfigurationError(self._clock_refusal(owners))
            if time.monotonic() >= end:
                return
            time.sleep(0.1)

    def _play(self) -> None:
        v = self._values
        wanted = [t.name for t in self._topics]
        self._wait_for_subscribers(v['wait'])
        try:
            while not self._stop.is_set():
                self._one_pass(v['bag'], wanted, v['rate'])
                if not v['loop']:
                    break
        except BagError as exc:
            cli.print_error(str(exc), 'play')
            self.exit_code = 1
        except ClockConflict as exc:
            cli.print_error(str(exc), 'play')
            self.exit_code = 2
        if not self._stop.is_set():
            self.get_logger().info(f'played {self.played} messages')
        self.exit_requested = True

    def _wait_for_subscribers(self, timeout: float) -> None:
        """
        Wait (at most ``timeout`` s) for subscribers on every topic, then SETTLE s without news.

        Discovery matches a bag's subscribers one participant at a time; the
        pause after the last new match keeps the first messages from reaching
        only the readers that happened to match first.
        """
        if timeout <= 0.0:
            return
        end = time.monotonic() + timeout
        counts = None
        quiet_since = time.monotonic()
        while time.monotonic() < end and not self._stop.is_set():
            now = [p.get_subscription_count() for p in self._pubs.values()]
            if now != counts:
                counts, quiet_since = now, time.monotonic()
            if all(counts) and time.monotonic() - quiet_since >= SETTLE:
                return
            time.sleep(_NAP)
        lonely = [t for t, p in self._pubs.items() if p.get_subscription_count() == 0]
        if lonely:
            self.get_logger().info(f'no subscriber after {timeout:g} s on '
                                   f'{", ".join(lonely)}: playing anyway')

    def _one_pass(self, bag: str, wanted: List[str], rate: float) -> None:
        start = None
        first = 0
        for topic, log_ns, raw in messages(bag, wanted):
            if start is None:
                start, first = time.monotonic(), log_ns
            at = start + due(log_ns, first, rate)
            while not self._stop.is_set():
                left = at - time.monotonic()
                if left <= 0.0:
                    break
                time.sleep(min(left, _NAP))
            if self._stop.is_set():
                return
            if self._clock_pub is not None:
                if time.monotonic() >= self._next_clock_check:
                    self._next_clock_check = time.monotonic() + CLOCK_RECHECK
                    owners = self._clock_owners()
                    if owners:
                        raise ClockConflict(self._clock_refusal(owners))
                clock = ClockMsg()
                clock.clock.sec, clock.clock.nanosec = divmod(log_ns, 1_000_000_000)
                self._clock_pub.publish(clock)
            self._pubs[topic].publish(raw)
            self.played += 1

    def on_shutdown(self) -> None:
        """Stop the worker before the publishers go."""
        self._stop.set()
        if self._worker.is_alive():
            self._worker.join(2.0)


main = main_for(PlayNode)
