"""
A lifecycle node whose lifecycle services are answered with public rclpy API.

rclpy's own ``~/change_state`` hands any transition id to rcl, which logs
``No transition matching …`` and raises when the id is not valid from the
current state: a raw ``ros2 service call`` with a wrong id would end the
process, and the log would not say which request was refused.
``ManagedNode`` creates its node without rcl's communication interface
(``enable_communication_interface=False``, a public argument of
``LifecycleNode``) and offers the five ``lifecycle_msgs`` services itself,
on the same names and QoS, so ``ros2 lifecycle`` works unchanged (rcl still
publishes ``~/transition_event``: that publisher does not depend on the
argument).  It keeps the current state from the standard graph below
(``test_lifecycle.py`` checks the graph and every outcome against a plain
rclpy ``LifecycleNode``), refuses a transition that is not available with
``success: false`` and one line, ``transition 3 'activate' refused: not
available from 'unconfigured' …``, and runs the others through the public
``trigger_*`` methods.

The outcome of a transition whose callback ended in ERROR depends on
``on_error``'s answer, so subclasses handle it in ``handle_error`` (this
class's ``on_error`` records the answer).
"""
from typing import Dict, List, Optional, Tuple

from lifecycle_msgs.msg import State, Transition, TransitionDescription
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import qos_profile_services_default

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR

#: every state of the standard ROS 2 lifecycle: id -> label
STATES: Dict[int, str] = {
    State.PRIMARY_STATE_UNKNOWN: 'unknown',
    State.PRIMARY_STATE_UNCONFIGURED: 'unconfigured',
    State.PRIMARY_STATE_INACTIVE: 'inactive',
    State.PRIMARY_STATE_ACTIVE: 'active',
    State.PRIMARY_STATE_FINALIZED: 'finalized',
    State.TRANSITION_STATE_CONFIGURING: 'configuring',
    State.TRANSITION_STATE_CLEANINGUP: 'cleaningup',
    State.TRANSITION_STATE_SHUTTINGDOWN: 'shuttingdown',
    State.TRANSITION_STATE_ACTIVATING: 'activating',
    State.TRANSITION_STATE_DEACTIVATING: 'deactivating',
    State.TRANSITION_STATE_ERRORPROCESSING: 'errorprocessing',
}

_U, _I, _A, _F = (State.PRIMARY_STATE_UNCONFIGURED, State.PRIMARY_STATE_INACTIVE,
                  State.PRIMARY_STATE_ACTIVE, State.PRIMARY_STATE_FINALIZED)
_ERR = State.TRANSITION_STATE_ERRORPROCESSING
_OUTCOME_LABELS = ('transition_success', 'transition_failure', 'transition_error')


def _outcomes(first_id: int, via: int, success: int, failure: int,
              error: int) -> List[Tuple[int, str, int, int]]:
    goals = (success, failure, error)
    return [(first_id + k, _OUTCOME_LABELS[k], via, goals[k]) for k in range(3)]


#: the standard graph (rcl_lifecycle's default state machine): (id, label, start, goal)
GRAPH: List[Tuple[int, str, int, int]] = [
    (Transition.TRANSITION_CONFIGURE, 'configure', _U, State.TRANSITION_STATE_CONFIGURING),
    *_outcomes(10, State.TRANSITION_STATE_CONFIGURING, _I, _U, _ERR),
    (Transition.TRANSITION_CLEANUP, 'cleanup', _I, State.TRANSITION_STATE_CLEANINGUP),
    *_outcomes(20, State.TRANSITION_STATE_CLEANINGUP, _U, _I, _ERR),
    (Transition.TRANSITION_ACTIVATE, 'activate', _I, State.TRANSITION_STATE_ACTIVATING),
    *_outcomes(30, State.TRANSITION_STATE_ACTIVATING, _A, _I, _ERR),
    (Transition.TRANSITION_DEACTIVATE, 'deactivate', _A, State.TRANSITION_STATE_DEACTIVATING),
    *_outcomes(40, State.TRANSITION_STATE_DEACTIVATING, _I, _A, _ERR),
    (Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 'shutdown', _U,
     State.TRANSITION_STATE_SHUTTINGDOWN),
    (Transition.TRANSITION_INACTIVE_SHUTDOWN, 'shutdown', _I, State.TRANSITION_STATE_SHUTTINGDOWN),
    (Transition.TRANSITION_ACTIVE_SHUTDOWN, 'shutdown', _A, State.TRANSITION_STATE_SHUTTINGDOWN),
    *_outcomes(50, State.TRANSITION_STATE_SHUTTINGDOWN, _F, _F, _ERR),
    *_outcomes(60, _ERR, _U, _F, _F),
]

#: the transitions a request may ask for (the others are the callbacks' outcomes)
_REQUESTABLE = {t[0] for t in GRAPH if t[1] not in _OUTCOME_LABELS}


def available(state: int) -> List[Tuple[int, str, int, int]]:
    """Return the transitions a request may ask for from ``state``."""
    return [t for t in GRAPH if t[2] == state and t[0] in _REQUESTABLE]


def outcome(via: int, code: TransitionCallbackReturn) -> Tuple[int, str, int, int]:
    """Return the transition a callback's ``code`` takes from the transition state ``via``."""
    label = _OUTCOME_LABELS[(SUCCESS, FAILURE, ERROR).index(code)]
    return next(t for t in GRAPH if t[2] == via and t[1] == label)


Step = Tuple[int, str, int, int]


def find_transition(state: int, transition_id: int, label: str) -> Optional[Step]:
    """Return the requested transition if it is available from ``state`` (label first)."""
    for t in available(state):
        if (label and t[1] == label) or (not label and t[0] == transition_id):
            return t
    return None


def _description(t: Tuple[int, str, int, int]) -> TransitionDescription:
    item = TransitionDescription()
    item.transition = Transition(id=t[0], label=t[1])
    item.start_state = State(id=t[2], label=STATES[t[2]])
    item.goal_state = State(id=t[3], label=STATES[t[3]])
    return item


class ManagedNode(LifecycleNode):
    """A LifecycleNode with its own lifecycle services (see the module's docstring)."""

    def __init__(self, node_name: str, **node_kwargs) -> None:
        """Create the node and its lifecycle interface; it starts ``unconfigured``."""
        if type(self).on_error is not ManagedNode.on_error:
            raise TypeError(f'{type(self).__name__}: override handle_error, not on_error '
                            f'(ManagedNode keeps the state from its answer)')
        super().__init__(node_name, enable_communication_interface=False, **node_kwargs)
        self._state_id = State.PRIMARY_STATE_UNCONFIGURED
        self._error_answer = SUCCESS
        services = qos_profile_services_default
        self.create_service(ChangeState, '~/change_state', self._on_change_state,
                            qos_profile=services)
        self.create_service(GetState, '~/get_state', self._on_get_state, qos_profile=services)
        self.create_service(GetAvailableStates, '~/get_available_states',
                            self._on_get_available_states, qos_profile=services)
        self.create_service(GetAvailableTransitions, '~/get_available_transitions',
                            self._on_get_available_transitions, qos_profile=services)
        self.create_service(GetAvailableTransitions, '~/get_transition_graph',
                            self._on_get_transition_graph, qos_profile=services)

    # --- the state ----------------------------------------------------------------------
    @property
    def lifecycle_state(self) -> LifecycleState:
        """Return the current lifecycle state (label, id)."""
        return LifecycleState(label=STATES[self._state_id], state_id=self._state_id)

    def transition(self, transition_id: int,
                   label: str = '') -> Optional[TransitionCallbackReturn]:
        """
        Run the requested transition; None (and a logged line) if it is not available.

        ``label`` takes precedence over ``transition_id``, as in rclpy's service.
        """
        chosen = find_transition(self._state_id, transition_id, label)
        if chosen is None:
            offered = ', '.join(f'{t[0]} {t[1]!r}' for t in available(self._state_id))
            label = label or next((t[1] for t in GRAPH if t[0] == transition_id), '')
            self.get_logger().warning(
                f'transition {transition_id} {label!r} refused: not available from '
                f'{STATES[self._state_id]!r} (available: {offered or "none"})')
            return None
        trigger = {
            Transition.TRANSITION_CONFIGURE: super().trigger_configure,
            Transition.TRANSITION_CLEANUP: super().trigger_cleanup,
            Transition.TRANSITION_ACTIVATE: super().trigger_activate,
            Transition.TRANSITION_DEACTIVATE: super().trigger_deactivate,
        }.get(chosen[0], super().trigger_shutdown)
        self._move(chosen)
        self._error_answer = SUCCESS
        code = trigger()
        self._move(outcome(chosen[3], code))
        if code == ERROR:
            self._move(outcome(_ERR, self._error_answer))
        return code

    def _move(self, t: Tuple[int, str, int, int]) -> None:
        self._state_id = t[3]

    # --- the public triggers, through the state kept here --------------------------------
    def trigger_configure(self) -> Optional[TransitionCallbackReturn]:
        """Configure; None if not available from the current state."""
        return self.transition(Transition.TRANSITION_CONFIGURE)

    def trigger_cleanup(self) -> Optional[TransitionCallbackReturn]:
        """Clean up; None if not available from the current state."""
        return self.transition(Transition.TRANSITION_CLEANUP)

    def trigger_activate(self) -> Optional[TransitionCallbackReturn]:
        """Activate; None if not available from the current state."""
        return self.transition(Transition.TRANSITION_ACTIVATE)

    def trigger_deactivate(self) -> Optional[TransitionCallbackReturn]:
        """Deactivate; None if not available from the current state."""
        return self.transition(Transition.TRANSITION_DEACTIVATE)

    def trigger_shutdown(self) -> Optional[TransitionCallbackReturn]:
        """Shut down from any primary state but finalized; None otherwise."""
        shutdown = [t for t in available(self._state_id) if t[1] == 'shutdown']
        if not shutdown:
            return None
        return self.transition(shutdown[0][0])

    # --- errors -------------------------------------------------------------------------
    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Record ``handle_error``'s answer (it decides unconfigured or finalized)."""
        try:
            answer = self.handle_error(state)
        except Exception as exc:   # as rclpy: an exception is ERROR, i.e. finalized
            self.get_logger().error(f'error handling failed: {exc}')
            answer = ERROR
        self._error_answer = answer
        return answer

    def handle_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Handle a transition that ended in ERROR; SUCCESS goes unconfigured."""
        return SUCCESS

    # --- the services -------------------------------------------------------------------
    def _on_change_state(self, request: ChangeState.Request,
                         response: ChangeState.Response) -> ChangeState.Response:
        code = self.transition(request.transition.id, request.transition.label)
        response.success = code == SUCCESS
        return response

    def _on_get_state(self, request: GetState.Request,
                      response: GetState.Response) -> GetState.Response:
        response.current_state = State(id=self._state_id, label=STATES[self._state_id])
        return response

    def _on_get_available_states(self, request: GetAvailableStates.Request,
                                 response: GetAvailableStates.Response
                                 ) -> GetAvailableStates.Response:
        response.available_states = [State(id=i, label=label) for i, label in STATES.items()]
        return response

    def _on_get_available_transitions(self, request: GetAvailableTransitions.Request,
                                      response: GetAvailableTransitions.Response
                                      ) -> GetAvailableTransitions.Response:
        response.available_transitions = [_description(t) for t in available(self._state_id)]
        return response

    def _on_get_transition_graph(self, request: GetAvailableTransitions.Request,
                                 response: GetAvailableTransitions.Response
                                 ) -> GetAvailableTransitions.Response:
        response.available_transitions = [_description(t) for t in GRAPH]
        return response
