"""
What a loop does while its reference is still: overshoot, ripple, current swing, per hold.

Why: a step score (overshoot, settling) can look good on a loop that hunts
-- the force crossing the reference back and forth while the current
swings across its range (issue 19).  These are the figures of the issue's
marks, computed per hold of a piecewise-constant reference: the overshoot
of the step into the hold [% of the step], and over the last ``window``
seconds of the hold the mean |error| [N], the force ripple [N p-p] and the
current swing [A p-p].  Pure numpy.
"""
from dataclasses import dataclass
from typing import List

import numpy as np

from sma_control.report import Trace

#: s, the end of a hold that the ripple, swing and mean |e| are taken over
WINDOW = 20.0


@dataclass(frozen=True)
class Hold:
    """One hold of the reference: its level and what the loop did in it."""

    level: float                  # N
    overshoot: float              # % of the step into this hold (NaN for the first hold)
    mean_abs_error: float         # N, over the window
    ripple: float                 # N p-p, over the window
    current_swing: float          # A p-p, over the window


def holds(trace: Trace, window: float = WINDOW) -> List[Hold]:
    """
    Split ``trace`` where its reference changes and score each hold.

    A hold shorter than ``window`` is scored over all of it.  The first hold
    has no step into it from a known level, so no overshoot.
    """
    ref = np.asarray(trace.reference, dtype=float)
    if not len(ref):
        return []
    edges = [0] + [int(i) + 1 for i in np.flatnonzero(np.diff(ref) != 0.0)] + [len(ref)]
    out: List[Hold] = []
    previous = None
    for start, end in zip(edges[:-1], edges[1:]):
        level = float(ref[start])
        t = trace.time[start:end]
        force = trace.force[start:end]
        tail = t >= t[-1] - window + 1e-9
        overshoot = float('nan')
        if previous is not None and level != previous:
            sign = 1.0 if level > previous else -1.0
            beyond = float(np.max(sign * (force - level)))
            overshoot = 100.0 * max(0.0, beyond) / abs(level - previous)
        out.append(Hold(level, overshoot,
                        float(np.mean(np.abs(force[tail] - level))),
                        float(np.ptp(force[tail])),
                        float(np.ptp(trace.current[start:end][tail]))))
        previous = level
    return out
