"""
The candidates of one ``tune`` run: which kinds, which grids, the start file's own point.

``kinds`` (tune's parameter) chooses among the start file's own kind (its
poles, ``sweep.candidates``) and the fixed-gain ``pi`` kind (a kp x ki
grid over the pi schema's ``tune_span``, ``sweep.pi_candidates``); empty
is both.  Shared by ``plant:=model``/preset sweeps (``tune_cli``) and
``plant:=live`` (``tune_live_cli``).  Pure python.
"""
from typing import Any, Dict, List, Mapping

from sma_control.core.parameters import DEFAULTS
from sma_control.core.pi_control import KIND as PI_KIND
from sma_loop.engine import SAMPLE_RATE
from sma_loop.sweep import Candidate, candidates, pi_candidates, pi_sample_time

Values = Mapping[str, Any]


class KindsError(ValueError):
    """``kinds`` names a kind tune cannot make a candidate of, for this file."""


def file_kind(values: Dict[str, Any]) -> str:
    """Return the start file's ``model.kind``."""
    return values.get('model.kind', DEFAULTS['model.kind'])


def candidate_kinds(v: Values, values: Dict[str, Any]) -> List[str]:
    """
    Return the kinds tune's candidates are of: ``kinds``, or the file's kind and pi.

    A kind other than the file's and pi cannot be a candidate: tune varies a
    law, it does not identify a model (KindsError says so).
    """
    own = file_kind(values)
    kinds = list(dict.fromkeys(v['kinds'])) or list(dict.fromkeys([own, PI_KIND]))
    other = [k for k in kinds if k not in (own, PI_KIND)]
    if other:
        raise KindsError(f'kinds: {other} cannot be candidates for a {own} file (tune varies '
                         f"the file's own law and a pi law's gains, it makes no model): use "
                         f'kinds:=[{own}], [{PI_KIND}] or both')
    return kinds


def make_candidates(v: Values, values: Dict[str, Any], start: Candidate) -> List[Candidate]:
    """Return every candidate of the run: the file kind's poles grid, the pi gain grid."""
    kinds = candidate_kinds(v, values)
    deadbands = v['deadbands'] or [start.error_deadband]
    todo: List[Candidate] = []
    if file_kind(values) in kinds and file_kind(values) != PI_KIND:
        todo += candidates(int(v['poles_grid']), deadbands,
                           [False, True] if v['try_feedforward'] else [start.feedforward])
    if PI_KIND in kinds:
        todo += pi_candidates(int(v['gains_grid']), deadbands)
    return todo


def kind_of_candidate(candidate: Candidate, values: Mapping[str, Any]) -> str:
    """Return the kind ``candidate`` runs: pi, or the start file's own."""
    return PI_KIND if candidate.is_pi else file_kind(values)


def chosen_parameters(candidate: Candidate, values: Dict[str, Any],
                      period: float = 1.0 / SAMPLE_RATE) -> Dict[str, Any]:
    """Return what the chosen candidate sets: a pi one also its period (``pi_sample_time``)."""
    params = candidate.parameters()
    if candidate.is_pi:
        params['model.sample_time'] = pi_sample_time(values, period)
    return params


def start_candidate(values: Mapping[str, Any]) -> Candidate:
    """Return the start file's (or the controller's) own values as a candidate."""
    merged = dict(DEFAULTS, **values)
    if merged['model.kind'] == PI_KIND:
        return Candidate((), float(merged['error_deadband']), False, PI_KIND,
                         (float(merged['kp']), float(merged['ki'])))
    return Candidate(tuple(float(p) for p in merged['poles']),
                     float(merged['error_deadband']), bool(merged['feedforward']))
