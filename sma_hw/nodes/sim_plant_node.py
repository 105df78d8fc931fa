"""
``sim_plant``: the simulated wire, a drop-in for ``hardware``.

Same topics, sampling, limits and lifecycle as ``hardware`` (the shared
:class:`~sma_hw.nodes.rig_node.RigNode`), around the physics of
``sma_hw.plant``.  ``autostart`` is true, so ``ros2 run sma_control
sim_plant`` just runs.

Two time bases:

* wall time (default): a timer samples at ``sample_rate``; the wire is
  integrated between events with the current that was applied.
* ``lockstep:=true``: the node owns simulated time.  It publishes
  ``/clock`` (for nodes started with ``use_sim_time:=true``) and stamps
  every sample with simulated time; after publishing sample k it waits for
  the command for sample k -- the first ``current_command`` received after
  it -- applies it and only then integrates one sample period and publishes
  sample k+1.  If none arrives within ``lockstep_timeout`` of wall time it
  advances anyway with the current it holds.  The run starts once ``force``
  has a subscriber and ``current_command`` a publisher, so the first sample
  is not lost to discovery.  With ``use_sim_time`` the node sets its own
  clock to the simulated time it makes, instead of taking back its own
  ``/clock`` over DDS (a message and a callback per sample saved).  Only a
  lockstep node advertises ``/clock``; one that sees another publisher of
  it before its simulated time starts refuses to start.

``wires:=[left_wire, right_wire]``: one node per wire in this process,
under one lockstep clock (``sma_hw.nodes.wire_set``).
"""
from dataclasses import fields
import time
from typing import Dict, List, Optional

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg

from sma_control.rosutil import topics
from sma_control.rosutil.params import ParameterSet, ParamSpec, Values
from sma_control.rosutil.qos import SENSOR_QOS
from sma_control.rosutil.runner import ConfigurationError, main_for, PER_SAMPLE_EXECUTOR
from sma_hw.backends import SimulatedRig
from sma_hw.nodes import wire_set
from sma_hw.nodes.rig_node import common_specs, RigNode
from sma_hw.plant.faults import FAULTS, FaultSpec
from sma_hw.plant.params import WireParams
from sma_hw.plant.families import (DEFAULT_FAMILY, FAMILIES, FAMILY_PRESETS, family_params,
                                   resolve_preset)
from sma_hw.plant.presets import DEFAULT_PRESET, preset

#: wall-time poll period of the lockstep start-up handshake [s]
HANDSHAKE_POLL = 0.01


def sim_specs() -> List[ParamSpec]:
    """Parameters of sim_plant beyond the common rig ones."""
    return [
        ParamSpec('physics', DEFAULT_FAMILY,
                  'constitutive law of the simulated wire (docs/simulated-wire.md#physics-'
                  'families): cosine (Liang-Rogers) or sublayer (Tanaka kinetics, sublayer '
                  'branches)', read_only=True, constraints=f'one of {list(FAMILIES)}'),
        ParamSpec('preset', '', "wire preset of the physics family (empty: the family's "
                  'first)', read_only=True,
                  constraints='; '.join(f'{family}: {", ".join(names)}'
                                        for family, names in FAMILY_PRESETS.items())),
        ParamSpec('seed', 0, 'noise seed: the same seed gives the same run', read_only=True),
        ParamSpec('lockstep', False,
                  'own simulated time: publish /clock, advance a sample per command',
                  read_only=True),
        ParamSpec('lockstep_timeout', 1.0,
                  'lockstep: advance without a command after this much wall time',
                  value_range=(0.001, 60.0), unit='s'),
        ParamSpec('fault', 'none',
                  'injected rig fault from fault_at on (docs/simulated-wire.md#injected-faults)',
                  read_only=True, constraints=f'one of {list(FAULTS)}'),
        ParamSpec('fault_at', 0.0,
                  "when the fault starts, in the wire's simulated time (lockstep: the force "
                  'stamps; wall time: since activation)', read_only=True,
                  value_range=(0.0, 1.0e6), unit='s'),
    ] + wire_set.wire_specs()


def plant_specs(base: WireParams) -> List[ParamSpec]:
    """One read-only ``plant.<field>`` parameter per WireParams field, preset value default."""
    return [ParamSpec(f'plant.{f.name}', getattr(base, f.name),
                      f'{f.metadata["doc"]} (default: the preset\'s value)',
                      read_only=True, unit=f.metadata['unit'])
            for f in fields(WireParams)]


PURPOSE = ("The simulated SMA wire, a drop-in for hardware: same topics ('force' out, N; "
           "'current_command' in, 'current' out, A), limits, watchdog and lifecycle, "
           'around a physical model of the wire. autostart:=true, so it just runs; '
           'lockstep:=true owns simulated time (/clock) and advances one sample per '
           'command; wires:=[left_wire, right_wire] simulates several wires under one '
           'lockstep clock in this process. plant.* defaults below are those of the '
           'default preset.')

#: every parameter as the node declares them, plant.* with the default preset's values
SPECS = tuple(common_specs(autostart=True) + sim_specs()
              + plant_specs(preset(DEFAULT_PRESET)))


class SimPlantNode(RigNode):
    """The rig node on the simulated wire."""

    def __init__(self, shared_clock: Optional[wire_set.SharedClock] = None,
                 hardware_id: str = '', **node_kwargs) -> None:
        """
        Create the node; ``node_kwargs`` go to rclpy (context, parameter_overrides).

        ``shared_clock``: this node is one wire of several (``wire_set``).
        """
        self._shared = shared_clock
        self._lockstep = False
        self._sim_ns: Optional[int] = None     # stamp of the last lockstep sample
        self._waiting = False                  # lockstep: sample published, no command yet
        self._handshake = None
        self._timeout_timer = None
        self._lockstep_timeouts = 0
        self._lockstep_samples = 0
        self._run_start: Optional[tuple] = None  # (wall s, sim ns) at the lockstep start
        self._plant: Optional[ParameterSet] = None
        self._own_clock = False
        super().__init__('sim_plant', sim_specs(), autostart=True, more_parameters=True,
                         hardware_id=hardware_id, **node_kwargs)
        self._lockstep = bool(self.params.values['lockstep'])
        try:
            base = family_params(self.params.values['physics'], self.params.values['preset'])
        except ValueError as exc:
            raise ConfigurationError(str(exc)) from exc
        self._plant = ParameterSet(self, plant_specs(base), self._validate_plant,
                                   lambda values: None)
        self._clock_pub = (self.create_publisher(ClockMsg, topics.CLOCK, SENSOR_QOS)
                           if self._lockstep else None)
        self._own_clock = self._lockstep and self._drive_own_clock()
        if self._shared is not None:
            self._shared.add(self)
        self.finish_startup()

    def _drive_own_clock(self) -> bool:
        """
        In lockstep on simulated time, stop taking our own ``/clock`` back over DDS.

        The node makes simulated time, so it sets its clock directly at each
        sample (``_publish_sample``); return True if it does.
        """
        if not self.get_parameter('use_sim_time').value:
            return False
        clock_topic = self.resolve_topic_name(topics.CLOCK)
        for sub in list(self.subscriptions):
            if sub.topic_name == clock_topic and sub.msg_type is ClockMsg:
                self.destroy_subscription(sub)
        return True

    # --- parameters -------------------------------------------------------------------
    def _overrides(self, values: Values) -> Dict[str, object]:
        return {k[len('plant.'):]: v for k, v in values.items() if k.startswith('plant.')}

    @staticmethod
    def preset_name(values: Values) -> str:
        """Return the preset the parameters name: ``preset``, or the physics family's first."""
        return resolve_preset(values['physics'], values['preset'])

    def wire_params(self) -> WireParams:
        """Return the preset with every plant.* parameter applied."""
        return preset(self.preset_name(self.params.values),
                      **self._overrides(self._plant.values))

    def _validate_plant(self, values: Values) -> Optional[str]:
        try:
            preset(self.preset_name(self.params.values), **self._overrides(values))
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None

    @staticmethod
    def fault_spec(values: Values) -> FaultSpec:
        """Return the injected fault the parameters ask for."""
        return FaultSpec(values['fault'], float(values['fault_at']))

    def validate_extra(self, values: Values) -> Optional[str]:
        """Known preset and fault, wires fixed (sample_rate is fixed while active: rig_node)."""
        try:
            self.preset_name(values)
        except ValueError as exc:
            return str(exc)
        problem = self.fault_spec(values).validate()
        if problem:
            return problem
        current = getattr(self, 'params', None)      # None while being declared
        if current is not None:
            fixed = wire_set.refuse_change(current.values, values)
            if fixed:
                return fixed
        if (self._lockstep and self._shared is not None
                and values['sample_rate'] != self.params.values['sample_rate']):
            return ('sample_rate is one for every wire of a lockstep clock: set it at '
                    'start (-p sample_rate:=...)')
        return None

    def apply_extra(self, values: Values) -> None:
        """Restart the timeout timer with a new lockstep_timeout."""
        if self._shared is not None:
            self._shared.retime()
        if self._timeout_timer is not None:
            self.destroy_timer(self._timeout_timer)
            self._timeout_timer = self.create_timer(
                float(values['lockstep_timeout']), self._on_lockstep_timeout,
                clock=self.steady_clock)

    def make_backend(self, values: Values) -> SimulatedRig:
        """Build a fresh wire from the preset, the plant.* overrides and the seed."""
        return SimulatedRig(self.wire_params(), seed=int(values['seed']),
                            name=self.preset_name(values), fault=self.fault_spec(values),
                            physics=values['physics'])

    # --- time -------------------------------------------------------------------------
    def _period_ns(self) -> int:
        return int(round(1e9 / self.params.values['sample_rate']))

    def control_time(self) -> float:
        """Return simulated time in lockstep, monotonic wall time otherwise [s]."""
        if self._lockstep:
            return (self._sim_ns or 0) * 1e-9
        return time.monotonic()

    def start_sampling(self) -> None:
        """Wall time: the common timer.  Lockstep: wait for the peers, then sample 0."""
        if not self._lockstep:
            super().start_sampling()
            return
        if self._shared is not None:
            self._shared.join(self)
            return
        self._handshake = self.create_timer(HANDSHAKE_POLL, self._try_start,
                                            clock=self.steady_clock)

    def stop_sampling(self) -> None:
        """Stop whichever schedule runs."""
        super().stop_sampling()
        if self._shared is not None:
            self._shared.leave(self)
        for timer in (self._handshake, self._timeout_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._handshake = self._timeout_timer = None
        self._waiting = False

    def lockstep_waiting(self, message: str) -> None:
        """Show why simulated time has not started yet."""
        self.show_status(message)

    def _try_start(self) -> None:
        problem = wire_set.clock_conflict(self, [self.get_fully_qualified_name()])
        if problem:
            raise ConfigurationError(problem)
        if not self.peers_connected():
            self.lockstep_waiting(wire_set.NO_PEERS)
            return
        self.destroy_timer(self._handshake)
        self._handshake = None
        self._timeout_timer = self.create_timer(
            float(self.params.values['lockstep_timeout']), self._on_lockstep_timeout,
            clock=self.steady_clock)
        self._sim_ns = 0 if self._sim_ns is None else self._sim_ns + self._period_ns()
        self.begin_run(self._sim_ns)
        self._publish_sample()

    def begin_run(self, sim_ns: int) -> None:
        """Start (or resume) simulated time at ``sim_ns`` for this wire."""
        self._run_start = (time.monotonic(), sim_ns)
        self.get_logger().info('lockstep: peers found, simulated time starts')

    def publish_clock(self, sim_ns: int) -> None:
        """Publish ``/clock`` at ``sim_ns``."""
        self._clock_pub.publish(ClockMsg(clock=TimeMsg(sec=sim_ns // 1_000_000_000,
                                                       nanosec=sim_ns % 1_000_000_000)))

    def sample_at(self, sim_ns: int) -> None:
        """Take the lockstep sample of simulated time ``sim_ns``."""
        self._sim_ns = sim_ns
        stamp = TimeMsg(sec=sim_ns // 1_000_000_000, nanosec=sim_ns % 1_000_000_000)
        if self._own_clock:
            self.get_clock().set_ros_time_override(Time(nanoseconds=sim_ns))
        self._lockstep_samples += 1
        self.sample_once(self.control_time(), stamp)

    def count_lockstep_timeout(self) -> None:
        """Count a sample the clock advanced past without this wire's command."""
        self._lockstep_timeouts += 1

    def _publish_sample(self) -> None:
        self.publish_clock(self._sim_ns)
        self.sample_at(self._sim_ns)
        if self.active:
            self._waiting = True
            self._timeout_timer.reset()

    def _advance(self) -> None:
        self._waiting = False
        self._sim_ns += self._period_ns()
        self._publish_sample()

    def after_command(self) -> None:
        """Lockstep: the command for the last sample arrived, so advance one sample."""
        if self._lockstep and self._shared is not None:
            self._shared.answered(self)
        elif self._lockstep and self._waiting:
            self._advance()

    def _on_lockstep_timeout(self) -> None:
        if self._waiting:
            self._lockstep_timeouts += 1
            self._advance()

    def extra_diagnostics(self) -> Dict[str, object]:
        """Lockstep progress: simulated time, timeouts, speed against wall time."""
        if not self._lockstep:
            return {}
        values: Dict[str, object] = {
            'lockstep_samples': self._lockstep_samples,
            'lockstep_timeouts': self._lockstep_timeouts,
            'sim_time_s': f'{(self._sim_ns or 0) * 1e-9:.3f}',
        }
        if self._run_start is not None:
            wall = time.monotonic() - self._run_start[0]
            sim = ((self._sim_ns or 0) - self._run_start[1]) * 1e-9
            if wall > 0:
                values['realtime_factor'] = f'{sim / wall:.2f}'
        return values


def sim_plant_nodes():
    """Return the process's node, or one node per wire of ``wires``."""
    return wire_set.make_nodes(SimPlantNode)


main = main_for(sim_plant_nodes, executor=PER_SAMPLE_EXECUTOR)
