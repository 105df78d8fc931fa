"""
Identification of one bag, start to finish: ``identify_bag(path, options) -> IdentifyResult``.

The one entry point of identification, for the ``identify`` executable and
for scripts alike: read the bag (and the validation bag), put force and
current on the force samples' grid, keep the part asked for (an ``excite
design:=auto`` bag's main sequence without its staircase), fit the kinds,
validate them and choose the one to write (``model_fits.compare``).  It
writes nothing; the result knows the controller parameters it stands for
(``file_parameters``), ``report`` turns it into text, summary and
plots and ``param_file`` into the parameter file with its provenance.
"""
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

from sma_control.ident.align import Aligned, AlignmentError, DEFAULT_TOLERANCE, align
from sma_control.ident.bag_io import BagError, BagSeries, read_bag
from sma_control.ident.data import DataError
from sma_control.ident.excite_record import main_part, read_record, RecordError
from sma_control.ident.hysteresis_fit import HysteresisOptions
from sma_control.ident.model_fits import Comparison, compare, MODEL_CHOICES
from sma_control.ident.pipeline import Options

#: which samples are fitted and validated (``IdentifyOptions.part``)
PARTS = ('auto', 'whole', 'main')


class IdentifyError(DataError):
    """This request cannot be identified from (options, validation bag, part); says why."""


@dataclass(frozen=True)
class IdentifyOptions:
    """What to read from the bags and what to fit; the defaults are ``identify``'s."""

    model: str = 'auto'              # a model fit (model_fits.MODEL_FITS), or 'auto'
    part: str = 'auto'               # PARTS
    validation_bag: str = ''         # '' = hold out the end of the bag
    force_topic: str = 'force'
    current_topic: str = 'current'   # 'current' falls back to 'current_command'
    timing_tolerance: float = DEFAULT_TOLERANCE
    fit: Options = field(default_factory=Options)
    hysteresis: HysteresisOptions = field(default_factory=HysteresisOptions)

    def validate(self) -> Optional[str]:
        """Return why these options are unusable, or None."""
        if self.model not in MODEL_CHOICES:
            return f'model must be one of {list(MODEL_CHOICES)}, got {self.model!r}'
        if self.part not in PARTS:
            return f"part must be one of {', '.join(PARTS)}, got {self.part!r}"
        if not 0.0 < self.timing_tolerance < 0.5:
            return f'timing_tolerance must be in (0, 0.5), got {self.timing_tolerance}'
        return self.fit.validate() or self.hysteresis.validate()

    def current_topics(self) -> List[str]:
        """Return the current topics tried in order."""
        if self.current_topic == 'current':
            return ['current', 'current_command']
        return [self.current_topic]


def validate_request(path: str, options: IdentifyOptions) -> Optional[str]:
    """Return why identifying ``path`` with ``options`` cannot start, or None."""
    if not path:
        return 'no bag given'
    if options.validation_bag and \
            os.path.abspath(options.validation_bag) == os.path.abspath(path):
        return ('validation_bag is the bag itself: a model is validated on a recording it was '
                'not fitted on')
    return options.validate()


@dataclass
class IdentifyResult:
    """A bag identified: what was read, the samples used, the kinds compared, every note."""

    bag: BagSeries
    aligned: Aligned
    comparison: Comparison
    options: IdentifyOptions
    notes: List[str]

    @property
    def samples(self) -> int:
        """Return the number of samples fitted."""
        return len(self.aligned.force)

    @property
    def period(self) -> float:
        """Return the sampling time [s] the models (and the controller) run at."""
        return self.aligned.period

    @property
    def provenance(self) -> Dict[str, Any]:
        """Return where the data came from, for the report and the parameter file."""
        a = self.aligned
        return {'bag': os.path.abspath(self.bag.path), 'storage': self.bag.storage,
                'force_topic': self.bag.force.topic, 'current_topic': self.bag.current.topic,
                'timing': {'jitter': a.jitter, 'held': a.held, 'dropped_leading': a.dropped,
                           'start_ns': a.start_ns}}

    def model_parameters(self) -> Dict[str, Any]:
        """Return the written model's ``model.*`` entries and its law's options (``apply_to``)."""
        return self.comparison.written.model.law_parameters()

    def file_parameters(self, poles: Sequence[float]) -> Dict[str, Any]:
        """Return the parameter file's entries: the model, the poles, its law's options."""
        return self.comparison.written.model.file_parameters(poles)


def identify_bag(path: str, options: IdentifyOptions = IdentifyOptions()) -> IdentifyResult:
    """
    Identify the wire recorded in the bag at ``path``.

    Raises BagError or AlignmentError for the bag itself, IdentifyError for
    the options, the validation bag or the part, DataError when the samples
    cannot be fitted.
    """
    reason = validate_request(path, options)
    if reason:
        raise IdentifyError(reason)
    bag, aligned = read_part(path, options)
    notes = bag.notes + aligned.notes
    second = None
    if options.validation_bag:
        vbag, valigned = read_part(options.validation_bag, options, 'validation_bag')
        if abs(valigned.period - aligned.period) > options.timing_tolerance * aligned.period:
            raise IdentifyError(
                f'validation_bag {vbag.path} is sampled at {1 / valigned.period:.6g} Hz, '
                f'the bag at {1 / aligned.period:.6g} Hz: a model runs at one rate')
        notes += [f'validation bag: {n}' for n in vbag.notes + valigned.notes]
        second = (valigned.force, valigned.current, os.path.abspath(vbag.path))
    comp = compare(aligned.force, aligned.current, aligned.period, options.model, options.fit,
                   options.hysteresis, second)
    if comp.ident is not None:
        notes += comp.ident.notes
    if comp.hysteresis is not None:
        notes += comp.hysteresis.notes
    notes += comp.notes
    return IdentifyResult(bag, aligned, comp, options, notes)


def read_part(path: str, options: IdentifyOptions,
              what: str = 'bag') -> Tuple[BagSeries, Aligned]:
    """Read and align one bag and keep the samples ``options.part`` asks for."""
    try:
        bag = read_bag(path, options.force_topic, options.current_topics())
        aligned = align(bag.force.stamp_ns, bag.force.value, bag.current.log_ns,
                        bag.current.value, options.timing_tolerance)
    except (BagError, AlignmentError) as exc:
        if what == 'bag':
            raise
        raise IdentifyError(f'{what} {path}: {exc}') from None
    if options.part == 'whole':
        return bag, aligned
    try:
        record = read_record(path)
        if record is None or record.staircase_samples == 0:
            if options.part == 'main':
                raise RecordError('it has no excite staircase record (part:=main is for bags '
                                  'of excite -p design:=auto; use part:=whole)')
            return bag, aligned
        return bag, main_part(aligned, record)
    except RecordError as exc:
        raise IdentifyError(f'{what} {path}: {exc}') from None
