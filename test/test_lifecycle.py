"""
``ManagedNode``'s lifecycle interface against rclpy's own, over real DDS.

Two nodes with the same scripted transition callbacks run in one executor:
a plain rclpy ``LifecycleNode`` (rcl's state machine and services) and a
``ManagedNode`` (the state and services kept by the package).  A client
drives both through their ``~/change_state`` services and compares every
answer, ``get_state``, ``get_available_transitions``, the graph and the
``transition_event`` stream.  If a new rclpy or rcl changed the standard
graph, these tests say which entry differs.  Only the ManagedNode is sent
impossible transitions: rclpy's service raises on them (the reason for
ManagedNode).
"""
from typing import Dict, Iterator, List, Tuple

from lifecycle_msgs.msg import Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node

from sma_control.rosutil.lifecycle import GRAPH, ManagedNode, STATES

pytestmark = pytest.mark.ros

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR
RAISE = 'raise'


class Scripted:
    """Transition callbacks that answer what the test scripted (SUCCESS by default)."""

    def script(self, label: str, answer, error_answer=SUCCESS) -> None:
        self.answers = {label: answer}
        self.error_answer = error_answer

    def _answer(self, label: str):
        answer = getattr(self, 'answers', {}).pop(label, SUCCESS)
        if answer == RAISE:
            raise RuntimeError('scripted failure')
        return answer

    def _error(self):
        answer = getattr(self, 'error_answer', SUCCESS)
        if answer == RAISE:
            raise RuntimeError('scripted failure while handling an error')
        return answer

    def on_configure(self, state):
        return self._answer('configure')

    def on_activate(self, state):
        return self._answer('activate')

    def on_deactivate(self, state):
        return self._answer('deactivate')

    def on_cleanup(self, state):
        return self._answer('cleanup')

    def on_shutdown(self, state):
        return self._answer('shutdown')


class Plain(Scripted, LifecycleNode):
    """rclpy's lifecycle node: rcl's state machine and services."""

    def on_error(self, state):
        return self._error()


class Managed(Scripted, ManagedNode):
    """The package's lifecycle node."""

    def handle_error(self, state):
        return self._error()


class Pair:
    """Both nodes, a client node and an executor in a private context."""

    def __init__(self, context: Context) -> None:
        self.plain = Plain('lifecycle_plain', context=context)
        self.managed = Managed('lifecycle_managed', context=context)
        self.client = Node('lifecycle_client', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.plain, self.managed, self.client):
            self.executor.add_node(node)
        self.events: Dict[str, List[Tuple[int, int]]] = {'plain': [], 'managed': []}
        subscriptions = [self.client.create_subscription(
            TransitionEvent, f'/lifecycle_{name}/transition_event',
            lambda m, n=name: self.events[n].append((m.start_state.id, m.goal_state.id)),
            10) for name in self.events]
        self._clients = {}
        # VOLATILE events reach a reader only once it matched the writer (reader side)
        self.spin_until(lambda: all(s.get_publisher_count() for s in subscriptions))

    def spin_until(self, predicate, timeout: float = 20.0) -> bool:
        for _ in range(int(timeout / 0.05)):
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def call(self, name: str, service: str, srv_type, request):
        key = (name, service)
        if key not in self._clients:
            self._clients[key] = self.client.create_client(srv_type,
                                                           f'/lifecycle_{name}/{service}')
        client = self._clients[key]
        assert client.wait_for_service(timeout_sec=20.0), f'/lifecycle_{name}/{service}'
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=20.0)
        assert future.done(), f'/lifecycle_{name}/{service} did not answer'
        return future.result()

    def change(self, name: str, transition_id: int = 0, label: str = '') -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        return self.call(name, 'change_state', ChangeState, request).success

    def state(self, name: str) -> Tuple[int, str]:
        s = self.call(name, 'get_state', GetState, GetState.Request()).current_state
        return s.id, s.label

    def transitions(self, name: str, service: str = 'get_available_transitions'):
        answer = self.call(name, service, GetAvailableTransitions,
                           GetAvailableTransitions.Request())
        return [(t.transition.id, t.transition.label, t.start_state.id, t.start_state.label,
                 t.goal_state.id, t.goal_state.label) for t in answer.available_transitions]

    def spin(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        for node in (self.plain, self.managed, self.client):
            node.destroy_node()


@pytest.fixture
def pair() -> Iterator[Pair]:
    context = Context()
    rclpy.init(context=context)
    p = Pair(context)
    try:
        yield p
    finally:
        p.close()
        rclpy.shutdown(context=context)


def test_graph_and_states_are_rclpys(pair):
    assert pair.transitions('managed', 'get_transition_graph') == \
        pair.transitions('plain', 'get_transition_graph'), \
        'rcl_lifecycle changed its standard graph: update sma_control/rosutil/lifecycle.py GRAPH'
    states = {name: [(s.id, s.label) for s in pair.call(
        name, 'get_available_states', GetAvailableStates,
        GetAvailableStates.Request()).available_states] for name in ('plain', 'managed')}
    assert sorted(states['managed']) == sorted(states['plain']) == sorted(STATES.items())
    assert len(GRAPH) == len(pair.transitions('plain', 'get_transition_graph'))


# (label, the callback's answer, on_error's answer): every outcome of every transition
WALKS = {
    'every success and failure': [
        ('configure', FAILURE, SUCCESS), ('configure', SUCCESS, SUCCESS),
        ('activate', FAILURE, SUCCESS), ('activate', SUCCESS, SUCCESS),
        ('deactivate', FAILURE, SUCCESS), ('deactivate', SUCCESS, SUCCESS),
        ('cleanup', FAILURE, SUCCESS), ('cleanup', SUCCESS, SUCCESS),
        ('configure', SUCCESS, SUCCESS), ('activate', SUCCESS, SUCCESS),
        ('shutdown', FAILURE, SUCCESS)],
    'errors handled go unconfigured': [
        ('configure', ERROR, SUCCESS), ('configure', SUCCESS, SUCCESS),
        ('activate', RAISE, SUCCESS), ('configure', SUCCESS, SUCCESS),
        ('cleanup', ERROR, SUCCESS), ('configure', SUCCESS, SUCCESS),
        ('activate', SUCCESS, SUCCESS), ('deactivate', ERROR, SUCCESS),
        ('shutdown', ERROR, SUCCESS), ('shutdown', SUCCESS, SUCCESS)],
    'an error not handled finalizes': [
        ('configure', SUCCESS, SUCCESS), ('activate', ERROR, FAILURE)],
    'an error while handling finalizes': [
        ('configure', ERROR, RAISE)],
    'shutdown from inactive': [
        ('configure', SUCCESS, SUCCESS), ('shutdown', SUCCESS, SUCCESS)],
}


@pytest.mark.parametrize('walk', sorted(WALKS))
def test_every_transition_ends_where_rclpys_does(pair, walk):
    for label, answer, error_answer in WALKS[walk]:
        for node in (pair.plain, pair.managed):
            node.script(label, answer, error_answer)
        step = f'{walk}: {label} answered {answer}, on_error {error_answer}'
        assert pair.change('managed', label=label) == pair.change('plain', label=label), step
        assert pair.state('managed') == pair.state('plain'), step
        assert pair.transitions('managed') == pair.transitions('plain'), step
    pair.spin_until(lambda: len(pair.events['managed']) >= len(pair.events['plain']) > 0
                    and pair.events['plain'][-1][1] == pair.state('plain')[0], 10.0)
    pair.spin(0.2)
    assert pair.events['managed'] == pair.events['plain'], walk


def test_an_impossible_transition_is_refused_and_changes_nothing(pair):
    node = pair.managed
    for transition_id in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CLEANUP, 10,
                          255):
        assert not pair.change('managed', transition_id)
        assert pair.state('managed') == (1, 'unconfigured')
    assert not pair.change('managed', label='activate')
    assert not pair.change('managed', label='no_such_transition')
    assert node.trigger_activate() is None                  # the public triggers too
    assert pair.change('managed', Transition.TRANSITION_CONFIGURE)
    assert pair.state('managed') == (2, 'inactive')
    assert node.lifecycle_state.label == 'inactive'
    assert node.trigger_shutdown() == SUCCESS
    assert node.trigger_shutdown() is None                  # nothing after finalized
    assert not pair.change('managed', label='configure')
    assert pair.state('managed') == (4, 'finalized')


def test_a_subclass_must_handle_errors_in_handle_error():
    class Overrides(ManagedNode):
        def on_error(self, state):
            return SUCCESS

    with pytest.raises(TypeError, match='override handle_error, not on_error'):
        Overrides('never_created')
