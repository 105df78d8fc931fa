"""
The running controller as ``tune -p plant:=live`` reaches it: parameters, ``~/state``, status.

``LiveController`` holds, in the tune node, a client of the controller's
parameter services (``set_parameters_atomically``, ``get_parameters``), a
subscription to its ``~/state`` rows (the field indices read from the names
in ``layout.dim[0].label``, ``STATE_FIELDS`` when a row has none), to its
status on ``/diagnostics``, and a publisher on the ``reference`` topic of
the controller's namespace.  A set is one atomic call, read back afterwards:
a DDS service can execute a request and lose its answer
(docs/reliability.md), so what counts is what the controller then holds.
Signals: SIGINT and SIGTERM only set ``interrupted``; the trial loop looks at
it between samples, so the start parameters are restored on a live context.
"""
from collections import deque
from dataclasses import dataclass
import math
import signal
import time
from typing import Any, Deque, Dict, List, Mapping, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, Float64MultiArray

from sma_control.core.supervisor import STATE_FIELDS
from sma_control.rosutil.apply_params import parameter_message
from sma_control.rosutil.qos import DIAGNOSTICS_QOS, SENSOR_QOS

#: wall seconds to wait for a service, and for one answer before asking again
SERVICE_TIMEOUT = 5.0
#: how often a set whose answer was lost is read back before it counts as not answered
READ_BACK_TRIES = 3
#: ``~/state`` rows the subscription holds while tune is busy: a lockstep loop runs many
#: times real time and does not wait for tune, so a short queue would lose rows
STATE_DEPTH = 20000


class LiveError(RuntimeError):
    """The live wire cannot be tuned on (the message says why and what was restored)."""


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived during live tuning."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@dataclass(frozen=True)
class Row:
    """The fields of one ``~/state`` row that tune uses."""

    stamp: float       # s
    reference: float   # N (NaN before the first reference)
    force: float       # N
    command: float     # A


def qualified(node: Node, target: str) -> str:
    """Return ``target`` as a fully qualified node name (relative: in ``node``'s namespace)."""
    target = target.rstrip('/')
    if target.startswith('/'):
        return target
    return f'{node.get_namespace().rstrip("/")}/{target}'


def _value(msg) -> Any:
    kind = msg.type
    if kind == ParameterType.PARAMETER_BOOL:
        return bool(msg.bool_value)
    if kind == ParameterType.PARAMETER_DOUBLE:
        return float(msg.double_value)
    if kind == ParameterType.PARAMETER_INTEGER:
        return int(msg.integer_value)
    if kind == ParameterType.PARAMETER_STRING:
        return str(msg.string_value)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(x) for x in msg.double_array_value]
    if kind == ParameterType.PARAMETER_NOT_SET:
        return None
    raise LiveError(f'parameter of type {kind} is not one tune sets')


def same(a: Any, b: Any) -> bool:
    """Return True if two parameter values are equal (numbers to 1e-12 relative)."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or isinstance(b, str):
        return a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15)
    return a == b


class LiveController:
    """The controller ``target`` seen from the tune node ``node`` (ApplyError-free: LiveError)."""

    def __init__(self, node: Node, target: str, timeout: float = SERVICE_TIMEOUT) -> None:
        self.node = node
        self.name = qualified(node, target)
        self.timeout = timeout
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self._set = node.create_client(SetParametersAtomically,
                                       f'{self.name}/set_parameters_atomically')
        self._get = node.create_client(GetParameters, f'{self.name}/get_parameters')
        self.rows: Deque[Row] = deque()
        self.raw_rows: Deque[Tuple[int, bytes]] = deque()   # (stamp ns, CDR) for the bag
        self.record = False
        self._columns: Optional[Tuple[int, int, int, int]] = None
        self.status: Optional[Tuple[int, str]] = None       # (level, message), newest
        self.errors: List[str] = []                          # ERROR statuses seen
        self.watch_errors = False
        self._status_name = self.name.lstrip('/')
        namespace = self.name.rsplit('/', 1)[0]
        self.reference_topic = f'{namespace}/reference'
        self._reference = node.create_publisher(Float64, self.reference_topic, SENSOR_QOS)
        self._reference_msg = Float64()
        self.last_reference: Optional[float] = None
        self._state_sub = None
        self.watch_state()
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 DIAGNOSTICS_QOS)
        self.interrupted: Optional[int] = None
        self._old_handlers: Dict[int, Any] = {}

    # -- signals --------------------------------------------------------------
    def catch_signals(self) -> None:
        """SIGINT and SIGTERM from now on set ``interrupted`` (the loop restores, then exits)."""
        def caught(signum, _frame):
            self.interrupted = signum
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old_handlers[sig] = signal.signal(sig, caught)

    def release_signals(self) -> None:
        """Put back the signal handlers ``catch_signals`` replaced."""
        for sig, handler in self._old_handlers.items():
            signal.signal(sig, handler)
        self._old_handlers.clear()

    def check_interrupt(self) -> None:
        """Raise Interrupted if a signal arrived."""
        if self.interrupted is not None:
            raise Interrupted(self.interrupted)

    # -- topics ---------------------------------------------------------------
    def watch_state(self) -> None:
        """Subscribe to the controller's ``~/state`` (rows queue in ``rows`` as they come)."""
        if self._state_sub is None:
            qos = QoSProfile(history=SENSOR_QOS.history, depth=STATE_DEPTH,
                             reliability=SENSOR_QOS.reliability,
                             durability=SENSOR_QOS.durability)
            self._state_sub = self.node.create_subscription(
                Float64MultiArray, f'{self.name}/state', self._on_state, qos)

    def stop_watching(self) -> None:
        """
        Drop the ``~/state`` subscription and the rows queued.

        While tune is busy elsewhere (the model ranking) a lockstep loop runs
        on; its rows would pile up and be worked through, stale, afterwards.
        """
        if self._state_sub is not None:
            self.node.destroy_subscription(self._state_sub)
            self._state_sub = None
        self.rows.clear()
        self.raw_rows.clear()

    def _on_state(self, msg: Float64MultiArray) -> None:
        if self._columns is None:
            names = (msg.layout.dim[0].label.split(',') if msg.layout.dim else [])
            if not all(n in names for n in ('stamp', 'reference', 'force', 'command')):
                names = list(STATE_FIELDS)
            self._columns = tuple(names.index(n)
                                  for n in ('stamp', 'reference', 'force', 'command'))
        data = msg.data
        i, r, f, c = self._columns
        row = Row(float(data[i]), float(data[r]), float(data[f]), float(data[c]))
        self.rows.append(row)
        if self.record:
            self.raw_rows.append((int(round(row.stamp * 1e9)), serialize_message(msg)))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != self._status_name:
                continue
            level = int.from_bytes(status.level, 'little') if isinstance(
                status.level, bytes) else int(status.level)
            self.status = (level, status.message)
            if self.watch_errors and level == int.from_bytes(DiagnosticStatus.ERROR, 'little'):
                self.errors.append(status.message)

    def publish_reference(self, value: float) -> None:
        """Publish ``value`` [N] on the controller's ``reference``."""
        self._reference_msg.data = float(value)
        self._reference.publish(self._reference_msg)
        self.last_reference = float(value)

    def spin(self, seconds: float = 0.02) -> None:
        """Process callbacks once (at most ``seconds`` of wall time waiting)."""
        self.executor.spin_once(timeout_sec=seconds)

    def newest_stamp(self, limit: int = 5000) -> Optional[float]:
        """
        Take every ``~/state`` row already delivered; return the newest one's stamp [s].

        None if no row is waiting.  A loop that runs ahead of tune (lockstep)
        leaves rows in the reader; they were made before anything tune sends now.
        """
        idle = 0
        for _ in range(limit):              # until a few spins take no row (other topics)
            before = len(self.rows)
            self.executor.spin_once(timeout_sec=0.0)
            idle = idle + 1 if len(self.rows) == before else 0
            if idle >= 3:
                break
        return self.rows[-1].stamp if self.rows else None

    def wait_for_rows(self, timeout: float) -> bool:
        """Spin until a ``~/state`` row is waiting; False after ``timeout`` wall s."""
        end = time.monotonic() + timeout
        while not self.rows and time.monotonic() < end:
            self.check_interrupt()
            self.spin(0.05)
        return bool(self.rows)

    # -- parameters -------------------------------------------------------------
    def find(self) -> None:
        """Raise LiveError unless the controller's parameter services answer."""
        for client in (self._set, self._get):
            if not client.wait_for_service(timeout_sec=self.timeout):
                raise LiveError(f'plant:=live: no parameter service {client.srv_name} within '
                                f'{self.timeout:g} s (is the controller running? is apply_to '
                                f'its name?); nothing changed')

    def _call(self, client, request, what: str):
        future = client.call_async(request)
        end = time.monotonic() + self.timeout
        while not future.done() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
        if not future.done() or future.result() is None:
            client.remove_pending_request(future)
            return None
        return future.result()

    def get(self, names: Sequence[str]) -> Dict[str, Any]:
        """Return the controller's values of ``names`` (asked again after a lost answer)."""
        request = GetParameters.Request()
        request.names = list(names)
        for _ in range(READ_BACK_TRIES):
            response = self._call(self._get, request, 'get')
            if response is not None:
                values = [_value(v) for v in response.values]
                missing = [n for n, v in zip(names, values) if v is None]
                if missing:
                    raise LiveError(f'{self.name} has no parameters {missing}: it is not a '
                                    f'controller tune can set')
                return dict(zip(names, values))
        raise LiveError(f'{self.name} did not answer get_parameters within '
                        f'{READ_BACK_TRIES} x {self.timeout:g} s')

    def set(self, values: Mapping[str, Any]) -> Optional[str]:
        """
        Set ``values`` in one atomic call; return the controller's refusal, or None when set.

        A lost answer is settled by reading the values back: set, or still
        the old ones (then asked again); LiveError if it cannot be settled.
        """
        request = SetParametersAtomically.Request()
        request.parameters = [parameter_message(k, v) for k, v in values.items()]
        for _ in range(READ_BACK_TRIES):
            response = self._call(self._set, request, 'set')
            if response is not None:
                result = response.result
                return None if result.successful else (result.reason or 'refused')
            held = self.get(list(values))
            if all(same(held[k], v) for k, v in values.items()):
                return None
        raise LiveError(f'{self.name} did not answer set_parameters_atomically within '
                        f'{READ_BACK_TRIES} x {self.timeout:g} s')

    def close(self) -> None:
        """Take the node out of this object's executor."""
        self.release_signals()
        self.executor.remove_node(self.node)
        self.executor.shutdown()
