"""The installed ``reference`` executable over real DDS, on simulated and on wall time."""
from typing import List

import pytest
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from ros_services import ParamClient
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros


class ReferenceListener:
    """Collects ``reference`` samples and can drive ``/clock``."""

    def __init__(self, ros: RosTestNode) -> None:
        self.ros = ros
        self.values: List[float] = []
        ros.node.create_subscription(Float64, 'reference', self._on_ref, SENSOR_QOS)
        self.clock = ros.node.create_publisher(Clock, '/clock', 10)
        self.params = ParamClient(ros, '/reference')
        self.sim_ns = 1_000_000_000

    def _on_ref(self, msg: Float64) -> None:
        self.values.append(msg.data)

    def advance(self, seconds: float, timeout: float = 10.0) -> bool:
        """Publish the next /clock instant and wait for the reference it triggers."""
        self.sim_ns += int(round(seconds * 1e9))
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(self.sim_ns, 1_000_000_000)
        before = len(self.values)
        self.clock.publish(msg)
        return self.ros.spin_until(lambda: len(self.values) > before, timeout)

    def set(self, **values) -> SetParametersResult:
        """Set parameters atomically through the node's parameter service."""
        return self.params.set(values, atomic=True)[0]


def test_steps_on_simulated_time_follow_the_clock_and_hold_after_duration():
    params = {'use_sim_time': True, 'waveform': 'steps', 'levels': [5.0, 8.0, 6.0],
              'period': 1.0, 'rate': 10.0, 'duration': 2.5}
    with RosTestNode() as ros, NodeProcess('reference', params=params) as proc:
        listener = ReferenceListener(ros)
        # discovery: tick until the first sample gets through (earlier ones may be lost)
        assert ros.spin_until(lambda: listener.clock.get_subscription_count() > 0, 20.0)
        for _ in range(40):
            if listener.advance(0.1, timeout=0.5):
                break
        assert listener.values, proc.output()
        for _ in range(200):
            assert listener.advance(0.1), 'no reference after a /clock tick'
            if len(listener.values) > 40:
                break
        values = listener.values
        assert values[0] == 5.0
        runs = [values[0]]
        for v in values[1:]:
            if v != runs[-1]:
                runs.append(v)
        assert runs == [5.0, 8.0, 6.0], runs   # the levels in order, then held
        assert values.count(5.0) <= 11          # 1 s of sim time at 10 Hz
        assert 9 <= values.count(8.0) <= 11
        # the clock stands still: so does the reference (it runs on sim time)
        count = len(values)
        ros.spin_for(0.5)
        assert len(listener.values) == count
        assert proc.alive()


def test_run_time_change_is_applied_and_a_bad_one_is_refused():
    params = {'waveform': 'constant', 'offset': 5.0, 'rate': 50.0}
    with RosTestNode() as ros, NodeProcess('reference', params=params) as proc:
        listener = ReferenceListener(ros)
        assert ros.spin_until(lambda: len(listener.values) >= 3, 20.0), proc.output()
        assert set(listener.values) == {5.0}

        result = listener.set(waveform='step', offset=6.0, amplitude=3.0, period=0.2)
        assert result.successful
        listener.values.clear()
        assert ros.spin_until(lambda: 9.0 in listener.values, 10.0)
        assert listener.values[0] == 6.0        # the change restarted the trajectory

        refused = listener.set(rate=-1.0)
        assert not refused.successful
        assert 'rate must be in (0, 1000] Hz' in refused.reason
        refused = listener.set(waveform='sine', frequency=0.0)
        assert not refused.successful
        assert 'frequency must be > 0' in refused.reason
        listener.values.clear()
        assert ros.spin_until(lambda: len(listener.values) >= 3, 10.0)
        assert set(listener.values) == {9.0}     # nothing changed


@pytest.mark.parametrize('params,message', [
    ({'waveform': 'ramp'}, "waveform must be one of constant, step, steps"),
    ({'offset': 'seven'}, "Trying to set parameter 'offset' to 'seven' of type 'STRING'"),
    ({'waveform': 'steps', 'levels': [4.0], 'period': 0.0}, 'period must be > 0 s for steps'),
])
def test_bad_start_parameters_stop_with_the_reason(params, message):
    with NodeProcess('reference', params=params) as proc:
        proc.proc.wait(30)
        assert proc.proc.returncode == 2
        out = proc.output()
        assert 'invalid parameters' in out and message in out, out
        assert 'Traceback' not in out
