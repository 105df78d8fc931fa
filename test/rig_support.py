"""Test-side access to a running rig node over real DDS: topics, lifecycle, parameters."""
import time
from typing import Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from ros_services import call, call_once, ParamClient
from sma_control.rosutil.node_process import RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS


class RigClient:
    """Topics, lifecycle and parameter services of one rig node, from the test."""

    def __init__(self, ros: RosTestNode, node: str, commands: bool = True,
                 on_force: Optional[Callable[[WrenchStamped], None]] = None) -> None:
        """
        Create the test's endpoints for ``node``.

        ``on_force`` runs on every force sample after it is kept in
        ``forces``: a test that answers samples uses this one reader, since a
        lockstep ``sim_plant`` starts once its writer counts one reader and a
        second reader in the test can still be unmatched at sample 0.
        """
        self.ros = ros
        self.name = node
        n = ros.node
        self.forces: List[WrenchStamped] = []
        self.currents: List[float] = []
        self.diagnostics: List[Tuple[int, str, Dict[str, str]]] = []
        self._on_force = on_force
        self.force_sub = n.create_subscription(WrenchStamped, 'force', self._keep_force,
                                               SENSOR_QOS)
        self.current_sub = n.create_subscription(
            Float64, 'current', lambda m: self.currents.append(m.data), SENSOR_QOS)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.command_pub = (n.create_publisher(Float64, 'current_command', SENSOR_QOS)
                            if commands else None)
        self._change = n.create_client(ChangeState, f'/{node}/change_state')
        self._get = n.create_client(GetState, f'/{node}/get_state')
        self.params = ParamClient(ros, f'/{node}')

    def _keep_force(self, msg: WrenchStamped) -> None:
        self.forces.append(msg)
        if self._on_force is not None:
            self._on_force(msg)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(self.name):
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics.append((ord(status.level), status.message, values))

    def transition(self, label: str) -> bool:
        """Request a lifecycle transition by label ('configure', 'activate', ...)."""
        request = ChangeState.Request(transition=Transition(label=label))
        return call(self.ros, self._change, request).success

    def transition_id(self, transition_id: int) -> bool:
        """Request a lifecycle transition by id, as a raw service call would."""
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return call(self.ros, self._change, request).success

    def state(self) -> str:
        """Return the lifecycle state label."""
        return call(self.ros, self._get, GetState.Request()).current_state.label

    def set_param(self, name: str, value) -> SetParametersResult:
        """Set one parameter through the parameter service."""
        return self.params.set_one(name, value)

    def get_param(self, name: str):
        """Read one parameter's value through the parameter service."""
        return self.params.get_one(name)

    def trigger(self, service: str) -> Trigger.Response:
        """Call one of the node's std_srvs/Trigger services (``reset_fault``, ``tare``)."""
        return call_once(self.ros, Trigger, f'/{self.name}/{service}', Trigger.Request())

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
