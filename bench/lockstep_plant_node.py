"""
The floor of a lockstep plant: publish a force sample, wait for a command, publish the next.

No physics, no safety, no ``/clock``, no diagnostics: one ``force`` message
out and one ``current_command`` in per sample, each stamped with simulated
time k/rate so that ``bench_sim.py`` counts its samples the way it counts
``sim_plant``'s.  With ``bench/echo_node.py`` as the loop node this pair is
the least two rclpy processes can do in lockstep.  It starts once ``force``
has a subscriber and ``current_command`` a publisher, and advances without
a command after 1 s (counted, like ``sim_plant``'s ``lockstep_timeout``)::

    python bench/lockstep_plant_node.py [--ros-args -p sample_rate:=20.0]
"""
import time

from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64

from sma_control.rosutil import topics
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import main_for

TIMEOUT = 1.0   # s of wall time without a command before advancing anyway

PURPOSE = ('The floor of a lockstep plant: publish a force sample, wait for the command, '
           'publish the next (no physics, no /clock, no diagnostics).')
SPECS = (ParamSpec('sample_rate', 20.0, 'simulated sample rate of the stamps',
                   constraints='> 0', unit='Hz'),)


class LockstepPlantNode(Node):
    """Force out, wait for the command, next force out."""

    def __init__(self) -> None:
        super().__init__('lockstep_plant', **node_options())
        values = {}
        ParameterSet(self, SPECS, lambda v: None if v['sample_rate'] > 0.0
                     else 'sample_rate must be > 0 Hz', values.update)
        rate = values['sample_rate']
        self._period_ns = int(round(1e9 / rate))
        self._sample_ns = -self._period_ns
        self._msg = WrenchStamped()
        self._msg.header.frame_id = 'sma_wire'
        self._pub = self.create_publisher(WrenchStamped, topics.FORCE, SENSOR_QOS)
        self._sub = self.create_subscription(Float64, topics.CURRENT_COMMAND,
                                             self._on_command, SENSOR_QOS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._sent = 0.0
        self.timeouts = 0
        self._running = False
        self.create_timer(0.01, self._poll, clock=self._steady)

    def _publish(self) -> None:
        self._sample_ns += self._period_ns
        stamp = self._msg.header.stamp
        stamp.sec, stamp.nanosec = divmod(self._sample_ns, 1_000_000_000)
        self._msg.wrench.force.z = 3.0
        self._pub.publish(self._msg)
        self._sent = time.monotonic()

    def _poll(self) -> None:
        if not self._running:
            if (self._pub.get_subscription_count() > 0
                    and self._sub.get_publisher_count() > 0):
                self._running = True
                self._publish()
        elif time.monotonic() - self._sent > TIMEOUT:
            self.timeouts += 1
            self._publish()

    def _on_command(self, msg: Float64) -> None:
        if self._running:
            self._publish()


main = main_for(LockstepPlantNode)

if __name__ == '__main__':
    main()
