"""Test-side access to running nodes over real DDS: a rig node, and any node's parameters."""
import time
from typing import Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from sma_control.rosutil.node_process import RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS


class RigClient:
    """Topics, lifecycle and parameter services of one rig node, from the test."""

    def __init__(self, ros: RosTestNode, node: str, commands: bool = True) -> None:
        self.ros = ros
        self.name = node
        n = ros.node
        self.forces: List[WrenchStamped] = []
        self.currents: List[float] = []
        self.diagnostics: List[Tuple[int, str, Dict[str, str]]] = []
        n.create_subscription(WrenchStamped, 'force', self.forces.append, SENSOR_QOS)
        n.create_subscription(Float64, 'current', lambda m: self.currents.append(m.data),
                              SENSOR_QOS)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.command_pub = (n.create_publisher(Float64, 'current_command', SENSOR_QOS)
                            if commands else None)
        self._change = n.create_client(ChangeState, f'/{node}/change_state')
        self._get = n.create_client(GetState, f'/{node}/get_state')
        self._set_params = n.create_client(SetParameters, f'/{node}/set_parameters')
        self._get_params = n.create_client(GetParameters, f'/{node}/get_parameters')

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(self.name):
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics.append((ord(status.level), status.message, values))

    def call(self, client, request, timeout: float = 10.0):
        """Call a service and wait for the response."""
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not found'
        future = client.call_async(request)
        assert self.ros.spin_until(future.done, timeout), f'{client.srv_name} timed out'
        return future.result()

    def transition(self, label: str) -> bool:
        """Request a lifecycle transition by label ('configure', 'activate', ...)."""
        request = ChangeState.Request(transition=Transition(label=label))
        return self.call(self._change, request).success

    def transition_id(self, transition_id: int) -> bool:
        """Request a lifecycle transition by id, as a raw service call would."""
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return self.call(self._change, request).success

    def state(self) -> str:
        """Return the lifecycle state label."""
        return self.call(self._get, GetState.Request()).current_state.label

    def set_param(self, name: str, value) -> SetParametersResult:
        """Set one parameter through the parameter service."""
        msg = Parameter(name, value=value).to_parameter_msg()
        return self.call(self._set_params, SetParameters.Request(parameters=[msg])).results[0]

    def get_param(self, name: str):
        """Read one parameter's value through the parameter service."""
        reply = self.call(self._get_params, GetParameters.Request(names=[name]))
        return Parameter.from_parameter_msg(ParameterMsg(name=name, value=reply.values[0])).value

    def trigger(self, service: str) -> Trigger.Response:
        """Call one of the node's std_srvs/Trigger services (``reset_fault``, ``tare``)."""
        client = self.ros.node.create_client(Trigger, f'/{self.name}/{service}')
        try:
            return self.call(client, Trigger.Request())
        finally:
            self.ros.node.destroy_client(client)

    def command(self, amps: float) -> None:
        """Publish one current_command."""
        self.command_pub.publish(Float64(data=float(amps)))

    def command_until(self, amps: float, predicate, timeout: float = 5.0) -> bool:
        """Publish ``amps`` at 20 Hz until ``predicate()``; return whether it came true."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.command(amps)
            self.ros.spin_for(0.05)
        return predicate()

    def wait_connected(self, timeout: float = 15.0) -> bool:
        """Wait until the node sees our command publisher and we see its force publisher."""
        ready = self.ros.spin_until(
            lambda: self.command_pub.get_subscription_count() > 0
            and self._change.service_is_ready(), timeout)
        # A service is 'ready' once its request topic matched; its response
        # topic may match a moment later, and a reply sent before that is lost.
        self.ros.spin_for(0.5)
        return ready

    def last_force(self) -> Optional[float]:
        """Return the newest force [N]."""
        return self.forces[-1].wrench.force.z if self.forces else None

    def last_diagnostic(self) -> Tuple[int, str, Dict[str, str]]:
        """Return the newest (level, message, values) of this node."""
        return self.diagnostics[-1]

    def wait_diagnostic(self, predicate, timeout: float = 10.0) -> bool:
        """Wait for a diagnostic (level, message, values) satisfying ``predicate``."""
        start = len(self.diagnostics)
        return self.ros.spin_until(
            lambda: any(predicate(*d) for d in self.diagnostics[start:]), timeout)


class ParamClient:
    """Parameter services of one node (any node: controller, sim_plant, hardware)."""

    def __init__(self, ros: RosTestNode, node: str) -> None:
        self.ros = ros
        n = ros.node
        self._set = n.create_client(SetParameters, f'/{node}/set_parameters')
        self._atomic = n.create_client(SetParametersAtomically,
                                       f'/{node}/set_parameters_atomically')
        self._get = n.create_client(GetParameters, f'/{node}/get_parameters')

    def _call(self, client, request):
        assert client.wait_for_service(timeout_sec=10.0), client.srv_name
        future = client.call_async(request)
        assert self.ros.spin_until(future.done, 10.0), client.srv_name
        return future.result()

    def get(self, names: List[str]) -> Dict[str, object]:
        """Return the current values of declared ``names``."""
        reply = self._call(self._get, GetParameters.Request(names=names))
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, reply.values)}

    def set(self, params: Dict[str, object], atomic: bool) -> List[bool]:
        """Send ``params``; return per-parameter success (one entry when atomic)."""
        msgs = []
        for name, value in params.items():
            try:
                msgs.append(Parameter(name, value=value).to_parameter_msg())
            except (TypeError, ValueError):
                continue            # not even expressible as a ROS parameter
        if not msgs:
            return []
        if atomic:
            return [self._call(self._atomic, SetParametersAtomically.Request(
                parameters=msgs)).result.successful]
        return [r.successful for r in self._call(self._set, SetParameters.Request(
            parameters=msgs)).results]
