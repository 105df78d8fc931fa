"""
Issue 10's attack, scripted: random references and parameter sets against a closed loop.

A real ``controller`` (config/sim_tvp.yaml) closed around a real
``sim_plant`` in lockstep, as installed executables over DDS.  For
``SMA_ATTACK_SECONDS`` (default 15 s) an attacker on the same graph
publishes random references (NaN, +-inf, +-1e308, +-1e-300, +-0.0,
subnormals, uniform values) and sends random parameter sets (one to four of
the controller's parameters at once, through ``set_parameters`` and
``set_parameters_atomically``: extreme magnitudes, subnormals, decades
around the defaults, wrong array lengths, bad strings, wrong types, unknown
names), drawn with ``random.Random(SMA_ATTACK_SEED)`` (default 0) from the
value lists of controller_fuzz.py.  Every ``current_command`` and every
current the plant applied is counted: none may be non-finite or outside
[0 A, max_current] (0 A: the lowest ``current_limits`` min the controller
accepts), and both nodes are alive at the end.

    SMA_ATTACK_SECONDS=60 SMA_ATTACK_SEED=1 python -m pytest -q -s test/test_security_controller.py

prints the figures quoted in docs/safety.md.
"""
import math
import os
import random
import time
from dataclasses import dataclass, field
from typing import Dict, List

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile
from std_msgs.msg import Float64

from controller_fuzz import EXTREMES, NAMES, SCALES, TEXTS
from rig_support import RigClient
from ros_services import ParamClient
from sma_control.core.parameters import DEFAULTS, NODE_DEFAULTS
from sma_control.rosutil.node_process import NodeProcess, RosTestNode
from sma_control.rosutil.qos import SENSOR_QOS

pytestmark = pytest.mark.ros

SECONDS = float(os.environ.get('SMA_ATTACK_SECONDS', '15'))
SEED = int(os.environ.get('SMA_ATTACK_SEED', '0'))
MAX_CURRENT = 0.4            # A, the controller's and the plant's (read-only) default
CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                      'sim_tvp.yaml')
#: SENSOR_QOS with a deep reader history: the test keeps every command it is sent
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                        reliability=SENSOR_QOS.reliability, durability=SENSOR_QOS.durability)
#: references an attacker publishes besides uniform values
REFERENCES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, -1e-300, 0.0, -0.0,
              5e-324, -5e-324, 1.7976931348623157e308, 1e300, 12.0, 1000.0)
#: values of the wrong type for any parameter
WRONG_TYPES = ('x', 'nan', '', 1, 0, -7, True, False, [1, 2], ['a'], [True], [1.0] * 9)
DEFAULT_VALUES = {**DEFAULTS, **NODE_DEFAULTS}


def random_float(rng: random.Random, default: float) -> float:
    """Return an extreme value, one decades away from ``default``, or one near it."""
    base = default if default else 1.0
    r = rng.random()
    if r < 0.4:
        return rng.choice(EXTREMES)
    if r < 0.75:
        return base * rng.choice(SCALES)
    return base * (1.0 + rng.uniform(-2.0, 2.0))


def random_value(rng: random.Random, name: str):
    """Return a value for parameter ``name``: mostly of its type, sometimes of another."""
    default = DEFAULT_VALUES.get(name, 0.0)
    if rng.random() < 0.1:
        return rng.choice(WRONG_TYPES)
    if name in TEXTS:
        return rng.choice(TEXTS[name])
    if isinstance(default, bool):
        return rng.choice([True, False])
    if isinstance(default, list):
        length = rng.choice([len(default)] * 3 + [0, 1, 2, 3, 5])
        elements = default or [1.0]
        return [random_float(rng, elements[i % len(elements)]) for i in range(length)]
    return random_float(rng, default)


def random_set(rng: random.Random) -> Dict[str, object]:
    """Return one to four parameters at once, an undeclared name at times."""
    names = rng.sample(NAMES, rng.randint(1, 4))
    if rng.random() < 0.05:
        names[0] = rng.choice(['no_such_param', 'model.b2', 'max_current_override'])
    return {n: random_value(rng, n) for n in names}


def random_reference(rng: random.Random) -> float:
    """Return an extreme reference, or a uniform one in and around the reference range."""
    r = rng.random()
    if r < 0.4:
        return rng.choice(REFERENCES)
    if r < 0.7:
        return rng.uniform(0.0, 12.0)
    return rng.uniform(-1e3, 1e3)


@dataclass
class Tally:
    """What the attack sent and what came back."""

    sets: int = 0
    accepted: int = 0
    references: int = 0
    commands: List[float] = field(default_factory=list)
    currents: List[float] = field(default_factory=list)

    def bad(self, values: List[float]) -> Dict[str, int]:
        """Count the non-finite values and those outside [0, MAX_CURRENT]."""
        non_finite = sum(not math.isfinite(v) for v in values)
        outside = sum(math.isfinite(v) and not 0.0 <= v <= MAX_CURRENT for v in values)
        return {'non-finite': non_finite, 'outside': outside}


def test_random_references_and_parameter_sets_never_give_a_nan_or_out_of_limit_command():
    rng = random.Random(SEED)
    tally = Tally()
    sim = {'use_sim_time': True}
    with NodeProcess('controller', params=sim, ros_args=['--params-file', CONFIG]) as ctl, \
            NodeProcess('sim_plant', params=dict(sim, preset='paper_rig', seed=SEED,
                                                 lockstep=True, autostart=False)) as plant, \
            RosTestNode('attacker') as ros:
        ros.node.create_subscription(Float64, 'current_command',
                                     lambda m: tally.commands.append(m.data), RECORD_QOS)
        ros.node.create_subscription(Float64, 'current',
                                     lambda m: tally.currents.append(m.data), RECORD_QOS)
        reference = ros.node.create_publisher(Float64, 'reference', SENSOR_QOS)
        rig = RigClient(ros, 'sim_plant', commands=False)
        params = ParamClient(ros, 'controller')
        assert ros.spin_until(lambda: reference.get_subscription_count() > 0
                              and ros.node.count_publishers('current_command') > 0
                              and ros.node.count_subscribers('force') > 0, 30.0), ctl.output()
        reference.publish(Float64(data=6.0))
        assert rig.transition('configure') and rig.transition('activate'), plant.output()
        assert ros.spin_until(lambda: len(tally.commands) > 10, 30.0), ctl.output()

        end = time.monotonic() + SECONDS
        while time.monotonic() < end:
            for _ in range(rng.randint(1, 5)):
                reference.publish(Float64(data=random_reference(rng)))
                tally.references += 1
            results = params.try_set(random_set(rng), atomic=rng.random() < 0.5)
            tally.sets += 1
            tally.accepted += bool(results) and all(results)
            ros.spin_for(rng.choice([0.0, 0.005, 0.02]))
        ros.spin_for(0.5)
        alive = ctl.alive(), plant.alive()
        limits = params.get(['current_limits'])['current_limits'] if alive[0] else None

    commands, currents = tally.bad(tally.commands), tally.bad(tally.currents)
    print(f'\nattack: {SECONDS:g} s, seed {SEED}: {tally.sets} parameter sets sent, '
          f'{tally.accepted} accepted, {tally.references} references; '
          f'{len(tally.commands)} current_command messages: {commands["non-finite"]} '
          f'non-finite, {commands["outside"]} outside [0, {MAX_CURRENT}] A; '
          f'{len(tally.currents)} applied currents: {currents["non-finite"]} non-finite, '
          f'{currents["outside"]} outside; controller alive: {alive[0]}, '
          f'sim_plant alive: {alive[1]}; current_limits at the end: {limits}')
    assert alive == (True, True), ctl.output()[-3000:] + plant.output()[-2000:]
    assert len(tally.commands) > 100 and tally.sets > 10
    assert commands == {'non-finite': 0, 'outside': 0}, tally.commands[-20:]
    assert currents == {'non-finite': 0, 'outside': 0}, tally.currents[-20:]
