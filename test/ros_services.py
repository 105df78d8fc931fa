"""
Service calls to running nodes from a test's ``RosTestNode``: one call, parameters, lifecycle.

Every node test reaches its node's services the same way (wait for the
service, call, spin until the answer), so it is written once here; a
missing service or a missing answer fails the test with the service's name.
"""
from typing import Any, Dict, List, Mapping, Sequence

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter

from sma_control.rosutil.node_process import RosTestNode

#: seconds to wait for a service to appear (a node process starting) and for an answer
TIMEOUT = 20.0


def call(ros: RosTestNode, client, request, timeout: float = TIMEOUT):
    """Call ``client`` with ``request`` and return the response (asserts that one came)."""
    assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not found'
    future = client.call_async(request)
    assert ros.spin_until(future.done, timeout), f'{client.srv_name} did not answer'
    return future.result()


def call_once(ros: RosTestNode, srv_type, name: str, request, timeout: float = TIMEOUT):
    """Call the service ``name`` once through a client made for it (then destroyed)."""
    client = ros.node.create_client(srv_type, name)
    try:
        return call(ros, client, request, timeout)
    finally:
        ros.node.destroy_client(client)


def change_state(ros: RosTestNode, node: str, transition: int,
                 timeout: float = TIMEOUT) -> bool:
    """Ask a managed node for a lifecycle transition by id, as ``ros2 lifecycle set`` does."""
    request = ChangeState.Request(transition=Transition(id=transition))
    return call_once(ros, ChangeState, f'{node}/change_state', request, timeout).success


def python_value(value: Any) -> Any:
    """Return a parameter value as plain Python (arrays as lists; None if not set)."""
    return value if value is None or isinstance(value, (str, bool, int, float)) else list(value)


class ParamClient:
    """The parameter services of one node (``node``: its name or its full path)."""

    def __init__(self, ros: RosTestNode, node: str, timeout: float = TIMEOUT) -> None:
        self.ros = ros
        self.timeout = timeout
        n = ros.node
        self._set = n.create_client(SetParameters, f'{node}/set_parameters')
        self._atomic = n.create_client(SetParametersAtomically,
                                       f'{node}/set_parameters_atomically')
        self._get = n.create_client(GetParameters, f'{node}/get_parameters')

    def ready(self, timeout: float = TIMEOUT) -> bool:
        """Wait until the node's parameter services are up; return whether they are."""
        return all(c.wait_for_service(timeout_sec=timeout)
                   for c in (self._get, self._set, self._atomic))

    def get(self, names: Sequence[str]) -> Dict[str, Any]:
        """Return the values of declared ``names`` (arrays as lists)."""
        reply = call(self.ros, self._get, GetParameters.Request(names=list(names)),
                     self.timeout)
        return {n: python_value(Parameter.from_parameter_msg(
                    ParameterMsg(name=n, value=v)).value)
                for n, v in zip(names, reply.values)}

    def get_one(self, name: str) -> Any:
        """Return the value of one parameter."""
        return self.get([name])[name]

    def set(self, params: Mapping[str, Any], atomic: bool = False) -> List[SetParametersResult]:
        """Send ``params`` (one result each, or one for all when ``atomic``)."""
        msgs = [Parameter(name, value=value).to_parameter_msg()
                for name, value in params.items()]
        if atomic:
            return [call(self.ros, self._atomic,
                         SetParametersAtomically.Request(parameters=msgs), self.timeout).result]
        return call(self.ros, self._set, SetParameters.Request(parameters=msgs),
                    self.timeout).results

    def set_one(self, name: str, value: Any) -> SetParametersResult:
        """Set one parameter; return its result."""
        return self.set({name: value})[0]

    def try_set(self, params: Mapping[str, Any], atomic: bool) -> List[bool]:
        """
        Send those of ``params`` a ROS parameter can hold; return whether each was accepted.

        For the fuzz tests: a value no parameter message can carry (a list of
        mixed types, say) is never sent, as no client could send it.
        """
        sendable = {}
        for name, value in params.items():
            try:
                Parameter(name, value=value)
            except (TypeError, ValueError):
                continue
            sendable[name] = value
        if not sendable:
            return []
        return [r.successful for r in self.set(sendable, atomic)]
