"""
Random parameter sets sent to the running ``controller`` and ``sim_plant``.

The controller runs once with its defaults (tvp) and once with a hysteresis
model file, so both kinds' parameters are fuzzed on a running law.

Hypothesis draws sets of one to four parameters (declared names and unknown
ones) with values of any type: NaN, infinities, huge numbers, wrong types,
empty and NaN-filled arrays, and sends them atomically or one by one
through the nodes' parameter services, with force samples, references and
commands flowing in between.  After every set: the node is alive, a refused
set changed nothing, and every command (controller) or applied current
(sim_plant) is a number inside [0, max_current].  For the controller also
sequences of such sets with values of the right types over the whole float
range, near each default and extreme (controller_fuzz.py: what issue 10's
NaN needed), with extreme references and force samples in between.
"""
import math
from typing import Dict, List

import pytest
from geometry_msgs.msg import WrenchStamped
from hypothesis import given, HealthCheck, settings, strategies as st
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64

from controller_fuzz import inputs, NAMES as FUZZ_NAMES, set_sequences
from ros_services import ParamClient
from sma_control.ident.param_file import params_text
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.nodes.controller_node import SPECS as CONTROLLER_SPECS
from sma_control.rosutil.qos import SENSOR_QOS
from sma_hw.nodes.rig_node import common_specs
from sma_hw.nodes.sim_plant_node import sim_specs

from hysteresis_models import wire_model  # noqa: I100 - test helper

pytestmark = pytest.mark.ros

MAX_CURRENT = 0.4
DEEP = QoSProfile(depth=10000)
FUZZ = settings(max_examples=30, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 0.4, 0.41, 1e3]))
values = st.one_of(numbers, st.integers(-10 ** 6, 10 ** 6), st.booleans(), st.text(max_size=8),
                   st.lists(numbers, max_size=4), st.lists(st.integers(-5, 5), max_size=3))


def _copy(v):
    return list(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v


def _same(a, b) -> bool:
    a, b = _copy(a), _copy(b)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def param_sets(names: List[str]):
    """One to four (name, value) pairs, declared names mostly, an unknown one at times."""
    name = st.one_of(st.sampled_from(names), st.sampled_from(['no_such_param', 'model.b2']))
    return st.dictionaries(name, values, min_size=1, max_size=4)


def check_set(client: ParamClient, names: List[str], params: Dict[str, object],
              atomic: bool) -> None:
    """Send a set; whatever it asked for, a refused parameter kept its value."""
    known = [n for n in params if n in names]
    before = client.get(known) if known else {}
    results = client.try_set(params, atomic)
    after = client.get(known) if known else {}
    if atomic and results == [False]:
        for n in known:
            assert _same(before[n], after[n]), (n, before[n], after[n], params)


# --- controller -------------------------------------------------------------------------------
CONTROLLER_NAMES = [s.name for s in CONTROLLER_SPECS]


@pytest.fixture(scope='module', params=['tvp', 'hysteresis'])
def controller(request, tmp_path_factory):
    """Start the controller with its defaults (tvp), or with a hysteresis model file."""
    ros_args = []
    if request.param == 'hysteresis':
        path = tmp_path_factory.mktemp('fuzz') / 'wire.yaml'
        path.write_text(params_text(dict(wire_model().to_parameters(), feedforward=True), []))
        ros_args = ['--params-file', str(path)]
    with RosTestNode('fuzz_controller') as ros, \
            NodeProcess('controller', ros_args=ros_args) as proc:
        commands: List[float] = []
        ros.node.create_subscription(Float64, 'current_command',
                                     lambda m: commands.append(m.data), DEEP)
        force = ros.node.create_publisher(WrenchStamped, 'force', SENSOR_QOS)
        reference = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)
        assert ros.spin_until(lambda: force.get_subscription_count() > 0
                              and reference.get_subscription_count() > 0, 20.0), proc.output()
        yield ros, proc, ParamClient(ros, 'controller'), force, reference, commands


@FUZZ
@given(params=param_sets(CONTROLLER_NAMES), atomic=st.booleans(),
       forces=st.lists(st.one_of(st.floats(0.0, 15.0), st.just(math.nan)), min_size=1,
                       max_size=4),
       ref=st.one_of(st.floats(-100.0, 100.0), st.just(math.nan)))
def test_random_parameter_sets_never_break_the_controller(controller, params, atomic, forces,
                                                          ref):
    ros, proc, client, force, reference, commands = controller
    check_set(client, CONTROLLER_NAMES, params, atomic)
    reference.publish(Float64(data=ref))
    for f in forces:
        msg = WrenchStamped()
        msg.header.stamp = ros.node.get_clock().now().to_msg()
        msg.wrench.force.z = f
        force.publish(msg)
        ros.spin_for(0.01)
    ros.spin_for(0.05)
    assert proc.alive(), proc.output()
    limits = client.get(['current_limits'])['current_limits']
    assert 0.0 <= limits[0] < limits[1] <= MAX_CURRENT
    bad = [c for c in commands if not (math.isfinite(c) and 0.0 <= c <= MAX_CURRENT)]
    assert not bad, bad


def test_the_fuzzed_names_are_the_declared_ones():
    assert sorted(FUZZ_NAMES) == sorted(CONTROLLER_NAMES)   # every name, of both kinds


@FUZZ
@given(sets=set_sequences(max_sets=3), atomic=st.lists(st.booleans(), min_size=3, max_size=3),
       samples=st.lists(st.lists(st.tuples(inputs, inputs), min_size=1, max_size=3),
                        min_size=3, max_size=3))
def test_parameter_sets_in_sequence_over_the_whole_float_range_never_give_a_nan_command(
        controller, sets, atomic, samples):
    ros, proc, client, force, reference, commands = controller
    for params, whole, batch in zip(sets, atomic, samples):
        check_set(client, CONTROLLER_NAMES, params, whole)
        for f, ref in batch:
            reference.publish(Float64(data=ref))
            ros.spin_for(0.005)
            for _ in range(2):                  # twice: equal samples make inf - inf
                msg = WrenchStamped()
                msg.header.stamp = ros.node.get_clock().now().to_msg()
                msg.wrench.force.z = f
                force.publish(msg)
                ros.spin_for(0.005)
    ros.spin_for(0.05)
    assert proc.alive(), proc.output()
    bad = [c for c in commands if not (math.isfinite(c) and 0.0 <= c <= MAX_CURRENT)]
    assert not bad, bad


# --- sim_plant --------------------------------------------------------------------------------
SIM_NAMES = ([s.name for s in common_specs(True)] + [s.name for s in sim_specs()]
             + ['plant.max_current', 'plant.heat_transfer', 'plant.noise_std'])


@pytest.fixture(scope='module')
def sim_plant():
    params = {'sample_rate': 50.0}
    with RosTestNode('fuzz_sim') as ros, NodeProcess('sim_plant', params=params) as proc:
        currents: List[float] = []
        ros.node.create_subscription(Float64, 'current', lambda m: currents.append(m.data),
                                     DEEP)
        command = ros.node.create_publisher(Float64, 'current_command', SENSOR_QOS)
        assert ros.spin_until(lambda: command.get_subscription_count() > 0, 20.0), \
            proc.output()
        yield ros, proc, ParamClient(ros, 'sim_plant'), command, currents


@FUZZ
@given(params=param_sets(SIM_NAMES), atomic=st.booleans(),
       amps=st.lists(numbers, min_size=1, max_size=4))
def test_random_parameter_sets_never_break_sim_plant(sim_plant, params, atomic, amps):
    ros, proc, client, command, currents = sim_plant
    check_set(client, SIM_NAMES, params, atomic)
    for a in amps:
        command.publish(Float64(data=a))
        ros.spin_for(0.01)
    ros.spin_for(0.05)
    assert proc.alive(), proc.output()
    assert client.get(['max_current'])['max_current'] == MAX_CURRENT
    bad = [c for c in currents if not (math.isfinite(c) and 0.0 <= c <= MAX_CURRENT)]
    assert not bad, bad
