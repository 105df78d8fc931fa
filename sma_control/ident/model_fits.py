"""
The model fits ``identify`` writes: fitted, validated on data they were not fitted on, compared.

A *model fit* is one of ``MODEL_FITS`` (tvp, linear, hysteresis): what
``identify -p model:=...`` fits (``MODEL_CHOICES`` adds ``auto``).  It is not
the controller's ``model.kind`` (``core.controller_kinds``): a ``linear`` fit
is written as a tvp model with one a1 coefficient.

Every fit is judged the same way: the model as it would be written is
simulated from the first sample of the validation data (the measured force
never enters the simulation after that) and scored by R_T^2.  The validation
data are a second recording (``validation_bag``) or, without one, the last
``HELD_OUT`` of the bag: the models are then fitted on the first part,
simulated over the whole bag and scored on the held-out part, and the model
written is fitted again on the whole bag (the hysteresis model keeping the
grid size the held-out check validated).  ``auto`` writes the kind with the
best validation R_T^2.

Starting states: the TVP and linear models start from the first measured
force; the hysteresis model from rest at 0 A (cold), as ``excite`` and the
rig nodes leave a wire before a recording (its thermal state cannot be
measured).
"""
import math
from dataclasses import dataclass, field, replace
from typing import Dict, List, Optional, Sequence, Union

import numpy as np

from sma_control.core.gains import PAPER_POLES
from sma_control.core.model import TvpModel
from sma_control.core.parameters import law_options, validate_model_parameters
from sma_control.core.wire_model import WireModel
from sma_control.ident.data import DataError, check_series
from sma_control.ident.hysteresis_fit import HysteresisFit, HysteresisOptions, fit_hysteresis
from sma_control.ident.pipeline import Identification, InputFit, Options, identify
from sma_control.ident.sriv import rt2

MODEL_FITS = ('tvp', 'linear', 'hysteresis')
MODEL_CHOICES = MODEL_FITS + ('auto',)
#: share of the bag held out for validation when no validation bag is given
HELD_OUT = 0.25
#: fewest samples a validation recording may have
MIN_VALIDATION_SAMPLES = 10

Value = Union[float, str, List[float]]


@dataclass(frozen=True)
class WrittenModel:
    """
    A model ``identify`` may write: the kind it was fitted as, and the core model itself.

    ``kind`` is identify's (``linear`` is a tvp model with one a1
    coefficient); the file holds ``model.to_parameters()``.
    """

    model_fit: str
    model: WireModel

    @property
    def parameters(self) -> Dict[str, Value]:
        """Return the ``model.*`` controller parameters of the model."""
        return self.model.to_parameters()

    def law_parameters(self) -> Dict[str, Value]:
        """Return the ``model.*`` entries and every option of its law (what apply_to pushes)."""
        return {**self.parameters, **law_options(self.model_fit)}

    def file_parameters(self, poles: Sequence[float] = PAPER_POLES) -> Dict[str, Value]:
        """Return the entries of the controller file identify writes: the model, poles, options."""
        return {**self.parameters, 'poles': [float(p) for p in poles],
                **law_options(self.model_fit)}

    def simulate(self, force: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Return the force [N] this model simulates from the first sample (module docstring)."""
        model = self.model
        if isinstance(model, TvpModel):      # its state is its output: the measured force
            return model.simulate(current, model.state_at(float(force[0])))
        return model.simulate(current)       # from rest at 0 A, cold


def tvp_model(fit: InputFit, model_fit: str) -> WrittenModel:
    """Return the TVP model (kind 'tvp') or the first-order linear one ('linear') of a fit."""
    return WrittenModel(model_fit, fit.linear_model if model_fit == 'linear' else fit.tvp)


def hysteresis_model(fit: HysteresisFit) -> WrittenModel:
    """Return the written form of a hysteresis fit."""
    return WrittenModel('hysteresis', fit.model)


@dataclass(frozen=True)
class ValidationData:
    """What the models are scored on: a second recording, or the held-out end of the bag."""

    force: np.ndarray          # N, the samples scored
    current: np.ndarray        # A
    held_out: bool
    bag: Optional[str] = None  # the validation bag, None when held out
    start: int = 0             # held out: index in the bag of the first sample scored

    @property
    def samples(self) -> int:
        """Return the number of samples scored."""
        return len(self.force)


@dataclass
class FitResult:
    """One kind: the model written if chosen, and how well it predicted the validation data."""

    model_fit: str
    model: WrittenModel
    fit_rt2: float                 # simulation R_T^2 of ``model`` on the whole bag
    validation_rt2: float
    validation_force: np.ndarray   # the validated model's simulation of the scored samples
    refused: Optional[str] = None  # why the controller would refuse this model, or None


@dataclass
class Comparison:
    """Everything identify prints and writes."""

    results: Dict[str, FitResult]
    chosen: str
    validation: ValidationData
    ident: Optional[Identification]          # TVP and linear details (whole bag)
    hysteresis: Optional[HysteresisFit]      # hysteresis details (whole bag)
    notes: List[str] = field(default_factory=list)

    @property
    def written(self) -> FitResult:
        """Return the result of the kind written."""
        return self.results[self.chosen]


def held_out_split(samples: int) -> int:
    """Return the index of the first held-out sample."""
    return samples - int(math.ceil(HELD_OUT * samples))


def rt2_rank(value: float) -> float:
    """Rank an R_T^2 for choosing: an undefined one (a diverging simulation) below all others."""
    return value if math.isfinite(value) else -math.inf


def compare(force: np.ndarray, current: np.ndarray, period: float, requested: str,
            options: Options = Options(), hysteresis: HysteresisOptions = HysteresisOptions(),
            validation_bag: Optional[Sequence] = None) -> Comparison:
    """
    Fit the requested kind (or all, ``auto``), validate each, and choose the one to write.

    ``validation_bag``: (force, current, path) of a second recording, or None
    to hold out the end of this one.  Raises DataError on unusable data.
    """
    if requested not in MODEL_CHOICES:
        raise DataError(f'model must be one of {list(MODEL_CHOICES)}, got {requested!r}')
    model_fits = MODEL_FITS if requested == 'auto' else (requested,)
    force = np.asarray(force, float)
    current = np.asarray(current, float)
    check_series(force, current, options.min_samples())
    notes: List[str] = []
    if validation_bag is not None:
        v_force, v_current, v_path = validation_bag
        validation = ValidationData(np.asarray(v_force, float), np.asarray(v_current, float),
                                    held_out=False, bag=str(v_path))
        try:
            check_series(validation.force, validation.current, MIN_VALIDATION_SAMPLES)
        except DataError as exc:
            raise DataError(f'validation_bag {v_path}: {exc}') from None
        whole = _fit(force, current, period, model_fits, options, hysteresis, None)
        validated = whole
    else:
        split = held_out_split(len(force))
        validation = ValidationData(force[split:], current[split:], held_out=True,
                                    start=split)
        light = replace(options, structure_min=(1, 1, 1), structure_max=(1, 1, 1))
        try:
            validated = _fit(force[:split], current[:split], period, model_fits, light, hysteresis,
                             None)
        except DataError as exc:
            raise DataError(f'the first {split} samples (the rest held out for validation) '
                            f'cannot be fitted: {exc}; give a validation_bag or more data') \
                from None
        whole = _fit(force, current, period, model_fits, options, hysteresis, validated)
    results = {}
    for model_fit in model_fits:
        checked = validated.models[model_fit]
        if validation.held_out:
            sim = checked.simulate(force, current)[validation.start:]
        else:
            sim = checked.simulate(validation.force, validation.current)
        written = whole.models[model_fit]
        simulated = (whole.hysteresis.simulated if model_fit == 'hysteresis'
                     else written.simulate(force, current))
        results[model_fit] = FitResult(
            model_fit, written, fit_rt2=_finite_rt2(force, simulated),
            validation_rt2=_finite_rt2(validation.force, sim),
            validation_force=sim, refused=controller_refusal(written))
    chosen = _choose(requested, model_fits, results)
    if whole.ident is not None and validated.ident is not None and \
            whole.ident.chosen != validated.ident.chosen and chosen in ('tvp', 'linear'):
        notes.append(f'input: the whole bag chose u = {whole.ident.chosen}, the validated fit '
                     f'u = {validated.ident.chosen}')
    return Comparison(results=results, chosen=chosen, validation=validation, ident=whole.ident,
                      hysteresis=whole.hysteresis, notes=notes)


def controller_refusal(written: WrittenModel) -> Optional[str]:
    """
    Return why the controller would refuse ``written`` (with identify's file options), or None.

    The model and its law only (any poles in (0, 1) give the same answer: the
    sign of kI is b1's); the node's own limits are the user's to set.
    """
    return validate_model_parameters(written.law_parameters())


def _choose(requested: str, model_fits: Sequence[str], results: Dict[str, FitResult]) -> str:
    """Return the kind to write: the one asked for, or (auto) the best the controller accepts."""
    if requested != 'auto':
        refused = results[requested].refused
        if refused:
            raise DataError(f'the identified {requested} model cannot run the controller: '
                            f'{refused}; nothing written (model:=auto writes the best kind the '
                            f'controller accepts)')
        return requested
    usable = [k for k in model_fits if not results[k].refused]
    if not usable:
        raise DataError('no identified model can run the controller: ' + '; '.join(
            f'{k}: {results[k].refused}' for k in model_fits) + '; nothing written')
    return max(usable, key=lambda k: rt2_rank(results[k].validation_rt2))


def _finite_rt2(measured: np.ndarray, simulated: np.ndarray) -> float:
    if len(measured) < 2 or not np.all(np.isfinite(simulated)):
        return math.nan      # a diverging simulation has no R_T^2
    return rt2(measured, simulated)


@dataclass
class _Fits:
    models: Dict[str, WrittenModel]
    ident: Optional[Identification]
    hysteresis: Optional[HysteresisFit]


def _fit(force: np.ndarray, current: np.ndarray, period: float, model_fits: Sequence[str],
         options: Options, hoptions: HysteresisOptions, start: Optional[_Fits]) -> _Fits:
    models: Dict[str, WrittenModel] = {}
    ident = hyst = None
    if 'tvp' in model_fits or 'linear' in model_fits:
        ident = identify(force, current, period, options)
        for model_fit in ('tvp', 'linear'):
            if model_fit in model_fits:
                models[model_fit] = tvp_model(ident.fit, model_fit)
    if 'hysteresis' in model_fits:
        prior = start.hysteresis.model if start is not None and start.hysteresis else None
        hyst = fit_hysteresis(force, current, period, hoptions, start=prior)
        models['hysteresis'] = hysteresis_model(hyst)
    return _Fits(models, ident, hyst)
