"""
Record -> identify -> control, on the simulated wire, with the installed executables.

excite runs against sim_plant in lockstep on simulated time, identify fits
the bag and writes the controller's parameter file, and controller loads that
file as it is (``--params-file``) against a fresh sim_plant: the loop must be
stable and track a step.
"""
import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64

from sma_control.rosutil.node_process import NodeProcess, RosTestNode, executable_path
from sma_control.rosutil.qos import DIAGNOSTICS_QOS, SENSOR_QOS

pytestmark = [pytest.mark.ros, pytest.mark.slow]
SIM = {'lockstep': True, 'use_sim_time': True, 'seed': 3}
STEP = 7.0   # N


@pytest.fixture(scope='module')
def model_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp('e2e')
    bag, out = folder / 'excite_bag', folder / 'model.yaml'
    with NodeProcess('sim_plant', params=SIM) as plant:
        with NodeProcess('excite', params={'output': str(bag), 'use_sim_time': True,
                                           'samples': 2000}) as ex:
            code = ex.proc.wait(120)
            assert code == 0, ex.output() + plant.output()
    res = subprocess.run([executable_path('identify'), '--ros-args', '-p', f'bag:={bag}',
                          '-p', f'output:={out}', '-p', f'report:={folder / "report"}'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert 'TVP: a1(chi)' in res.stdout
    return out


def test_controller_with_identified_model_tracks_a_step(model_file):
    forces, stamps = [], []
    with NodeProcess('controller', params={'use_sim_time': True},
                     ros_args=['--params-file', str(model_file)]) as ctrl, \
            RosTestNode('e2e_probe') as ros:
        ref = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)

        def on_force(msg):
            forces.append(msg.wrench.force.z)
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            ref.publish(Float64(data=STEP))

        ros.node.create_subscription(WrenchStamped, 'force', on_force, SENSOR_QOS)
        # The lockstep plant runs 40 s in a few wall seconds once started: the
        # controller must hold the reference before (else 0 A throughout).
        held = []
        ros.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: held.extend(
            kv.value for s in m.status if s.name == 'controller' for kv in s.values
            if kv.key == 'reference [N]'), DIAGNOSTICS_QOS)

        def reference_held() -> bool:
            ref.publish(Float64(data=STEP))
            return f'{STEP:g}' in held
        assert ros.spin_until(reference_held, 30.0), ctrl.output()
        with NodeProcess('sim_plant', params=SIM) as plant:
            ok = ros.spin_until(lambda: stamps and stamps[-1] > 40.0, 120.0)
            assert ok, plant.output() + ctrl.output()
    t = np.array(stamps)
    f = np.array(forces)
    late = f[t > 30.0]
    assert abs(np.mean(late) - STEP) < 0.3, (np.mean(late), ctrl.output())
    assert np.ptp(late) < 1.0           # settled, not oscillating
    assert np.max(f) < STEP + 2.0       # no large overshoot
