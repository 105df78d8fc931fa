"""
``record``: chosen topics into a crash-safe rosbag2 bag, without rosbag2.

``ros2 bag record`` comes with rosbag2, which is apt-only; the wheel-only
setup has no recorder.  This node subscribes to each topic as serialized
bytes (nothing is deserialized), with a QoS matched to the topic's
publishers, and files every message at its time of arrival on the node
clock (simulated time with ``use_sim_time:=true``) with the package's one
bag writer (``ident.rosbag_writer.BagWriter``): complete MCAP chunks reach
the disk as the recording goes, so a recorder killed outright keeps all
but its last half second, and ``reindex`` makes such a bag whole.

Topics that do not exist yet are waited for: the graph is looked at every
``discovery_period`` and a topic is recorded from the moment it appears,
with its type as the graph gives it.  Relative names resolve in the node's
namespace (``-r __ns:=/left_wire`` records that wire's loop).
"""
from dataclasses import dataclass
import importlib
from typing import Callable, Dict, List, Optional, Tuple

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

from sma_control.output_files import check_new_folder, OutputError
from sma_control.ident.rosbag_writer import BagWriter, BagWriterError, Connection, STORAGE_NAMES
from sma_control.rosutil import topics
from sma_control.rosutil.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import matching_qos, qos_dict
from sma_control.rosutil.runner import ConfigurationError, main_for

#: the loop's topics, recorded when no ``topics`` parameter says otherwise
LOOP_TOPICS = [topics.FORCE, topics.REFERENCE, topics.CURRENT_COMMAND, topics.CURRENT,
               'controller/state', topics.DIAGNOSTICS]
#: wall seconds between checks that the waiting chunk is not older than the bound
TICK_PERIOD = 0.1

PURPOSE = ("Record topics into a new rosbag2 bag (mcap or sqlite3) that ros2 bag, "
           'identify, Foxglove and PlotJuggler open, as ros2 bag record would, with no '
           'rosbag2 install: serialized messages at their time of arrival on the node '
           'clock, QoS matched to the publishers, crash-safe (at most 0.5 s or 300 messages '
           'not yet on disk; reindex makes a killed recording whole). Topics that do not '
           'exist yet are recorded from when they appear. Ctrl-C ends the recording.')

SPECS = (
    ParamSpec('output', '', 'bag folder to create (never overwritten)', read_only=True),
    ParamSpec('topics', list(LOOP_TOPICS),
              "topics to record; relative names resolve in the node's namespace",
              read_only=True, element_type=str),
    ParamSpec('storage', 'mcap', "rosbag2 storage: 'mcap' or 'sqlite3'", read_only=True,
              constraints=' | '.join(STORAGE_NAMES)),
    ParamSpec('discovery_period', 0.5, 'how often the graph is looked at for topics not '
              'yet recorded', value_range=(0.01, 60.0), unit='s'),
)


def validate(values: Values) -> Optional[str]:
    """Return why ``values`` cannot record, or None."""
    if not values['output']:
        return "output is required: the bag folder to create (-p output:=my_bag)"
    if values['storage'] not in STORAGE_NAMES:
        return f"storage must be one of {', '.join(STORAGE_NAMES)}, got {values['storage']!r}"
    if not values['topics']:
        return 'topics is empty: name at least one topic to record'
    if len(set(values['topics'])) != len(values['topics']):
        return f"topics names a topic twice: {list(values['topics'])}"
    return None


def message_class(msgtype: str) -> type:
    """Return the rclpy message class of ``pkg/msg/Name``; ImportError if not installed."""
    package, _, name = msgtype.rpartition('/')
    module = importlib.import_module(package.replace('/', '.'))
    try:
        return getattr(module, name)
    except AttributeError:
        raise ImportError(f'{msgtype} is not in {module.__name__}') from None


@dataclass
class Recorded:
    """One topic being recorded: its bag connection and how many messages it has."""

    connection: Connection
    count: int = 0


class RecordNode(Node):
    """Subscribe to each topic as it appears and file every message in the bag."""

    def __init__(self, topic_in_bag: Callable[[str], str] = str,
                 known: Optional[Dict[str, Tuple[str, QoSProfile]]] = None,
                 **node_kwargs) -> None:
        """
        Create the bag and look for the topics.

        For a caller that runs the publishers itself (a lockstep loop in one
        process): ``topic_in_bag`` maps a resolved name to the name filed in
        the bag (the run's namespace taken off), and ``known`` names topics
        (as resolved) to subscribe to at once, with their type and the QoS
        their publishers offer, before any publisher exists.
        """
        super().__init__('record', **node_options(**node_kwargs))
        self._topic_in_bag = topic_in_bag
        self._diagnostics = DiagnosticsPublisher(self)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery = None
        self.bag: Optional[BagWriter] = None
        self.recorded: Dict[str, Recorded] = {}
        self._refused: Dict[str, str] = {}
        self.params = ParameterSet(self, SPECS, validate, self._apply)
        v = self.params.values
        self.wanted: List[str] = [self.resolve_topic_name(t) for t in v['topics']]
        try:
            check_new_folder(v['output'])
            self.bag = BagWriter(v['output'], v['storage'])
        except (OutputError, BagWriterError) as exc:
            raise ConfigurationError(str(exc)) from None
        self.create_timer(TICK_PERIOD, self.bag.tick, clock=self._steady)
        self.get_logger().info(f"recording into {v['output']} ({v['storage']}): "
                               f"{', '.join(self.wanted)}")
        for name, (msgtype, qos) in (known or {}).items():
            if name in self.wanted:
                self._subscribe(name, msgtype, [qos])
        self._discover()

    def _apply(self, values: Values) -> None:
        """(Re)start the graph check at ``discovery_period``."""
        if self._discovery is not None:
            self.destroy_timer(self._discovery)
        self._discovery = self.create_timer(float(values['discovery_period']), self._discover,
                                            clock=self._steady)

    def _discover(self) -> None:
        """Subscribe to every wanted topic that now has a publisher."""
        graph = dict(self.get_topic_names_and_types())
        for name in self.wanted:
            if name in self.recorded or name in self._refused or name not in graph:
                continue
            types = graph[name]
            if len(types) != 1:
                self._refuse(name, f'has {len(types)} types on the graph: {types}')
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            self._subscribe(name, types[0], [p.qos_profile for p in publishers])
        self._report()

    def _subscribe(self, name: str, msgtype: str, offered: list) -> None:
        try:
            cls = message_class(msgtype)
            conn = self.bag.add_connection(self._topic_in_bag(name), msgtype,
                                           offered_qos_profiles=[qos_dict(q) for q in offered])
        except (ImportError, BagWriterError) as exc:
            self._refuse(name, f'cannot be recorded: {exc}')
            return
        entry = Recorded(conn)
        self.recorded[name] = entry

        def on_message(raw: bytes) -> None:
            if self.bag is not None and self.bag.is_open:
                self.bag.write(entry.connection, self.get_clock().now().nanoseconds, raw)
                entry.count += 1

        self.create_subscription(cls, name, on_message, matching_qos(offered), raw=True)
        self.get_logger().info(f'recording {name} ({msgtype})')

    def _refuse(self, name: str, reason: str) -> None:
        self._refused[name] = reason
        self.get_logger().error(f'topic {name} {reason}; not recorded')

    def _report(self) -> None:
        waiting = [n for n in self.wanted if n not in self.recorded and n not in self._refused]
        counts = {f'messages {n}': e.count for n, e in self.recorded.items()}
        if self._refused:
            level, text = ERROR, f"not recorded: {', '.join(self._refused)}"
        elif waiting:
            level, text = WARN, f"waiting for topics: {', '.join(waiting)}"
        else:
            level, text = OK, f'recording {len(self.recorded)} topics'
        self._diagnostics.set(level, text, counts)

    def on_shutdown(self) -> None:
        """Close the bag (metadata.yaml written): called by the runner however the spin ended."""
        if self.bag is None:
            return
        bag, self.bag = self.bag, None
        bag.close()
        total = sum(e.count for e in self.recorded.values())
        self.get_logger().info(f'{total} messages on {len(self.recorded)} topics in {bag.path}')


main = main_for(RecordNode)
