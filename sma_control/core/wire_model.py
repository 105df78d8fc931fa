"""
What every kind of wire model offers, from ``identify`` to the controller.

One interface (issue 11): a model is a frozen value that says its
``kind``, validates itself with a reason, turns into the flat ``model.*``
controller parameters and back, and runs from a state that the caller owns
(so that a controller can save it, restore it and try moves on a copy).
``sma_control.core.model.TvpModel`` (the paper's TVP and linear models)
and ``sma_control.core.hysteresis.HysteresisModel`` implement it; which
class a ``model.kind`` names is its schema's ``model`` (``controller_kinds.REGISTRY``).
"""
import math
from typing import Any, Dict, Mapping, Optional, Protocol, Sequence

import numpy as np


class ModelError(ValueError):
    """A model cannot be built or used; the message says why."""


def parameter_number(value: Any) -> float:
    """Return a parameter value as a float, NaN for what is no number (bool included)."""
    # bool is an int: refuse it rather than read true as 1.0
    if isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


class WireModel(Protocol):
    """A wire model kind (structural: nothing to inherit)."""

    kind: str

    def validate(self) -> Optional[str]:
        """Return why the model cannot be used, or None."""

    def to_parameters(self) -> Dict[str, Any]:
        """Return the flat ``model.*`` parameters (doubles, double arrays, strings)."""

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'WireModel':
        """Build the model from ``model.*`` parameters; ModelError names what is missing."""

    def initial_state(self, current: float = 0.0) -> Any:
        """Return the state of a wire settled at ``current`` [A]."""

    def force(self, state: Any) -> float:
        """Return the model's force [N] in ``state``."""

    def step(self, state: Any, current: float) -> float:
        """Apply ``current`` [A] for one sample; return the force [N] at the next."""

    def simulate(self, current: Sequence[float], state: Any = None) -> np.ndarray:
        """Return the force [N] at each sample, out[0] from ``state``."""
