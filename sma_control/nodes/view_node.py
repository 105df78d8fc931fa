"""
The ``view`` node: the loop's topics live in Foxglove, through a WebSocket server.

A foxglove-sdk server (``ws://host:port``, localhost unless ``host`` says
otherwise) serves one JSON channel per loop topic (``view_channels``):
``force``, ``reference``, ``current_command``, ``current``, the controller's
``~/state`` with its fields by name, and ``/diagnostics``.  It only
subscribes: nothing is published into the loop, so a view can be started
and stopped beside a running rig.

Every channel is advertised from the start and subscribed with the loop's
QoS, so a topic that appears later (a loop started after the view, a
controller restarted) is picked up by DDS without the view doing anything;
a wall-clock check of the ROS graph every second says which topics have
publishers, so a view started before the loop says that it waits.
"""
import json
from typing import Dict, List, Optional

import foxglove
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from sma_control.nodes.view_channels import CHANNELS, ViewChannel
from sma_control.rosutil import topics
from sma_control.rosutil.errors import ConfigurationError
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import DIAGNOSTICS_QOS, SENSOR_QOS
from sma_control.rosutil.runner import main_for

#: seconds of wall time between checks of which loop topics have a publisher
GRAPH_PERIOD = 1.0
#: the layout shipped for this view, under the package's share folder
FOXGLOVE_LAYOUT = 'layouts/sma_control.foxglove.json'

PURPOSE = ('Serve the loop\'s topics live to Foxglove, read-only: a WebSocket server '
           '(ws://host:port, printed at start) with one JSON channel per topic: /force, '
           '/reference, /current_command, /current, /controller/state (its fields by name: '
           'kp, ki, chi, ...) and /diagnostics. In Foxglove: Open connection -> Foxglove '
           'WebSocket -> that URL, then import the layout '
           f'share/sma_control/{FOXGLOVE_LAYOUT}. Follows the namespace it is started in '
           '(-r __ns:=/left_wire); waits for topics that have no publisher yet.')

SPECS = (
    ParamSpec('host', '127.0.0.1', 'address the WebSocket server listens on (0.0.0.0: every '
              'interface, i.e. anyone on the network may watch)', read_only=True),
    ParamSpec('port', 8765, 'TCP port of the WebSocket server (0: any free port, printed)',
              value_range=(0, 65535), read_only=True),
)


def validate(values: Values) -> Optional[str]:
    """Return why ``values`` cannot run, or None."""
    if not values['host'].strip():
        return "host must name an address, e.g. 127.0.0.1 (not '')"
    if not 0 <= values['port'] <= 65535:
        return f'port must be in [0, 65535], not {values["port"]}'
    return None


class ViewNode(Node):
    """Subscribe the loop's topics and log each message on its Foxglove channel."""

    def __init__(self) -> None:
        super().__init__('view', **node_options())
        self._values: Values = {}
        self._params = ParameterSet(self, SPECS, validate, self._values.update)
        host, port = self._values['host'], self._values['port']
        self._foxglove = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=f'sma_control view {self.get_namespace()}', host=host, port=port,
                context=self._foxglove)
        except RuntimeError as exc:
            reason = str(exc).split(': ', 1)[-1]
            hint = ('another view (or foxglove_bridge) may hold the port: choose another with '
                    '-p port:=N' if 'in use' in reason else
                    'host must be an address of this machine (127.0.0.1, 0.0.0.0 for every '
                    'interface, or one of its own)')
            raise ConfigurationError(f'cannot serve on {host}:{port}: {reason}; {hint}') from None
        self.url = f'ws://{host}:{self._server.port}'
        self._resolved: Dict[str, str] = {}
        self._present: Dict[str, bool] = {}
        self._said_waiting = False
        for view in CHANNELS:
            self._serve(view)
        print(f'[view] serving the loop in namespace {self.get_namespace()} at {self.url}\n'
              f'[view] Foxglove: Open connection -> Foxglove WebSocket -> {self.url}; '
              f'layout: $(ros2 pkg prefix sma_control)/share/sma_control/{FOXGLOVE_LAYOUT}',
              flush=True)
        self._graph_timer = self.create_timer(GRAPH_PERIOD, self._check_graph,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._check_graph()

    def _serve(self, view: ViewChannel) -> None:
        channel = foxglove.Channel(
            view.channel, context=self._foxglove, message_encoding='json',
            schema=foxglove.Schema(name=view.schema_name, encoding='jsonschema',
                                   data=_json_bytes(view.schema)))
        convert, log, clock = view.convert, channel.log, self.get_clock()

        def forward(msg) -> None:
            log(convert(msg), log_time=clock.now().nanoseconds)

        qos = DIAGNOSTICS_QOS if view.ros_topic == topics.DIAGNOSTICS else SENSOR_QOS
        sub = self.create_subscription(view.msg_type, view.ros_topic, forward, qos)
        self._resolved[view.channel] = sub.topic_name
        self._present[view.channel] = False

    def _check_graph(self) -> None:
        """Say which loop topics have publishers, when that changes (wall clock)."""
        appeared: List[str] = []
        gone: List[str] = []
        for channel, topic in self._resolved.items():
            present = self.count_publishers(topic) > 0
            if present != self._present[channel]:
                (appeared if present else gone).append(topic)
            self._present[channel] = present
        missing = [t for c, t in self._resolved.items() if not self._present[c]]
        if appeared:
            self.get_logger().info(f'receiving {", ".join(appeared)}')
        if gone:
            self.get_logger().warning(f'no publisher any more on {", ".join(gone)}')
        if missing and (gone or not self._said_waiting):
            self.get_logger().info(
                f'waiting for a loop: no publisher yet on {", ".join(missing)} '
                f'(start the loop in namespace {self.get_namespace()}, or start the view '
                f'with -r __ns:=<the loop\'s namespace>)')
        self._said_waiting = bool(missing)

    def on_shutdown(self) -> None:
        """Stop the server: clients see the connection close."""
        self._server.stop()


def _json_bytes(schema) -> bytes:
    return json.dumps(schema).encode()


main = main_for(ViewNode)
