"""
Search every {n, m, delta} in a range by SRIV and rank as the paper's Table I.

YIC rewards fit and penalises poorly defined parameters, so an
over-parameterised model with the same R_T^2 ranks lower.  Models whose
estimate failed or is unstable are kept in the table, ranked last and
flagged, so a user sees why they dropped out.
"""
import itertools
import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from sma_control.ident.sriv import SrivResult, Structure, sriv

DEFAULT_MIN = (1, 1, 1)
DEFAULT_MAX = (3, 3, 3)


@dataclass(frozen=True)
class SearchRow:
    """One structure's outcome; ``result`` is None when its estimate failed."""

    structure: Structure
    result: Optional[SrivResult]
    note: str = ''

    @property
    def usable(self) -> bool:
        """Estimated, stable and with a finite YIC."""
        r = self.result
        return r is not None and r.model.is_stable() and math.isfinite(r.yic)

    def sort_key(self) -> Tuple[int, float, float]:
        """Usable first, then YIC ascending (more negative first), then higher R_T^2."""
        if not self.usable:
            return (1, 0.0, 0.0)
        return (0, self.result.yic, -self.result.rt2)


def structures(smin: Sequence[int] = DEFAULT_MIN,
               smax: Sequence[int] = DEFAULT_MAX) -> List[Structure]:
    """Return every structure between ``smin`` and ``smax`` (inclusive, each of n, m, delta)."""
    if len(smin) != 3 or len(smax) != 3:
        raise ValueError('structure_min and structure_max are [n, m, delta] triples')
    if any(lo > hi for lo, hi in zip(smin, smax)):
        raise ValueError(f'structure_min {list(smin)} exceeds structure_max {list(smax)}')
    ranges = [range(lo, hi + 1) for lo, hi in zip(smin, smax)]
    return [Structure(n, m, d) for n, m, d in itertools.product(*ranges)]


def search(y: np.ndarray, u: np.ndarray, smin: Sequence[int] = DEFAULT_MIN,
           smax: Sequence[int] = DEFAULT_MAX) -> List[SearchRow]:
    """Estimate every structure in the range; return the rows ranked best first."""
    rows = []
    for s in structures(smin, smax):
        try:
            res = sriv(y, u, s)
        except np.linalg.LinAlgError as exc:
            rows.append(SearchRow(s, None, f'failed: {exc}'))
            continue
        notes = []
        if not res.converged:
            notes.append(f'not converged in {res.iterations} iterations')
        if not res.model.is_stable():
            notes.append('unstable')
        if not math.isfinite(res.yic):
            notes.append('YIC undefined')
        rows.append(SearchRow(s, res, '; '.join(notes)))
    rows.sort(key=SearchRow.sort_key)
    return rows


def format_table(rows: Sequence[SearchRow], top: Optional[int] = None) -> str:
    """Render the ranked rows in the layout of the paper's Table I, plus the parameters."""
    lines = [f'{"Rank":>4} {"n":>2} {"m":>2} {"d":>2} {"YIC":>9} {"R_T^2":>7}  parameters',
             '-' * 78]
    shown = rows if top is None else rows[:top]
    for rank, row in enumerate(shown, start=1):
        s = row.structure
        if row.result is None:
            lines.append(f'{rank:>4} {s.n:>2} {s.m:>2} {s.delay:>2} {"-":>9} {"-":>7}  {row.note}')
            continue
        r = row.result
        a = ' '.join(f'a{i + 1}={v:.5g}' for i, v in enumerate(r.model.a[1:]))
        b = ' '.join(f'b{i + s.delay}={v:.5g}' for i, v in enumerate(r.model.b))
        note = f'  [{row.note}]' if row.note else ''
        lines.append(f'{rank:>4} {s.n:>2} {s.m:>2} {s.delay:>2} {r.yic:>9.2f} {r.rt2:>7.3f}'
                     f'  {a} {b}{note}')
    return '\n'.join(lines)


def row_summary(rank: int, row: SearchRow) -> dict:
    """Machine-readable form of one ranked row."""
    s = row.structure
    out = {'rank': rank, 'n': s.n, 'm': s.m, 'delay': s.delay, 'note': row.note}
    if row.result is not None:
        r = row.result
        out.update({
            'yic': _finite(r.yic), 'rt2': _finite(r.rt2), 'a': list(r.model.a[1:]),
            'b': list(r.model.b), 'std_errors': [_finite(v) for v in r.std_errors],
            'iterations': r.iterations, 'converged': r.converged,
            'stable': r.model.is_stable()})
    return out


def _finite(v: float) -> Optional[float]:
    v = float(v)
    return v if math.isfinite(v) else None
