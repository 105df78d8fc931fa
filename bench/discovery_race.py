"""
Asymmetric discovery: a publisher that counts a matched subscriber can lose its first messages.

Each trial starts a subscriber process and, at once, a publisher here, on a
fresh topic with the package's sensor QoS (RELIABLE, VOLATILE, KEEP_LAST
500).  The publisher waits until ``get_subscription_count() >= 1`` (its
writer matched the subscriber's reader, what sim_plant's lockstep start and
every "wait until connected" test checked) and then publishes 20 numbered
messages 1 ms apart.  The subscriber notes when its own reader matched the
writer (``get_publisher_count() >= 1``) and which messages arrived.  A trial
"lost" messages when the first ones never arrived; the script prints, for
those, by how much the subscriber's match came after the first publish.

    python bench/discovery_race.py [--trials 40]

Run it on an idle machine and under load (``stress-ng --cpu 2``); the
figures quoted in docs/reliability.md come from this script.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import benchlib  # noqa: F401  (a DDS domain of its own unless ROS_DOMAIN_ID is set)
import rclpy
from rclpy.node import Node
from std_msgs.msg import Int64

QOS_DEPTH = 500
MESSAGES = 20

SUBSCRIBER = r'''
import json, sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy
from std_msgs.msg import Int64
topic, seconds = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = Node('race_sub')
qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
got = []
sub = node.create_subscription(Int64, topic, lambda m: got.append((m.data, time.time())), qos)
print('ready', flush=True)
matched_at = None
end = time.time() + seconds
while time.time() < end:
    rclpy.spin_once(node, timeout_sec=0.001)
    if matched_at is None and sub.get_publisher_count() >= 1:
        matched_at = time.time()
print(json.dumps({'matched_at': matched_at, 'got': got}), flush=True)
node.destroy_node()
rclpy.shutdown()
'''


def trial(node: Node, index: int, seconds: float) -> dict:
    """Run one trial; return what both sides saw."""
    from sma_control.rosutil.qos import SENSOR_QOS
    topic = f'/race_{os.getpid()}_{index}'
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER, topic, str(seconds)],
                           stdout=subprocess.PIPE, text=True)
    sub.stdout.readline()                       # the subscription exists
    pub = node.create_publisher(Int64, topic, SENSOR_QOS)
    assert SENSOR_QOS.depth == QOS_DEPTH
    end = time.time() + seconds - 1.0
    while pub.get_subscription_count() < 1 and time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.001)
    writer_matched = time.time()
    sent = []
    for k in range(MESSAGES):
        pub.publish(Int64(data=k))
        sent.append(time.time())
        time.sleep(0.001)
    out, _ = sub.communicate(timeout=seconds + 30)
    node.destroy_publisher(pub)
    seen = json.loads(out.strip().splitlines()[-1])
    got = [k for k, _ in seen['got']]
    return {'writer_matched': writer_matched, 'reader_matched': seen['matched_at'],
            'first_sent': sent[0], 'sent': sent, 'got': got}


def main() -> None:
    """Run the trials and print one line each, then the summary."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--trials', type=int, default=40)
    parser.add_argument('--seconds', type=float, default=3.0, help='per trial')
    args = parser.parse_args()
    rclpy.init()
    node = Node('race_pub')
    lost_trials = 0
    late_reader = 0
    for index in range(args.trials):
        r = trial(node, index, args.seconds)
        lost = [k for k in range(MESSAGES) if k not in r['got']]
        lag_ms = (None if r['reader_matched'] is None
                  else 1e3 * (r['reader_matched'] - r['first_sent']))
        before_match = (sum(1 for t in r['sent'] if t < r['reader_matched'])
                        if r['reader_matched'] else MESSAGES)
        late_reader += lag_ms is not None and lag_ms > 0
        lost_trials += bool(lost)
        lag = 'never' if lag_ms is None else f'{lag_ms:+.1f} ms'
        print(f'trial {index:3d}: received {len(r["got"]):2d}/{MESSAGES}, lost {lost or "none"}; '
              f'reader matched the writer {lag} after the first publish '
              f'({before_match} published before)', flush=True)
    print(f'{lost_trials} of {args.trials} trials lost leading messages; in {late_reader} the '
          f'reader matched the writer after the writer had matched the reader and published')
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
