"""
Push parameters to a running node atomically: the ``apply_to`` of ``identify`` and ``tune``.

One ``SetParametersAtomically`` call: the node's own validation accepts the
whole set or refuses it with its reason, and then none of its parameters
changes.  The service is looked up before any work, so a wrong name fails
fast and nothing is written.
"""
from typing import Dict, Sequence, Union

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.node import Node

#: seconds to wait for the service, and then for its answer
SERVICE_TIMEOUT = 5.0

Value = Union[float, str, bool, Sequence[float]]


class ApplyError(RuntimeError):
    """The target node is not there, did not answer, or refused (the message says which)."""


def parameter_message(name: str, value: Value) -> ParameterMsg:
    """Return the rcl message of one parameter (bool, string, double or double array)."""
    pv = ParameterValue()
    if isinstance(value, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, str):
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, (list, tuple)):
        pv.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        pv.double_array_value = [float(x) for x in value]
    else:
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
    return ParameterMsg(name=name, value=pv)


class ParameterPusher:
    """The parameter service of node ``target``, found at construction (else ApplyError)."""

    def __init__(self, node: Node, target: str, timeout: float = SERVICE_TIMEOUT) -> None:
        self.node = node
        self.target = target
        self.timeout = timeout
        name = target.rstrip('/') + '/set_parameters_atomically'
        self.client = node.create_client(SetParametersAtomically, name)
        if not self.client.wait_for_service(timeout_sec=timeout):
            raise ApplyError(f'apply_to: no parameter service {name} within {timeout:g} s '
                             f'(is the controller running? is the name right?); '
                             f'nothing written')

    def push(self, params: Dict[str, Value], what: str) -> str:
        """Set ``params`` atomically; return what was done, or raise ApplyError."""
        request = SetParametersAtomically.Request()
        request.parameters = [parameter_message(k, v) for k, v in params.items()]
        future = self.client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=self.timeout)
        if not future.done() or future.result() is None:
            raise ApplyError(f'apply_to: {self.target} did not answer within '
                             f'{self.timeout:g} s; its parameters are unchanged')
        result = future.result().result
        if not result.successful:
            raise ApplyError(f'apply_to: {self.target} refused the {what} ({result.reason}); '
                             f'none of its parameters changed')
        return f'applied {len(params)} {what} parameters to {self.target} atomically'
