"""
One closed-loop experiment in this process: sim_plant, controller and reference on sim time.

The three are the package's real node classes, spun by one executor; they
talk over DDS (within one participant) exactly as separate processes would.
``sim_plant`` in lockstep mode publishes ``/clock`` and advances a sample only
when the command for the previous one has arrived, so the run is as fast as
the callbacks allow and the same seed gives the same trace.

Isolation: every run lives in its own namespace (``/sma_demo_<pid>``) with
``/clock`` and ``/diagnostics`` remapped into it, so a demo never talks to a
rig or another simulation on the same ROS domain.  Each run initialises the
default ROS context afresh (the node classes take no context argument, so the
run's namespace, remappings and parameters are global arguments of that
context) and shuts it down after: nothing (time, integrator, wire
temperature) leaks between runs.  Do not call it with the default context
already initialised.
"""
from dataclasses import dataclass, field
import os
import tempfile
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray
import yaml

from sma_control.report import Trace
from sma_control.rosutil import topics
from sma_control.rosutil.qos import DIAGNOSTICS_QOS, SENSOR_QOS
from sma_control.trajectories import Waveform

#: wall seconds without a new force sample before a run is declared stalled
STALL_TIMEOUT = 20.0

Progress = Callable[[float], None]


@dataclass(frozen=True)
class LoopSetup:
    """What one run needs: plant preset, controller parameters, trajectory, length."""

    preset: str
    controller: Dict[str, Any]             # the controller's ros__parameters (nested ok)
    waveform: Waveform
    duration: float                        # s of simulated time
    seed: int = 0
    plant: Dict[str, Any] = field(default_factory=dict)   # extra sim_plant parameters


class Recorder(Node):
    """
    Collect the controller's own record, one row per force sample it answered.

    ``~/state`` carries the force sample, the reference the controller used
    for it and the command it sent; ``sim_plant`` applies that command
    unchanged (it lies inside ``current_limits``, whose max is capped by
    ``max_current``), so the command is the current that flowed until the
    next sample.  Recording the controller's view instead of the topics
    ``force``, ``reference`` and ``current`` separately means no row mixes
    messages of different samples whatever order the executor takes them in.
    """

    def __init__(self) -> None:
        super().__init__('demo_recorder', start_parameter_services=False)
        self._columns: Optional[List[int]] = None   # from the first row's label
        self.time: List[float] = []
        self._rows: List[List[float]] = []
        self.create_subscription(Float64MultiArray, f'controller/{topics.STATE[2:]}',
                                 self._on_state, SENSOR_QOS)

    def _on_state(self, msg: Float64MultiArray) -> None:
        data = msg.data
        if self._columns is None:     # the fields by name: layout.dim[0].label
            names = msg.layout.dim[0].label.split(',')
            self._columns = [names.index(name)
                             for name in ('stamp', 'reference', 'force', 'command')]
        row = [data[i] for i in self._columns]
        self.time.append(row[0])
        self._rows.append(row)

    def trace(self) -> Trace:
        """Return the rows that have a reference (the first samples may precede it)."""
        rows = [r for r in self._rows if r[1] == r[1]]
        return Trace([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows],
                     [r[3] for r in rows])


class OrderedExecutor(SingleThreadedExecutor):
    """
    A single-threaded executor that visits its nodes in the order they were added.

    rclpy keeps an executor's nodes in a set, so whose ready callbacks run
    first follows object addresses.  In a lockstep loop that order decides
    in which sample the controller first sees a reference the reference
    node published (one or two samples after its tick on ``/clock``); a
    fixed order makes every run of one setup the same trace.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._order: List[Node] = []

    def add_node(self, node: Node) -> bool:
        """Add ``node`` after the nodes already added."""
        added = super().add_node(node)
        if added:
            self._order.append(node)
        return added

    def remove_node(self, node: Node) -> None:
        """Remove ``node`` (and its place in the order)."""
        super().remove_node(node)
        if node in self._order:
            self._order.remove(node)

    def get_nodes(self) -> List[Node]:
        """Return the nodes in the order they were added (rclpy's own list, ordered)."""
        present = set(super().get_nodes())
        return [n for n in self._order if n in present]


def _node_classes():
    """Import the plant and controller node classes (late: they pull in their packages)."""
    from sma_control.nodes.controller_node import ControllerNode
    from sma_hw.nodes.sim_plant_node import SimPlantNode
    return SimPlantNode, ControllerNode


def _loop_topics(namespace: str) -> Dict[str, Tuple[str, QoSProfile]]:
    """Return the loop's topics as resolved in ``namespace``: (type, offered QoS)."""
    return {f'{namespace}/{topics.FORCE}': ('geometry_msgs/msg/WrenchStamped', SENSOR_QOS),
            f'{namespace}/{topics.REFERENCE}': ('std_msgs/msg/Float64', SENSOR_QOS),
            f'{namespace}/{topics.CURRENT_COMMAND}': ('std_msgs/msg/Float64', SENSOR_QOS),
            f'{namespace}/{topics.CURRENT}': ('std_msgs/msg/Float64', SENSOR_QOS),
            f'{namespace}/controller/state': ('std_msgs/msg/Float64MultiArray', SENSOR_QOS),
            f'{namespace}/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray',
                                         DIAGNOSTICS_QOS)}


def _record_node(namespace: str):
    """Return a ``record`` node filing the loop's topics without the run's namespace."""
    from sma_control.nodes.record_node import RecordNode

    def in_bag(name: str) -> str:
        return name[len(namespace):] if name.startswith(namespace + '/') else name
    return RecordNode(topic_in_bag=in_bag, known=_loop_topics(namespace))


def _params_file(namespace: str, setup: LoopSetup, bag: Optional[str] = None) -> str:
    """Write the run's parameters, keyed by fully qualified node names."""
    w = setup.waveform
    # autostart (the default) configures and activates the lifecycle node at once
    plant = {'preset': setup.preset, 'seed': setup.seed, 'lockstep': True, 'autostart': True}
    plant.update(setup.plant)
    reference = {'waveform': w.kind, 'offset': w.offset, 'amplitude': w.amplitude,
                 'frequency': w.frequency, 'period': w.period, 'seed': w.seed,
                 'duration': w.duration, 'levels': list(w.levels) or [w.offset]}
    content = {
        '/**': {'ros__parameters': {'use_sim_time': True}},
        f'{namespace}/sim_plant': {'ros__parameters': plant},
        f'{namespace}/controller': {'ros__parameters': setup.controller},
        f'{namespace}/reference': {'ros__parameters': reference},
    }
    if bag:
        content[f'{namespace}/record'] = {'ros__parameters': {'output': bag}}
    handle = tempfile.NamedTemporaryFile('w', prefix='sma_demo_', suffix='.yaml', delete=False)
    with handle:
        yaml.safe_dump(content, handle)
    return handle.name


def run_closed_loop(setup: LoopSetup, progress: Optional[Progress] = None,
                    progress_every: float = 1.0, bag: Optional[str] = None) -> Trace:
    """
    Run ``setup`` for ``setup.duration`` simulated seconds and return its trace.

    ``bag``: also record the loop's topics there (a new folder), as ``record`` does.
    """
    namespace = f'/sma_demo_{os.getpid()}'
    params = _params_file(namespace, setup, bag)
    args = ['--ros-args', '--params-file', params, '-r', f'__ns:={namespace}',
            '-r', f'{topics.CLOCK}:={namespace}/clock',
            '-r', f'{topics.DIAGNOSTICS}:={namespace}/diagnostics',
            '--log-level', 'warn']
    # no rclpy signal handler: Ctrl-C raises KeyboardInterrupt here, and the nodes'
    # shutdown hooks (0 A) still run on a live context
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: List[Node] = []
    executor = OrderedExecutor()
    try:
        plant_class, controller_class = _node_classes()
        from sma_control.nodes.reference_node import ReferenceNode
        recorder = Recorder()
        nodes = [recorder] + ([_record_node(namespace)] if bag else []) \
            + [controller_class(), ReferenceNode(), plant_class()]
        for node in nodes:
            executor.add_node(node)
        _spin_until(executor, recorder, setup.duration, progress, progress_every)
        if bag:
            _drain(executor, nodes[1], f'{namespace}/controller/state', len(recorder.time))
        return recorder.trace()
    finally:
        for node in nodes:
            hook = getattr(node, 'on_shutdown', None)
            if callable(hook):
                hook()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()
        os.unlink(params)


def _drain(executor: SingleThreadedExecutor, record, state_topic: str, rows: int) -> None:
    """Spin until ``record`` has every state row the run's recorder got (the bag whole)."""
    end = time.monotonic() + STALL_TIMEOUT
    entry = record.recorded.get(state_topic)
    while (entry is None or entry.count < rows) and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
        entry = record.recorded.get(state_topic)


def _spin_until(executor: SingleThreadedExecutor, recorder: Recorder, duration: float,
                progress: Optional[Progress], progress_every: float) -> None:
    last_count, last_change = 0, time.monotonic()
    next_report = 0.0
    while True:
        executor.spin_once(timeout_sec=0.05)
        count = len(recorder.time)
        now = time.monotonic()
        if count != last_count:
            last_count, last_change = count, now
            sim_time = recorder.time[-1]
            if sim_time >= duration:
                return
            if progress is not None and sim_time >= next_report:
                progress(sim_time)
                next_report = sim_time + progress_every
        elif now - last_change > STALL_TIMEOUT:
            at = f'{recorder.time[-1]:.2f} s' if recorder.time else 'the start'
            raise RuntimeError(f'closed loop stalled at {at}: no force sample for '
                               f'{STALL_TIMEOUT:g} s of wall time (is sim_plant in lockstep?)')
