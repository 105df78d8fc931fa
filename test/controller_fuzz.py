"""
The controller under fuzzing: hypothesis strategies over the whole float range, and the core.

One source for the pure-core property tests (test_property_core.py,
test_core_numeric_safety.py), the running node's (test_property_nodes.py)
and the attack script (test_security_controller.py draws from the same
value lists with its own random generator).  ``CoreController`` is the node
without ROS: parameter sets validated as a whole by ``validate_parameters``,
as the parameter services do, and samples through the ``InputSupervisor``.

Values mix the extremes that broke the controller in issue 10 (subnormals,
+-0.0, 1e+-300, 1e308, NaN, inf) with plausible ones near each default,
scaled by decades, so that accepted sets, and combinations of them, are
drawn as often as refused ones.
"""
import math
from typing import Dict, List, Optional

from hypothesis import strategies as st

from sma_control.core.controller_kinds import KINDS
from sma_control.core.model import INPUTS
from sma_control.core.parameters import (config_from_parameters, DEFAULTS, NODE_DEFAULTS,
                                         supervisor_config_from_parameters,
                                         validate_parameters)
from sma_control.core.supervisor import COMMAND, InputSupervisor

#: the controller's declared parameter names (test_property_nodes checks them against SPECS)
NAMES = tuple(sorted(set(DEFAULTS) | set(NODE_DEFAULTS)))
#: the float values that overflow, underflow or propagate
EXTREMES = (0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, -1e-300, 1e-30,
            1e300, -1e300, 1e308, -1e308, 1.7976931348623157e308, math.inf, -math.inf,
            math.nan)
#: factors applied to a default (decades both ways, and a sign change)
SCALES = (1e-300, 1e-30, 1e-7, 1e-3, 0.1, 0.5, 0.9, 1.0, 1.1, 2.0, 10.0, 1e3, 1e7, 1e30,
          1e300, -1.0)
#: strings the string parameters may receive
TEXTS = {'model.input': INPUTS + ('voltage', '', 'current ', 'CURRENT', 'current_squared\x00'),
         'model.kind': KINDS + ('TVP', '', 'linear', 'hysteresis ')}

any_float = st.one_of(st.floats(), st.sampled_from(EXTREMES))
#: a reference or force sample: the whole range, and plausible tensions
inputs = st.one_of(any_float, st.floats(-20.0, 20.0), st.floats(0.0, 15.0))
#: runs of (force, reference) samples, each repeated 1-3 times (two equal
#: samples in a row are what turns an overflow into inf - inf = NaN)
sample_runs = st.lists(st.tuples(inputs, inputs, st.integers(1, 3)), min_size=1,
                       max_size=5).map(lambda runs: [(f, r) for f, r, n in runs for _ in range(n)])


def near(default: float):
    """Return values around ``default``: scaled by decades, perturbed, or extreme."""
    base = default if default != 0.0 else 1.0
    return st.one_of(any_float,
                     st.sampled_from(SCALES).map(lambda s: base * s),
                     st.floats(-2.0, 2.0).map(lambda d: base * (1.0 + d)))


def _array(default: List[float]):
    element = st.one_of(*(near(v) for v in default)) if default else any_float
    same_length = st.tuples(*(near(v) for v in default)).map(list)
    return st.one_of(same_length, st.lists(element, min_size=0, max_size=4))


def value_of(name: str):
    """Return the strategy of values of the right type for parameter ``name``."""
    default = {**DEFAULTS, **NODE_DEFAULTS}[name]
    if name in TEXTS:
        return st.sampled_from(TEXTS[name])
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, list):
        return _array(default)
    return near(default)


def parameter_sets(names=NAMES, max_size: int = 4):
    """Return one to ``max_size`` parameters at once: ``{name: value}``."""
    return st.lists(st.sampled_from(names), min_size=1, max_size=max_size, unique=True).flatmap(
        lambda chosen: st.fixed_dictionaries({n: value_of(n) for n in chosen}))


def set_sequences(max_sets: int = 4) -> st.SearchStrategy:
    """Return sequences of parameter sets applied one after another."""
    return st.lists(parameter_sets(), min_size=1, max_size=max_sets)


def plausible_sets() -> st.SearchStrategy:
    """Return whole parameter sets inside every physical bound (most pass validation)."""
    def log_uniform(lo: float, hi: float):
        return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)

    @st.composite
    def build(draw) -> Dict[str, object]:
        lo = draw(st.floats(-1000.0, 999.0))
        hi = draw(st.floats(lo + 1e-3, 1000.0))
        i_lo = draw(st.floats(0.0, 0.3))
        order = draw(st.integers(0, 3))
        sign = st.sampled_from([1.0, -1.0])
        return {
            'model.b1': draw(log_uniform(1e-30, 1e30)),
            'model.a1': [draw(sign) * draw(log_uniform(1e-6, 1e6)) for _ in range(order + 1)],
            'model.force_offset': draw(st.floats(-1000.0, 1000.0)),
            'model.force_scale': draw(log_uniform(1e-6, 1e4)),
            'model.current_offset': draw(st.floats(-10.0, 10.0)),
            'model.current_scale': draw(log_uniform(1e-6, 100.0)),
            'model.input': draw(st.sampled_from(INPUTS)),
            'poles': [draw(st.floats(1e-3, 0.999)), draw(st.floats(1e-3, 0.999))],
            'current_limits': [i_lo, draw(st.floats(i_lo + 1e-3, 0.4))],
            'reference_limits': [lo, hi],
            'force_timeout': 0.5,
            'error_deadband': draw(st.sampled_from([0.0, 0.05, 1.0])),
            'feedforward': draw(st.booleans()),
            'max_current': 0.4,
        }
    return build()


class CoreController:
    """The controller node's rules without ROS: whole-set validation, then the supervisor."""

    def __init__(self, values: Dict[str, object]) -> None:
        values = {**DEFAULTS, **NODE_DEFAULTS, **values}
        assert validate_parameters(values) is None
        self.values = values
        self.supervisor = InputSupervisor(config_from_parameters(values),
                                          supervisor_config_from_parameters(values))
        self.stamp = 0.0

    @property
    def law(self):
        """Return the control law in use."""
        return self.supervisor.law

    def set(self, changes: Dict[str, object]) -> Optional[str]:
        """Return the refusal's reason, or None once the whole set is applied."""
        candidate = dict(self.values, **changes)
        reason = validate_parameters(candidate)
        if reason is None:
            self.values = candidate
            self.supervisor.configure(config_from_parameters(candidate),
                                      supervisor_config_from_parameters(candidate))
        return reason

    def sample(self, force: float, reference: float) -> Optional[float]:
        """Send a reference then a force sample; return the command [A] (None: no command)."""
        self.supervisor.reference(reference)
        self.stamp += 0.05
        row = self.supervisor.force_sample(force, self.stamp)
        return None if row is None else row[COMMAND]

    def check_command(self, command: Optional[float]) -> None:
        """Assert a command is a number inside current_limits, or exactly 0 A (a fault)."""
        if command is None:
            return
        lo, hi = self.values['current_limits']
        assert math.isfinite(command), command
        assert command == 0.0 or lo <= command <= hi, (command, lo, hi)

    def check_state(self) -> None:
        """Assert every number the law carries to the next sample is finite."""
        law = self.law
        # the stored model input itself: with current_squared a NaN u still
        # maps to a finite current, so the command alone would hide it
        state = (law._pi.u, law.command, law.last_error, law.last_reference, law._ff_prev)
        assert all(v is None or math.isfinite(v) for v in state), state
