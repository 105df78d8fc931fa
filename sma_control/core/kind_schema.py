"""
What a controller kind is, written once: its parameter rows, config, law and state fields.

Each kind's own module declares one :class:`KindSchema` (``controller.TVP``,
``hysteresis_control.HYSTERESIS``); ``controller_kinds.REGISTRY`` lists
them, and everything else is derived from it: the ``controller`` node's
``ParamSpec`` rows and ``--help`` (``parameters.controller_rows``), the
generated docs tables (``tools/gen_param_docs.py``), ``tune``'s defaults,
the names a law file holds (``parameters.law_entries``) and the one
``parameters.parse``.  Adding an option to a kind is a field of its config
dataclass, a row here built from that field (:func:`option_rows`, which
takes the default from the dataclass), and its check in the kind's
``validate``: one file.

The law a kind brings satisfies :class:`ControlLaw`; a law with a model
memory (one that must follow samples answered without it, and runs at the
sample time it was identified at) also satisfies :class:`ModelMemory`.
"""
from dataclasses import dataclass, fields, MISSING
from typing import (Any, Callable, Dict, Mapping, Optional, Protocol, runtime_checkable,
                    Sequence, Tuple)

from sma_control.core.gains import PAPER_POLES


@dataclass(frozen=True)
class ParamRow:
    """
    One controller parameter: name, default (its type is the parameter's), unit, range, meaning.

    ``value_range`` is what ``ros2 param describe`` shows and rcl enforces;
    ``constraints`` is the rule in words (the kind's ``validate`` checks it,
    with the message of docs/errors.md).  ``required``: the default is a
    placeholder (a file of the kind must set it).  ``tune_span``: the span
    [lo, hi] ``tune`` searches a gain over (log-spaced, inside ``value_range``;
    None: tune does not search it).
    """

    name: str
    default: Any
    meaning: str
    unit: str = ''
    value_range: Optional[Tuple[float, float]] = None
    constraints: str = ''
    element_type: Optional[type] = None     # for an empty array default
    required: bool = False
    tune_span: Optional[Tuple[float, float]] = None

    @property
    def type_name(self) -> str:
        """Return the type as the docs tables say it: double, double[], string, bool."""
        if isinstance(self.default, (list, tuple)):
            elem = self.element_type or type(self.default[0])
            return _TYPE_NAMES[elem] + '[]'
        return _TYPE_NAMES[type(self.default)]


_TYPE_NAMES = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}


def option_rows(config: type, table: Mapping[str, Mapping[str, Any]]) -> Tuple[ParamRow, ...]:
    """
    Return a row per entry of ``table`` (config field -> ParamRow fields but the default).

    The default is the field of dataclass ``config`` (a tuple default
    becomes a list, as a parameter holds it), so it is written once, in the
    dataclass.  The parameter is named as the field, or ``model.<field>``
    with ``model=True`` in the entry (an option read from a ``model.*`` name).
    """
    defaults = {f.name: f.default for f in fields(config) if f.default is not MISSING}
    rows = []
    for name, spec in table.items():
        spec = dict(spec)
        default = defaults[name]
        if isinstance(default, tuple):
            default = list(default)
        param = f'model.{name}' if spec.pop('model', False) else name
        rows.append(ParamRow(param, default, **spec))
    return tuple(rows)


#: the law parameters every kind has (each kind says what ``feedforward`` means to it)
COMMON_ROWS: Tuple[ParamRow, ...] = (
    ParamRow('poles', list(PAPER_POLES),
             'closed-loop pole locations [lambda1, lambda2] in the z-plane',
             constraints='each in (0, 1)', element_type=float),
    ParamRow('current_limits', [0.0, 0.4], '[min, max] of current_command',
             constraints='0 <= min < max <= max_current', element_type=float, unit='A'),
    ParamRow('error_deadband', 0.0,
             'while |reference - force| is below this, the integral increment is skipped '
             "(0 = the paper's law)", value_range=(0.0, 100.0), unit='N'),
)


class ControlLaw(Protocol):
    """
    What the supervisor, the node and the engine need of every law (``KindSchema.law``).

    ``step`` once per force sample; ``reset``, ``resume`` (bumpless switch
    of kind) and ``reconfigure`` (bumpless change within a kind) keep the
    command continuous.
    """

    @property
    def config(self) -> Any:
        """Return the configuration in force."""

    @property
    def command(self) -> float:
        """Return the last command [A]."""

    @property
    def last_error(self) -> Optional[float]:
        """Return the last error [N], None after a reset."""

    @property
    def last_reference(self) -> Optional[float]:
        """Return the last reference [N], None after a reset."""

    def step(self, force: float, reference: float) -> Any:
        """Answer one force sample [N] with a ControlStep."""

    def reset(self, command: float = 0.0) -> None:
        """Restart from ``command`` [A], forgetting the error."""

    def resume(self, command: float, last_error: Optional[float],
               last_reference: Optional[float]) -> None:
        """Continue from another law's state."""

    def reconfigure(self, config: Any) -> None:
        """Switch to ``config`` keeping the state (ValueError: invalid, nothing changed)."""


@runtime_checkable
class SampleTimed(Protocol):
    """A law that holds only at one force sample period (the supervisor checks the stamps)."""

    @property
    def sample_time(self) -> float:
        """Return the sampling time [s] the law was made for."""


@runtime_checkable
class ModelMemory(Protocol):
    """
    The extra members of a law that runs a model with memory alongside the wire.

    ``sample_time``: the rate [s] its model was identified at (the
    supervisor checks the force period against it); ``idle``: follow samples
    answered without the law; ``model_status``: the memory, for diagnostics.
    """

    @property
    def sample_time(self) -> float:
        """Return the model's sampling time [s]."""

    def idle(self, samples: int = 1, current: float = 0.0) -> None:
        """Advance the memory over samples answered with ``current`` [A]."""

    def model_status(self) -> Dict[str, str]:
        """Return the memory's state for diagnostics (values as text)."""


@dataclass(frozen=True)
class KindSchema:
    """
    One ``model.kind``: its rows, its config dataclass, its law and its checks.

    ``model_rows``: the model's entries (``model.kind`` first), read by
    ``model.from_parameters``; ``feedforward``: the row of that common
    option with this kind's meaning; ``option_rows``: the law's own options
    (fields of ``config`` of the same names).  ``state_fields``: the
    ``~/state`` fields only this kind fills (the others leave them NaN).
    The checks over the operating range take (configuration,
    reference_limits [N]).
    """

    name: str
    model: Optional[type]                        # a WireModel class; None: no model
    config: type                                 # the law's configuration (dataclass)
    law: type                                    # a ControlLaw class
    validate: Callable[[Any], Optional[str]]     # why a configuration is unusable, or None
    range_check: Callable[[Any, Sequence[float]], Optional[str]]   # why it could overflow
    kp_warning: Callable[[Any, Sequence[float]], Optional[str]]    # kp <= 0 somewhere
    gain_range: Callable[[Any, Sequence[float]], str]              # the gains, for the log
    model_rows: Tuple[ParamRow, ...]
    feedforward: ParamRow
    option_rows: Tuple[ParamRow, ...] = ()
    state_fields: Tuple[str, ...] = ()
    #: ``feedforward`` as ``identify`` writes a file of this kind
    file_feedforward: bool = False

    @property
    def controller(self) -> type:
        """Return the law class (the registry's older name for it)."""
        return self.law

    @property
    def options(self) -> Tuple[str, ...]:
        """Return the names of the law's own options."""
        return tuple(r.name for r in self.option_rows)

    @property
    def required(self) -> Tuple[str, ...]:
        """Return the model entries without a usable default."""
        return tuple(r.name for r in self.model_rows if r.required)

    @property
    def entries(self) -> Tuple[str, ...]:
        """Return the model's parameter names (``model.kind`` first)."""
        return tuple(r.name for r in self.model_rows)

    def common_rows(self) -> Tuple[ParamRow, ...]:
        """Return the common rows this kind's config has (no model: no poles)."""
        names = {f.name for f in fields(self.config)}
        return tuple(r for r in COMMON_ROWS if r.name in names)

    def law_names(self) -> Tuple[str, ...]:
        """Return the names a whole law file of this kind holds: model, poles, options."""
        poles = ('poles',) if 'poles' in {f.name for f in fields(self.config)} else ()
        return self.entries + poles + ('feedforward',) + self.options

    def rows(self) -> Tuple[ParamRow, ...]:
        """Return every row of the kind's law: model, common, feedforward, options."""
        return self.model_rows + self.common_rows() + (self.feedforward,) + self.option_rows
