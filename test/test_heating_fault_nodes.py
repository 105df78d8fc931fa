"""
Injected rig faults end in 0 A and ERROR: sim_plant, controller and reference over DDS.

Each test runs the installed executables in lockstep on simulated time (as
test_closed_loop.py does), with ``sim_plant -p fault:=... -p fault_at:=...``
and the shipped gain-scheduled model, and checks the promise of
docs/safety.md#heating-without-effect: the rig latches ERROR and applies 0 A
``heating_timeout`` (20 s) after the later of the fault and the first sample
taken at ``heating_fraction`` x ``max_current`` (0.36 A), within one sample;
a dead load cell, which reads the bottom of this ADC's range, latches the
saturation fault at once.  The controller reports the same condition as WARN.
"""
from dataclasses import dataclass, field
import os
from typing import Dict, List, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger
import yaml

from ros_services import call_once, change_state
from sma_control.core.parameters import read_controller_file
from sma_control.nodes.controller_node import STATE_FIELDS
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS
from sma_loop.demo import model_file

pytestmark = pytest.mark.ros

TIMEOUT = 20.0        # s, heating_timeout (the default of both nodes)
THRESHOLD = 0.36      # A, heating_fraction 0.9 x max_current 0.4 A
PERIOD = 0.05         # s, one sample at 20 Hz
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                        reliability=SENSOR_QOS.reliability, durability=SENSOR_QOS.durability)
FIELD = {name: i for i, name in enumerate(STATE_FIELDS)}


@dataclass
class Run:
    """What the test saw: the controller's rows, the rig's currents, both nodes' status."""

    state: List[List[float]] = field(default_factory=list)
    currents: List[float] = field(default_factory=list)
    rig: List[Tuple[int, str, Dict[str, str]]] = field(default_factory=list)
    controller: List[Tuple[int, str, Dict[str, str]]] = field(default_factory=list)

    @property
    def sim_time(self) -> float:
        """Return the stamp of the last row the controller answered [s]."""
        return self.state[-1][FIELD['stamp']] if self.state else -1.0

    def rig_error(self):
        """Return the rig's first ERROR status, or None."""
        return next((s for s in self.rig if s[0] == 2), None)

    def first_high_command(self, after: float) -> float:
        """Return the stamp of the first row at or after ``after`` commanding >= the threshold."""
        return next(row[FIELD['stamp']] for row in self.state
                    if row[FIELD['stamp']] >= after - 1e-9
                    and row[FIELD['command']] >= THRESHOLD - 1e-9)


def run_fault(tmp_path, fault: str, fault_at: float, reference: dict, reset: bool = False) -> Run:
    """Run the loop with ``fault`` from ``fault_at``; stop 2 s of simulated time after the trip."""
    ns = f'/heating_{os.getpid()}_{fault}'
    remaps = ['-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock',
              '-r', f'/diagnostics:={ns}/diagnostics']
    params_file = str(tmp_path / 'controller.yaml')
    with open(params_file, 'w') as f:
        yaml.safe_dump({'/**/controller': {'ros__parameters': read_controller_file(
            model_file('tvp', 'paper_rig', {'tvp_file': ''}))}}, f)
    run = Run()

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            row = (ord(status.level), status.message, {kv.key: kv.value for kv in status.values})
            if status.name.endswith('sim_plant'):
                run.rig.append(row)
            elif status.name.endswith('controller'):
                run.controller.append(row)

    sim_time = {'use_sim_time': True}
    with RosTestNode() as ros:
        node = ros.node
        node.create_subscription(Float64MultiArray, f'{ns}/controller/state',
                                 lambda m: run.state.append(list(m.data)), RECORD_QOS)
        node.create_subscription(Float64, f'{ns}/current',
                                 lambda m: run.currents.append(m.data), RECORD_QOS)
        node.create_subscription(DiagnosticArray, f'{ns}/diagnostics', on_diag, 100)
        with NodeProcess('controller', params=sim_time,
                         ros_args=['--params-file', params_file] + remaps) as controller, \
                NodeProcess('reference', ros_args=remaps,
                            params=dict(sim_time, **reference)) as ref, \
                NodeProcess('sim_plant', ros_args=remaps, params=dict(
                    sim_time, preset='paper_rig', seed=0, lockstep=True, autostart=False,
                    fault=fault, fault_at=fault_at)) as plant:
            def logs() -> str:
                return '\n'.join(p.output()[-2000:] for p in (controller, ref, plant))

            topics = ('controller/state', 'current_command', 'current', 'force', 'reference')
            assert ros.spin_until(lambda: all(node.count_publishers(f'{ns}/{t}') > 0
                                              for t in topics), 30.0), logs()
            ros.spin_for(0.2)
            for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
                assert change_state(ros, f'{ns}/sim_plant', transition, timeout=30.0), logs()

            def tripped_and_ran_on() -> bool:
                error = run.rig_error()
                return (error is not None
                        and run.sim_time >= float(error[2]['fault_time_s']) + 2.0)
            assert ros.spin_until(tripped_and_ran_on, 180.0), \
                f'no trip by {run.sim_time:.2f} s simulated\n{logs()}'
            if reset:
                answer = call_once(ros, Trigger, f'{ns}/sim_plant/reset_fault', Trigger.Request())
                assert answer.success, answer.message
                run.currents.clear()
                assert ros.spin_until(lambda: any(c >= THRESHOLD for c in run.currents), 30.0), \
                    'the rig applied no current after ~/reset_fault'
            assert controller.alive() and ref.alive() and plant.alive(), logs()
    return run


def check_trip(run: Run, text: str) -> float:
    """Check the rig's ERROR status and its 0 A; return the simulated time of the trip [s]."""
    level, message, values = run.rig_error()
    assert message.startswith(text) and message.endswith('; 0 A until ~/reset_fault'), message
    assert len(message) <= 128
    tripped = float(values['fault_time_s'])
    after = [s for s in run.rig if s[0] == 2]
    assert all(s[2]['current_A'] == '0.0000' for s in after), after[-1]
    return tripped


def check_timing(tripped: float, high: float) -> None:
    """
    Check that the trip came heating_timeout after the first sample at the threshold (+ 1).

    The lower bound is the rig's own clock: its message says 20.0 s (checked by
    the caller).  ``high`` is the first row this test *received* commanding the
    threshold; a row lost by a busy test process can only make it later, so the
    upper bound holds whatever was lost, and the cross-check below allows a lost
    first row or two.
    """
    assert tripped - high <= TIMEOUT + 2 * PERIOD + 1e-6, (tripped, high)
    assert tripped - high >= TIMEOUT - 3 * PERIOD, (tripped, high)


def test_slack_wire_trips_heating_timeout_after_the_current_saturates_and_resets(tmp_path):
    fault_at = 10.0
    run = run_fault(tmp_path, 'slack_wire', fault_at,
                    dict(waveform='constant', offset=8.0), reset=True)
    tripped = check_trip(run, 'heating without effect: 0.40 A for 20.0 s')
    high = run.first_high_command(fault_at)
    assert high - fault_at <= 0.2                  # the controller saturates at once
    print(f'\nslack_wire: fault at {fault_at:g} s, 0.36 A commanded at {high:.2f} s, '
          f'tripped at {tripped:.2f} s ({tripped - fault_at:.2f} s after the fault)')
    check_timing(tripped, high)
    # the rows after the trip: the controller keeps asking, the rig applies nothing
    assert any(s[0] == 1 and s[1].startswith('heating without effect: 0.40 A for 20.0 s')
               for s in run.controller), run.controller[-3:]


def test_stuck_load_cell_at_rest_trips_when_heating_then_shows_no_rise(tmp_path):
    fault_at = 2.0       # the wire rests (reference 2 N, below its preload: 0 A)
    run = run_fault(tmp_path, 'stuck_load_cell', fault_at,
                    dict(waveform='step', offset=2.0, amplitude=6.0, period=5.0))
    tripped = check_trip(run, 'heating without effect: 0.40 A for 20.0 s')
    high = run.first_high_command(fault_at)
    print(f'\nstuck_load_cell: fault at {fault_at:g} s, 0.36 A commanded at {high:.2f} s, '
          f'tripped at {tripped:.2f} s ({tripped - fault_at:.2f} s after the fault)')
    check_timing(tripped, high)
    forces = {row[FIELD['force']] for row in run.state if row[FIELD['stamp']] >= fault_at}
    assert len(forces) == 1, forces                # the reading never moved
    assert any(s[0] == 1 and s[1].startswith('heating without effect') for s in run.controller)


def test_dead_load_cell_latches_the_saturation_fault_at_once(tmp_path):
    fault_at = 10.0
    run = run_fault(tmp_path, 'dead_load_cell', fault_at,
                    dict(waveform='constant', offset=8.0))
    tripped = check_trip(run, 'load-cell ADC saturated (reading 0.000 N)')
    print(f'\ndead_load_cell: fault at {fault_at:g} s, tripped at {tripped:.2f} s '
          f'({tripped - fault_at:.2f} s after the fault)')
    assert 0.0 <= tripped - fault_at <= 5 * PERIOD
