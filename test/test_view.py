"""
``view``: a Foxglove WebSocket client sees the loop's topics, values as published.

The installed ``view`` runs beside a lockstep loop of the installed
``sim_plant``, ``controller`` and ``reference`` in a private namespace.  The
test is a WebSocket client speaking the SDK's subprotocol (``foxglove.sdk.v1``):
it reads ``serverInfo`` and the advertised channels, subscribes to all of
them and decodes the binary message frames (opcode 1, subscription id,
log time, JSON).  Beside it, the test's own rclpy node subscribes to the same
ROS topics; every value the client received must be one the loop published.
"""
import json
import math
import os
import re
import struct
import threading
import time
from typing import Dict, List

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile
from std_msgs.msg import Float64, Float64MultiArray
from websockets.sync.client import connect
import yaml

from ros_services import change_state
from sma_control.core.parameters import read_controller_file
from sma_control.nodes.controller_node import STATE_FIELDS
from sma_control.nodes.view_channels import CHANNELS
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS
from sma_loop.demo import model_file

pytestmark = pytest.mark.ros

SUBPROTOCOL = 'foxglove.sdk.v1'
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                        reliability=SENSOR_QOS.reliability, durability=SENSOR_QOS.durability)
LOOP_TOPICS = ('force', 'reference', 'current_command', 'current', 'controller/state')
URL = re.compile(r'ws://[\d.]+:\d+')


class Client(threading.Thread):
    """A Foxglove WebSocket client: subscribes to every advertised channel, keeps messages."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.server_info: Dict = {}
        self.channels: Dict[int, Dict] = {}          # channel id -> advertised channel
        self.messages: Dict[str, List[Dict]] = {}    # channel topic -> decoded payloads
        self.log_times: Dict[str, List[int]] = {}
        self.subprotocol = None
        self.stop = threading.Event()
        self.error: List[BaseException] = []

    def run(self) -> None:
        """Receive until stopped."""
        try:
            with connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
                self.subprotocol = ws.subprotocol
                subscriptions: Dict[int, str] = {}
                while not self.stop.is_set():
                    try:
                        frame = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    if isinstance(frame, str):
                        op = json.loads(frame)
                        if op['op'] == 'serverInfo':
                            self.server_info = op
                        elif op['op'] == 'advertise':
                            subs = []
                            for channel in op['channels']:
                                self.channels[channel['id']] = channel
                                sub_id = len(subscriptions) + 1
                                subscriptions[sub_id] = channel['topic']
                                subs.append({'id': sub_id, 'channelId': channel['id']})
                            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
                    elif frame[0] == 1:                  # message data
                        sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
                        topic = subscriptions[sub_id]
                        self.messages.setdefault(topic, []).append(json.loads(frame[13:]))
                        self.log_times.setdefault(topic, []).append(log_time)
        except BaseException as exc:   # reported by the test
            self.error.append(exc)

    def topics(self) -> List[str]:
        """Return the advertised channel topics."""
        return sorted(c['topic'] for c in self.channels.values())


def _values_equal(a, b) -> bool:
    """Compare a JSON value with a ROS one: null stands for NaN."""
    if a is None:
        return isinstance(b, float) and not math.isfinite(b)
    return a == b


def _shipped_model() -> dict:
    return read_controller_file(model_file('tvp', 'paper_rig', {'tvp_file': ''}))


def test_a_websocket_client_sees_the_loop_as_it_was_published(tmp_path):
    ns = f'/view_test_{os.getpid()}'
    remaps = ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock',
              '-r', f'/diagnostics:={ns}/diagnostics']
    params_file = str(tmp_path / 'controller.yaml')
    with open(params_file, 'w') as f:
        yaml.safe_dump({'/**/controller': {'ros__parameters': _shipped_model()}}, f)
    seen: Dict[str, list] = {t: [] for t in LOOP_TOPICS + ('diagnostics',)}
    sim_time = {'use_sim_time': True}
    with RosTestNode() as ros, \
            NodeProcess('view', params={'port': 0}, ros_args=remaps) as view:
        node = ros.node
        node.create_subscription(WrenchStamped, f'{ns}/force',
                                 lambda m: seen['force'].append(m), RECORD_QOS)
        for name in ('reference', 'current_command', 'current'):
            node.create_subscription(Float64, f'{ns}/{name}',
                                     lambda m, n=name: seen[n].append(m.data), RECORD_QOS)
        node.create_subscription(Float64MultiArray, f'{ns}/controller/state',
                                 lambda m: seen['controller/state'].append(list(m.data)),
                                 RECORD_QOS)
        node.create_subscription(DiagnosticArray, f'{ns}/diagnostics',
                                 lambda m: seen['diagnostics'].append(m), 100)
        assert ros.spin_until(lambda: URL.search(view.output()), 30.0), view.output()
        # started before any loop: it waits and says so
        assert ros.spin_until(lambda: 'waiting for a loop' in view.output(), 10.0), \
            view.output()
        client = Client(URL.search(view.output()).group(0))
        client.start()
        try:
            assert ros.spin_until(lambda: len(client.channels) == len(CHANNELS), 20.0), \
                (client.error, view.output())
            assert client.subprotocol == SUBPROTOCOL
            assert client.server_info.get('name', '').endswith(ns)
            with NodeProcess('controller', params=sim_time,
                             ros_args=['--params-file', params_file] + remaps) as controller, \
                    NodeProcess('reference', ros_args=remaps, params=dict(
                        sim_time, waveform='step', offset=4.0, amplitude=3.0,
                        period=1.0)) as reference, \
                    NodeProcess('sim_plant', ros_args=remaps, params=dict(
                        sim_time, preset='paper_rig', seed=0, lockstep=True,
                        autostart=False)) as plant:
                def logs() -> str:
                    return '\n'.join(p.output()[-2000:]
                                     for p in (view, controller, reference, plant))

                # the view and the test subscribe to every loop topic before time starts
                assert ros.spin_until(lambda: all(
                    node.count_publishers(f'{ns}/{t}') > 0
                    and 'view' in [i.node_name for i in
                                   node.get_subscriptions_info_by_topic(f'{ns}/{t}')]
                    for t in LOOP_TOPICS), 30.0), logs()
                # /diagnostics flows from each node's start: compare what the view
                # forwards from when the test has every publisher of it too
                assert ros.spin_until(
                    lambda: node.count_publishers(f'{ns}/diagnostics') >= 3, 30.0), logs()
                ros.spin_for(0.3)
                diagnostics_from = len(client.messages.get('/diagnostics', []))
                for transition in (Transition.TRANSITION_CONFIGURE,
                                   Transition.TRANSITION_ACTIVATE):
                    assert change_state(ros, f'{ns}/sim_plant', transition, timeout=30.0), logs()
                assert ros.spin_until(
                    lambda: len(seen['controller/state']) > 100
                    and seen['controller/state'][-1][0] >= 3.0, 120.0), logs()
                # every channel, and a state row of the controller at work (a view
                # behind a lockstep loop forwards its first rows, before the reference, first)
                assert ros.spin_until(lambda: all(client.messages.get(c.channel)
                                                  for c in CHANNELS) and any(
                    m['kp'] is not None for m in client.messages['/controller/state']), 30.0), \
                    ({k: len(v) for k, v in client.messages.items()}, logs())
                # what the client has now was published before now: the test's
                # own node catches up on it while the loop runs on
                got = {topic: list(payloads) for topic, payloads in client.messages.items()}
                ros.spin_for(1.5)
                assert 'receiving' in view.output()
                publishers = [info.node_name for t in LOOP_TOPICS + ('diagnostics',)
                              for info in node.get_publishers_info_by_topic(f'{ns}/{t}')]
                assert 'view' not in publishers, publishers
        finally:
            client.stop.set()
            client.join(5.0)
    assert not client.error, client.error
    assert client.topics() == sorted(c.channel for c in CHANNELS)
    for channel in client.channels.values():
        assert channel['encoding'] == 'json' and channel['schemaEncoding'] == 'jsonschema'

    forces = {(m.header.stamp.sec, m.header.stamp.nanosec): m.wrench.force.z
              for m in seen['force']}
    for m in got['/force']:
        stamp = (m['header']['stamp']['sec'], m['header']['stamp']['nanosec'])
        assert forces[stamp] == m['wrench']['force']['z']
    for name in ('reference', 'current_command', 'current'):
        published = set(seen[name])
        assert all(m['data'] in published for m in got['/' + name]), name
    rows = {row[0]: row for row in seen['controller/state']}
    for m in got['/controller/state']:
        assert set(m) == set(STATE_FIELDS)
        row = rows[m['stamp']]
        for i, field in enumerate(STATE_FIELDS):
            assert _values_equal(m[field], row[i]), (field, m[field], row[i])
    assert any(m['kp'] is not None for m in got['/controller/state'])
    statuses = {(s.name, s.message, s.level[0]) for a in seen['diagnostics'] for s in a.status}
    assert len(got['/diagnostics']) > diagnostics_from
    for m in got['/diagnostics'][diagnostics_from:]:
        for s in m['status']:
            assert (s['name'], s['message'], s['level']) in statuses


def test_a_port_in_use_is_refused_with_a_clear_error():
    with NodeProcess('view', params={'port': 0}) as first:
        end = time.monotonic() + 30.0
        while not URL.search(first.output()) and time.monotonic() < end:
            time.sleep(0.1)
        url = URL.search(first.output())
        assert url, first.output()
        port = int(url.group(0).rsplit(':', 1)[1])
        with NodeProcess('view', params={'port': port}) as second:
            second.proc.wait(30.0)
            assert second.proc.returncode == 2, second.output()
            assert f'[view] error: cannot serve on 127.0.0.1:{port}' in second.output()
            assert 'Address already in use' in second.output()
            assert 'Traceback' not in second.output()
        assert first.alive()


def test_a_host_not_of_this_machine_is_refused_with_a_clear_error():
    # 192.0.2.0/24 is reserved for documentation (RFC 5737): no machine has it
    with NodeProcess('view', params={'host': '192.0.2.1', 'port': 0}) as view:
        view.proc.wait(30.0)
    out = view.output()
    assert view.proc.returncode == 2, out
    assert '[view] error: cannot serve on 192.0.2.1:0: ' in out
    assert 'host must be an address of this machine' in out and 'Traceback' not in out
