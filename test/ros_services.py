"""
Service calls to running nodes from a test's ``RosTestNode``: one call, parameters, lifecycle.

Every node test reaches its node's services the same way (wait for the
service, call, spin until the answer), so it is written once here; a
missing service or a missing answer fails the test with the service's name.
"""
import time
from typing import Any, Dict, List, Mapping, Sequence

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter

from sma_control.rosutil.node_process import RosTestNode

#: seconds to wait for a service to appear (a node process starting) and for an answer
TIMEOUT = 20.0
#: seconds to wait for one answer before asking again or asking the state (a lost response)
ANSWER_WAIT = 3.0


def call(ros: RosTestNode, client, request, timeout: float = TIMEOUT):
    """Call ``client`` with ``request`` and return the response (asserts that one came)."""
    assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not found'
    future = client.call_async(request)
    assert ros.spin_until(future.done, timeout), f'{client.srv_name} did not answer'
    return future.result()


def call_read(ros: RosTestNode, client, request, timeout: float = TIMEOUT):
    """
    Call a service that only reads (``get_parameters``); ask again after a lost response.

    rmw_fastrtps can execute a request and drop its response when the
    server's response writer has not yet matched a new client's reader
    (``LifecycleClient`` below says how); a read is safe to repeat, so it is
    asked again every ``ANSWER_WAIT`` until ``timeout``.
    """
    assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not found'
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        future = client.call_async(request)
        if ros.spin_until(future.done, min(ANSWER_WAIT, max(0.0, end - time.monotonic()))):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f'{client.srv_name} did not answer within {timeout:g} s')


def call_once(ros: RosTestNode, srv_type, name: str, request, timeout: float = TIMEOUT):
    """Call the service ``name`` once through a client made for it (then destroyed)."""
    client = ros.node.create_client(srv_type, name)
    try:
        return call(ros, client, request, timeout)
    finally:
        ros.node.destroy_client(client)


class LifecycleClient:
    """
    The lifecycle services of one managed node, robust to a lost request or response.

    A service server can execute a request and drop its response: rmw_fastrtps
    sends a response only once the server's response writer matched the
    client's response reader, waiting at most the writer's max_blocking_time
    (100 ms) for it, and else logs ``failed to send response … client will not
    receive response``.  A new client on a loaded machine meets that
    (docs/reliability.md, "Known middleware behaviour").  So a transition
    without an answer within ``ANSWER_WAIT`` is checked with ``get_state`` and
    requested again only if it did not happen.  Create the client before the
    load starts: its endpoints are then discovered.
    """

    def __init__(self, ros: RosTestNode, node: str) -> None:
        self.ros = ros
        self.node = node
        self._change = ros.node.create_client(ChangeState, f'{node}/change_state')
        self._get = ros.node.create_client(GetState, f'{node}/get_state')

    def _answer(self, client, request, timeout: float):
        assert client.wait_for_service(timeout_sec=TIMEOUT), f'{client.srv_name} not found'
        future = client.call_async(request)
        if self.ros.spin_until(future.done, timeout):
            return future.result()
        client.remove_pending_request(future)
        return None

    def state(self, timeout: float = TIMEOUT) -> int:
        """Return the node's lifecycle state id (asked again after a lost answer)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            answer = self._answer(self._get, GetState.Request(), ANSWER_WAIT)
            if answer is not None:
                return answer.current_state.id
        raise AssertionError(f'{self.node}/get_state did not answer within {timeout:g} s')

    def transition(self, transition: int, timeout: float = TIMEOUT) -> bool:
        """Request ``transition`` by id; return whether it succeeded."""
        start_state = self.state()
        goal = success_goal(transition)
        request = ChangeState.Request(transition=Transition(id=transition))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            answer = self._answer(self._change, request, ANSWER_WAIT)
            if answer is not None:
                return answer.success
            now = self.state()
            if now == goal:
                return True          # done; only its answer was lost
            if now != start_state:
                return False         # it ran and failed
        raise AssertionError(f'{self.node}/change_state did not answer within {timeout:g} s')


def success_goal(transition: int) -> int:
    """Return the state a successful ``transition`` (by id) ends in."""
    from lifecycle_msgs.msg import State
    from sma_control.rosutil.lifecycle import GRAPH, outcome, SUCCESS
    first = next((t for t in GRAPH if t[0] == transition), None)
    return State.PRIMARY_STATE_UNKNOWN if first is None else outcome(first[3], SUCCESS)[3]


def change_state(ros: RosTestNode, node: str, transition: int,
                 timeout: float = TIMEOUT) -> bool:
    """Ask a managed node for a lifecycle transition by id, as ``ros2 lifecycle set`` does."""
    client = LifecycleClient(ros, node)
    try:
        return client.transition(transition, timeout)
    finally:
        ros.node.destroy_client(client._change)
        ros.node.destroy_client(client._get)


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
        reply = call_read(self.ros, self._get, GetParameters.Request(names=list(names)),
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
