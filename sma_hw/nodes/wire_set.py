"""
Several simulated wires in one ``sim_plant`` process, under one lockstep clock.

``sim_plant --ros-args -p wires:=[left_wire,right_wire]`` runs one full
``sim_plant`` node per wire, ``<ns>/<wire>/sim_plant``, each with its own
topics (``/left_wire/force``, ...), parameters, lifecycle and diagnostics
(``hardware_id`` the wire's name).  ``presets`` and ``seeds``, aligned with
``wires``, give each wire its own preset and seed (a preset names its physics
family, ``sma_hw.plant.families``, so one process can mix families); every other parameter
given with ``-p`` applies to every wire (a params file can key one wire by
its node name, ``/left_wire/sim_plant``).

Why one process: two lockstep ``sim_plant``s each publish ``/clock``, so
simulated time jumps back and forth between them and the controllers time
out.  Here a :class:`SharedClock` owns the one simulated time: it publishes
``/clock`` once per sample, has every active wire take that sample, and
advances when every one of them got its command for the sample (or after
``lockstep_timeout`` of wall time, counted per wire that did not answer).
It starts when every wire that is not shut down is active and has its
peers (a ``force`` subscriber and a ``current_command`` publisher); a wire
deactivated later leaves the clock and, activated again, rejoins it at the
next sample.

A lockstep ``sim_plant`` that sees another publisher of its ``/clock``
before its simulated time starts refuses to start (:func:`clock_conflict`).
"""
import re
from typing import Dict, Iterable, List, Optional, Set, Tuple, Union

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from sma_control.rosutil import topics
from sma_control.rosutil.errors import ConfigurationError
from sma_control.rosutil.params import node_options, ParameterSet, ParamSpec, Values
from sma_hw.plant.families import family_of

#: a wire: a ``SimPlantNode`` (whose module imports this one, hence no import here)
SimPlantNode = Node

#: wall-time poll period of the shared clock's start-up handshake [s]
HANDSHAKE_POLL = 0.01
#: a wire's name: one ROS name token (it becomes a namespace)
WIRE_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
#: every wire of one clock has these alike (one clock, one sample period)
SHARED = ('lockstep', 'sample_rate')
#: the status of a wire whose own peers are missing (as a single sim_plant's)
NO_PEERS = 'lockstep: waiting for a force subscriber and a current_command publisher'
#: the node name rmw reports for an endpoint whose participant's names are not known yet
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: the constraint shown for wires, presets and seeds
FIXED = 'set at start'


def wire_specs() -> List[ParamSpec]:
    """
    Return the parameters that make a sim_plant process several wires (every sim_plant has them).

    Fixed at start (``refuse_change``), but not declared read-only: rclpy
    could then not give the empty default its array type.
    """
    return [
        ParamSpec('wires', [], 'several wires in this process under one lockstep clock, '
                  'one sim_plant node per wire in the namespace of its name '
                  '(empty: this node is the one wire)', constraints=FIXED, element_type=str),
        ParamSpec('presets', [], "each wire's preset, aligned with wires; its physics "
                  'family follows from it (empty: preset and physics for every wire)',
                  constraints=FIXED, element_type=str),
        ParamSpec('seeds', [], "each wire's noise seed, aligned with wires (empty: seed "
                  'for every wire)', constraints=FIXED, element_type=int),
    ]


def refuse_change(old: Values, new: Values) -> Optional[str]:
    """Return why a run-time change of ``wires``, ``presets`` or ``seeds`` is refused."""
    for spec in wire_specs():
        if list(new[spec.name]) != list(old[spec.name]):
            return f'{spec.name} is fixed at start (-p {spec.name}:=[...])'
    return None


def validate_wires(values: Values) -> Optional[str]:
    """Return why ``wires``, ``presets`` and ``seeds`` do not fit together, or None."""
    wires = list(values['wires'])
    for name in wires:
        if not WIRE_NAME.match(name):
            return (f'wires: {name!r} is not a wire name (a letter, then letters, digits '
                    f'or _; it becomes the namespace /{name})')
    doubles = sorted({w for w in wires if wires.count(w) > 1})
    if doubles:
        return f'wires: {", ".join(doubles)} given twice'
    for key in ('presets', 'seeds'):
        given = list(values[key])
        if given and not wires:
            return f'{key} is given without wires (one value per wire of wires)'
        if given and len(given) != len(wires):
            return (f'{key} has {len(given)} values for {len(wires)} wires '
                    f'(one per wire, in the order of wires)')
    for name in values['presets']:
        try:
            family_of(name)       # the wire's own node refuses a preset of another physics
        except ValueError as exc:
            return f'presets: {exc}'

    return None


def plan_wires(namespace: str, values: Values) -> List[Tuple[str, str, Dict[str, object]]]:
    """
    Return (wire, namespace, parameter overrides) per wire; raise ConfigurationError.

    ``namespace`` is the process's (``-r __ns:=``); each wire lives below it.
    """
    reason = validate_wires(values)
    if reason:
        raise ConfigurationError(f'invalid parameters: {reason}')
    base = namespace.rstrip('/')
    plans = []
    for i, wire in enumerate(values['wires']):
        overrides: Dict[str, object] = {}
        if values['presets']:
            overrides['preset'] = values['presets'][i]
            overrides['physics'] = family_of(values['presets'][i])   # the preset's family
        if values['seeds']:
            overrides['seed'] = int(values['seeds'][i])
        plans.append((wire, f'{base}/{wire}', overrides))
    return plans


def _read_wire_parameters(name: str) -> Tuple[str, Values]:
    """Read wires, presets and seeds (and the process namespace) before any wire exists."""
    probe = Node(name, **node_options(start_parameter_services=False, enable_rosout=False))
    try:
        values = ParameterSet(probe, wire_specs(), lambda _values: None,
                              lambda _values: None, last=False).values
        return probe.get_namespace(), values
    finally:
        probe.destroy_node()


def make_nodes(node_class: type, name: str = 'sim_plant') -> Union[Node, List[Node]]:
    """
    Build the process's nodes: one ``node_class`` node, or one per wire of ``wires``.

    If a wire cannot start, the wires already built are shut down (0 A) and
    the error is raised.
    """
    namespace, values = _read_wire_parameters(name)
    plans = plan_wires(namespace, values)
    if not plans:
        return node_class()
    clock = SharedClock()
    nodes: List[Node] = []
    try:
        for wire, wire_ns, overrides in plans:
            nodes.append(node_class(
                shared_clock=clock, hardware_id=wire,
                cli_args=['--ros-args', '-r', f'__ns:={wire_ns}'],
                parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]))
    except BaseException:
        for node in nodes:
            node.on_shutdown()
            node.destroy_node()
        raise
    return nodes


def wire_name(node: Node) -> str:
    """Return a wire's name: the last part of its namespace."""
    return node.get_namespace().rstrip('/').rsplit('/', 1)[-1] or node.get_name()


def clock_conflict(node: Node, own: Iterable[str]) -> Optional[str]:
    """
    Return the refusal if a node other than ``own`` publishes ``node``'s ``/clock``.

    Two lockstep clocks on one topic make simulated time step backward; a
    wall-time ``sim_plant`` does not advertise ``/clock``, so any other
    publisher is another clock (a lockstep sim_plant, a bag played with
    ``--clock``, a simulator).
    """
    topic = node.resolve_topic_name(topics.CLOCK)
    publishers = node.get_publishers_info_by_topic(topic)
    if any(i.node_name == UNKNOWN_NODE for i in publishers):
        return None          # discovered before its node's name: known at a later poll
    others = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                     for i in publishers} - set(own))
    if not others:
        return None
    return (f'lockstep: {", ".join(others)} already publishes {topic}; a second lockstep '
            f'clock would step simulated time backward. Run several wires under one clock '
            f'(sim_plant --ros-args -p wires:=[left_wire,right_wire]) or remap {topic}')


class SharedClock:
    """One simulated time for several wires: a sample advances when every wire answered."""

    def __init__(self) -> None:
        self.wires: List[SimPlantNode] = []      # every wire of the set, in order
        self._joined: List[SimPlantNode] = []    # the active wires that take samples
        self._waiting: Set[int] = set()            # id() of the wires that owe a command
        self._fresh: Set[int] = set()              # joined while running: no sample yet
        self._sim_ns: Optional[int] = None
        self._handshake = None
        self._timeout = None
        self._stepping = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

    @property
    def host(self) -> SimPlantNode:
        """Return the wire whose node carries the clock's publisher and timers (the first)."""
        return self.wires[0]

    @property
    def running(self) -> bool:
        """Return whether simulated time runs (after the handshake, until every wire left)."""
        return self._timeout is not None

    def add(self, wire: SimPlantNode) -> None:
        """Register a wire (before it may start); every wire shares lockstep and sample_rate."""
        if self.wires:
            first = self.wires[0]
            for key in SHARED:
                mine, theirs = wire.params.values[key], first.params.values[key]
                if mine != theirs:
                    raise ConfigurationError(
                        f'invalid parameters: wires: every wire of one sim_plant has the same '
                        f'{key} ({wire_name(first)}: {theirs}, {wire_name(wire)}: {mine}); '
                        f'set it once for all wires')
        self.wires.append(wire)

    # --- a wire's lifecycle -------------------------------------------------------------
    def join(self, wire: SimPlantNode) -> None:
        """Take an activated wire: it samples from the start, or from the next sample."""
        if any(w is wire for w in self._joined):
            return
        self._joined = [w for w in self.wires if w is wire or any(w is j for j in self._joined)]
        if self.running:
            self._fresh.add(id(wire))
        elif self._handshake is None:
            self._handshake = self.host.create_timer(HANDSHAKE_POLL, self._try_start,
                                                     clock=self._steady)

    def leave(self, wire: SimPlantNode) -> None:
        """Let a wire that stopped sampling go: the clock no longer waits for it."""
        if not any(w is wire for w in self._joined):
            return
        self._joined = [w for w in self._joined if w is not wire]
        self._waiting.discard(id(wire))
        self._fresh.discard(id(wire))
        if not self._joined:
            self._stop()
        elif self.running and not self._waiting and not self._stepping:
            self._advance()          # the others had answered: do not wait for a timeout

    def answered(self, wire: SimPlantNode) -> None:
        """Note that ``wire`` got its command for the sample; advance once all answered."""
        if id(wire) in self._waiting:
            self._waiting.discard(id(wire))
            if not self._waiting:
                self._advance()

    def retime(self) -> None:
        """Take a changed lockstep_timeout into account."""
        if self._timeout is not None:
            self.host.destroy_timer(self._timeout)
            self._timeout = self.host.create_timer(self._timeout_s(), self._on_timeout,
                                                   clock=self._steady)

    # --- time ---------------------------------------------------------------------------
    def _period_ns(self) -> int:
        return int(round(1e9 / self.host.params.values['sample_rate']))

    def _timeout_s(self) -> float:
        return max(float(w.params.values['lockstep_timeout']) for w in self.wires)

    def _try_start(self) -> None:
        problem = clock_conflict(self.host, [w.get_fully_qualified_name() for w in self.wires])
        if problem:
            raise ConfigurationError(problem)
        pending = [w for w in self.wires
                   if not w.exit_requested and not (w.active and w.peers_connected())]
        if pending:
            self._report_waiting(pending)
            return
        self.host.destroy_timer(self._handshake)
        self._handshake = None
        self._timeout = self.host.create_timer(self._timeout_s(), self._on_timeout,
                                               clock=self._steady)
        self._sim_ns = 0 if self._sim_ns is None else self._sim_ns + self._period_ns()
        for wire in self._joined:
            wire.begin_run(self._sim_ns)
        self._step()

    def _report_waiting(self, pending: List[SimPlantNode]) -> None:
        missing = '; '.join(f'{wire_name(w)} {"without peers" if w.active else "inactive"}'
                            for w in pending)
        for wire in self._joined:
            if not wire.peers_connected():
                wire.lockstep_waiting(NO_PEERS)
            else:
                wire.lockstep_waiting(f'lockstep: waiting for the other wires ({missing})'[:128])

    def _step(self) -> None:
        """Publish ``/clock`` once, then every joined wire takes the sample."""
        self.host.publish_clock(self._sim_ns)
        self._stepping = True
        try:
            for wire in list(self._joined):
                if id(wire) in self._fresh:
                    self._fresh.discard(id(wire))
                    wire.begin_run(self._sim_ns)
                wire.sample_at(self._sim_ns)
        finally:
            self._stepping = False
        self._waiting = {id(w) for w in self._joined if w.active}
        if not self._joined:
            self._stop()
        elif self._timeout is not None:
            self._timeout.reset()

    def _advance(self) -> None:
        self._sim_ns += self._period_ns()
        self._step()

    def _on_timeout(self) -> None:
        if self._waiting:
            for wire in self._joined:
                if id(wire) in self._waiting:
                    wire.count_lockstep_timeout()
            self._advance()

    def _stop(self) -> None:
        for timer in (self._handshake, self._timeout):
            if timer is not None:
                self.host.destroy_timer(timer)
        self._handshake = self._timeout = None
        self._waiting.clear()
        self._fresh.clear()
