"""
Put force and current on one sample grid, following the project's timing convention.

The grid is the force samples' acquisition stamps t[k].  u[k] is the current
in effect between t[k] and t[k+1]: the last current logged before t[k+1]
(logged at or after t[k] when the command answered sample k; if none came in
that interval the previous value holds).  Then y[k+1] depends on u[k], the
paper's delta = 1.  Gaps, duplicated or backwards stamps and an irregular
period make that grid meaningless, so they are refused with the numbers.
"""
from dataclasses import dataclass, field
from typing import List

import numpy as np

#: allowed deviation of a sample period from the median period, as a fraction
DEFAULT_TOLERANCE = 0.2


class AlignmentError(ValueError):
    """The samples cannot be put on a uniform grid; the message says why."""


@dataclass(frozen=True)
class Aligned:
    """Force and current on the force samples' grid."""

    t: np.ndarray            # s, from the first kept force sample
    force: np.ndarray        # N
    current: np.ndarray      # A, in effect from t[k] to t[k+1]
    period: float            # s (median of the stamp differences)
    start_ns: int            # stamp of the first kept sample
    jitter: float            # largest |dt - period| / period
    held: int                # intervals with no new current message (previous value held)
    dropped: int             # leading force samples before the first current message
    notes: List[str] = field(default_factory=list)


def check_stamps(stamps_ns: np.ndarray, tolerance: float = DEFAULT_TOLERANCE) -> float:
    """Return the median period [s]; raise AlignmentError on bad timing."""
    stamps_ns = np.asarray(stamps_ns, np.int64)
    if len(stamps_ns) < 2:
        raise AlignmentError(f'only {len(stamps_ns)} force sample(s): no sampling period')
    d = np.diff(stamps_ns)
    dup = np.flatnonzero(d == 0)
    if len(dup):
        raise AlignmentError(f'{len(dup)} duplicated force stamps (first at sample '
                             f'{int(dup[0]) + 1}, t = {stamps_ns[dup[0]] * 1e-9:.9f} s)')
    back = np.flatnonzero(d < 0)
    if len(back):
        k = int(back[0])
        raise AlignmentError(
            f'force stamps go backwards {len(back)} times (first at sample {k + 1}: '
            f'{stamps_ns[k] * 1e-9:.9f} s -> {stamps_ns[k + 1] * 1e-9:.9f} s)')
    period_ns = float(np.median(d))
    dev = np.abs(d - period_ns) / period_ns
    gaps = np.flatnonzero(d > (1.0 + max(tolerance, 0.5)) * period_ns)
    if len(gaps):
        k = int(gaps[np.argmax(d[gaps])])
        missing = int(round(d[k] / period_ns)) - 1
        raise AlignmentError(
            f'{len(gaps)} gaps in the force samples (largest {d[k] * 1e-9:.6g} s, about '
            f'{missing} samples missing, after t = {(stamps_ns[k] - stamps_ns[0]) * 1e-9:.6g} s '
            f'from the start)')
    if np.any(dev > tolerance):
        raise AlignmentError(
            f'irregular sampling: periods from {d.min() * 1e-9:.6g} s to {d.max() * 1e-9:.6g} s '
            f'around {period_ns * 1e-9:.6g} s (tolerance {tolerance:.0%})')
    return period_ns * 1e-9


def align(stamps_ns: np.ndarray, force: np.ndarray, current_log_ns: np.ndarray,
          current: np.ndarray, tolerance: float = DEFAULT_TOLERANCE) -> Aligned:
    """
    Return the aligned series (see the module doc); raise AlignmentError if impossible.

    ``stamps_ns``: force stamps [ns]; ``force`` [N]; ``current_log_ns``: log
    times of the current messages [ns]; ``current`` [A]; ``tolerance``: the
    allowed deviation of a sample period from the median, as a fraction.
    """
    stamps_ns = np.asarray(stamps_ns, np.int64)
    force = np.asarray(force, float)
    period = check_stamps(stamps_ns, tolerance)
    if len(current_log_ns) == 0:
        raise AlignmentError('no current messages to align')
    order = np.argsort(np.asarray(current_log_ns, np.int64), kind='stable')
    c_t = np.asarray(current_log_ns, np.int64)[order]
    c_v = np.asarray(current, float)[order]
    if c_t[0] >= stamps_ns[-1] or c_t[-1] < stamps_ns[0]:
        raise AlignmentError(
            f'current log times [{c_t[0] * 1e-9:.3f}, {c_t[-1] * 1e-9:.3f}] s do not overlap '
            f'the force stamps [{stamps_ns[0] * 1e-9:.3f}, {stamps_ns[-1] * 1e-9:.3f}] s: '
            f'recorded on different clocks? (record with use_sim_time:=true against sim_plant)')
    period_ns = int(round(period * 1e9))
    ends = np.append(stamps_ns[1:], stamps_ns[-1] + period_ns)
    last = np.searchsorted(c_t, ends, side='left') - 1      # last message before t[k+1]
    first_in = np.searchsorted(c_t, stamps_ns, side='left')  # first message at/after t[k]
    keep = last >= 0
    dropped = int(np.argmax(keep)) if keep.any() else len(keep)
    notes = []
    if dropped:
        notes.append(f'{dropped} leading force samples before the first current message dropped')
    k0 = dropped
    held_kept = int(np.sum((last < first_in)[k0:]))
    if held_kept:
        notes.append(f'{held_kept} sample intervals had no new current message '
                     f'(previous value held)')
    dev = np.abs(np.diff(stamps_ns) - period_ns) / period_ns
    return Aligned(t=(stamps_ns[k0:] - stamps_ns[k0]) * 1e-9, force=force[k0:],
                   current=c_v[last[k0:]], period=period, start_ns=int(stamps_ns[k0]),
                   jitter=float(dev.max()) if len(dev) else 0.0, held=held_kept,
                   dropped=dropped, notes=notes)
