"""
The middleware floor: republish each force sample's value as ``current_command``.

No computation, no parameters, same topics and QoS as ``controller``, and the
same runner, executor and spin loop (``PER_SAMPLE_EXECUTOR``, or
``SMA_EXECUTOR``).  Whatever latency this node
shows is what DDS, rclpy and one Python callback cost; ``bench_latency.py``
divides the controller's latency by it.  Run it as a plain Python process::

    python bench/echo_node.py [--ros-args -r __ns:=/bench]
"""
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from std_msgs.msg import Float64

from sma_control.rosutil import topics
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import main_for, PER_SAMPLE_EXECUTOR

PURPOSE = "Benchmark floor: republish each force sample's value as current_command."
SPECS = ()   # no parameters


class EchoNode(Node):
    """Force in, the same number out as a command."""

    def __init__(self) -> None:
        super().__init__('echo')
        self._pub = self.create_publisher(Float64, topics.CURRENT_COMMAND, SENSOR_QOS)
        self._msg = Float64()
        self.create_subscription(WrenchStamped, topics.FORCE, self._on_force, SENSOR_QOS)

    def _on_force(self, msg: WrenchStamped) -> None:
        self._msg.data = msg.wrench.force.z
        self._pub.publish(self._msg)


main = main_for(EchoNode, executor=PER_SAMPLE_EXECUTOR)

if __name__ == '__main__':
    main()
