"""
What ``view`` costs: its CPU per forwarded message, at the rig's 20 Hz and at 1 kHz.

This process publishes ``force`` and the controller's ``state`` (the two
topics of every sample) at a fixed rate in a private namespace, and is a
Foxglove WebSocket client (subprotocol ``foxglove.sdk.v1``) of the installed
``view``, subscribed to every channel; the view's CPU time is read from
``/proc`` before and after.  A publisher thread only sleeps and publishes.

    python bench/bench_view.py                 # 20 Hz and 1000 Hz, 10 s each
    python bench/bench_view.py --seconds 5 --rates 20 200 1000
"""
import argparse
import json
import os
import re
import struct
import sys
import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from geometry_msgs.msg import WrenchStamped
from websockets.sync.client import connect

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import benchlib  # noqa: E402
from sma_control.rosutil.node_process import cpu_seconds, NodeProcess  # noqa: E402
from sma_control.rosutil.qos import SENSOR_QOS  # noqa: E402

URL = re.compile(r'ws://[\d.]+:\d+')


def client(url: str, counts: dict, stop: threading.Event) -> None:
    """Subscribe to every advertised channel and count the message frames."""
    with connect(url, subprotocols=['foxglove.sdk.v1'], max_size=None) as ws:
        topics = {}
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                op = json.loads(frame)
                if op['op'] == 'advertise':
                    subs = []
                    for ch in op['channels']:
                        topics[len(topics) + 1] = ch['topic']
                        subs.append({'id': len(topics), 'channelId': ch['id']})
                    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
            elif frame[0] == 1:
                topic = topics[struct.unpack_from('<I', frame, 1)[0]]
                counts[topic] = counts.get(topic, 0) + 1


def run(rate: float, seconds: float) -> list:
    """Publish at ``rate`` for ``seconds`` beside a view; return one table row."""
    ns = f'/bench_view_{os.getpid()}_{int(rate)}'
    with NodeProcess('view', params={'port': 0}, ros_args=['-r', f'__ns:={ns}']) as view:
        end = time.monotonic() + 30.0
        while not URL.search(view.output()) and time.monotonic() < end:
            time.sleep(0.1)
        url = URL.search(view.output()).group(0)
        counts: dict = {}
        stop = threading.Event()
        reader = threading.Thread(target=client, args=(url, counts, stop), daemon=True)
        reader.start()
        context = Context()
        rclpy.init(context=context)
        node = Node('bench_view_source', context=context)
        force = node.create_publisher(WrenchStamped, f'{ns}/force', SENSOR_QOS)
        state = node.create_publisher(Float64MultiArray, f'{ns}/controller/state', SENSOR_QOS)
        end = time.monotonic() + 30.0
        while (force.get_subscription_count() == 0 or state.get_subscription_count() == 0) \
                and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(1.0)
        msg, row = WrenchStamped(), Float64MultiArray(data=[0.5] * 14)
        cpu0 = cpu_seconds(view.proc.pid)
        start = time.monotonic()
        sent = 0
        while time.monotonic() - start < seconds:
            due = start + sent / rate
            pause = due - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            msg.wrench.force.z = float(sent)
            force.publish(msg)
            state.publish(row)
            sent += 1
        time.sleep(1.0)
        cpu = cpu_seconds(view.proc.pid) - cpu0
        wall = time.monotonic() - start
        stop.set()
        reader.join(5.0)
        node.destroy_node()
        rclpy.shutdown(context=context)
    received = counts.get('/force', 0) + counts.get('/controller/state', 0)
    return [f'{rate:g}', 2 * sent, received, f'{100.0 * cpu / wall:.1f}',
            f'{1e6 * cpu / max(received, 1):.0f}']


def main() -> None:
    """Parse the arguments, run each rate, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[20.0, 1000.0])
    parser.add_argument('--seconds', type=float, default=10.0)
    args = parser.parse_args()
    benchlib.print_machine()
    rows = [run(rate, args.seconds) for rate in args.rates]
    print(benchlib.table(['sample rate [Hz]', 'messages published', 'received by the client',
                          'view CPU [% of a core]', 'view CPU per message [us]'], rows))


if __name__ == '__main__':
    main()
