"""
Force reference trajectories: the waveforms of the reference node and the paper's set.

Pure numpy, no ROS: a :class:`Waveform` is a value object whose
:meth:`Waveform.value` gives the reference [N] at trajectory time ``t`` [s],
so the node, the demo and the tests share one definition of every shape.
Every waveform is a deterministic function of ``t`` (random steps included:
each level is drawn from its own seeded generator), so a trajectory can be
evaluated at any instant, in any order, and gives the same trace for a seed.
"""
from dataclasses import dataclass, field
import math
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

#: waveform names accepted by :class:`Waveform` (the reference node's ``waveform``)
WAVEFORMS = ('constant', 'step', 'steps', 'random_steps', 'sine', 'triangle', 'square')

#: waveforms whose shape repeats at ``frequency``
PERIODIC = ('sine', 'triangle', 'square')

#: tension range of the paper's rig [N]: 295 gf preload to about 1200 gf at 400 mA
RIG_FORCE_RANGE = (2.9, 11.8)


@dataclass(frozen=True)
class Waveform:
    """
    One reference trajectory.

    ``constant``      offset
    ``step``          offset before ``period`` seconds, offset + amplitude from then on
    ``steps``         levels[i] during [i, i+1)·period, the last level held afterwards
    ``random_steps``  a new level every ``period`` s, uniform in offset ± amplitude
    ``sine``          offset + amplitude·sin(2π·frequency·t)
    ``triangle``      offset + amplitude·tri(frequency·t), rising through offset at t = 0
    ``square``        offset + amplitude for the first half period, offset − amplitude after

    ``duration`` > 0 ends the trajectory: from then on the value at
    ``duration`` is held (0 = endless).
    """

    kind: str = 'constant'
    offset: float = 4.0            # N
    amplitude: float = 0.0         # N
    frequency: float = 0.05        # Hz (sine, triangle, square)
    period: float = 10.0           # s (step time of step; hold time of steps, random_steps)
    seed: int = 0                  # random_steps
    duration: float = 0.0          # s, 0 = endless
    levels: Tuple[float, ...] = field(default=())   # N (steps)

    def value(self, t: float) -> float:
        """Return the reference [N] at trajectory time ``t`` [s] (t < 0 counts as 0)."""
        t = max(float(t), 0.0)
        if self.duration > 0.0:
            t = min(t, self.duration)
        if self.kind == 'constant':
            return self.offset
        if self.kind == 'step':
            return self.offset + (self.amplitude if t >= self.period else 0.0)
        if self.kind == 'steps':
            index = min(int(t // self.period), len(self.levels) - 1)
            return float(self.levels[index])
        if self.kind == 'random_steps':
            return self.offset + self.amplitude * _uniform_pm1(self.seed, int(t // self.period))
        phase = (t * self.frequency) % 1.0
        if self.kind == 'sine':
            return self.offset + self.amplitude * math.sin(2.0 * math.pi * phase)
        if self.kind == 'triangle':
            return self.offset + self.amplitude * (1.0 - 4.0 * abs((phase + 0.25) % 1.0 - 0.5))
        if self.kind == 'square':
            return self.offset + (self.amplitude if phase < 0.5 else -self.amplitude)
        raise ValueError(f'unknown waveform {self.kind!r}; one of {", ".join(WAVEFORMS)}')

    def sample(self, times: Sequence[float]) -> np.ndarray:
        """Return the reference at each of ``times`` (for plots and tests)."""
        return np.array([self.value(t) for t in times], dtype=float)

    def bounds(self) -> Tuple[float, float]:
        """Return the lowest and highest value the trajectory can take [N]."""
        if self.kind == 'constant':
            return (self.offset, self.offset)
        if self.kind == 'steps':
            return (float(min(self.levels)), float(max(self.levels)))
        if self.kind == 'step':
            end = self.offset + self.amplitude
            return (min(self.offset, end), max(self.offset, end))
        half = abs(self.amplitude)
        return (self.offset - half, self.offset + half)


def _uniform_pm1(seed: int, index: int) -> float:
    """
    Return a uniform number in [-1, 1) for step ``index`` of a seeded sequence.

    A generator per (seed, index) makes every level independent of the
    order in which the trajectory is evaluated.
    """
    return float(np.random.default_rng([int(seed), int(index)]).uniform(-1.0, 1.0))


def validate_waveform(w: Waveform) -> Optional[str]:
    """Return why ``w`` is not a usable trajectory, or None if it is."""
    if w.kind not in WAVEFORMS:
        return f'waveform must be one of {", ".join(WAVEFORMS)}, not {w.kind!r}'
    numbers = {'offset': w.offset, 'amplitude': w.amplitude, 'frequency': w.frequency,
               'period': w.period, 'duration': w.duration}
    for name, number in numbers.items():
        if not math.isfinite(number):
            return f'{name} must be a finite number, not {number}'
    if w.kind in PERIODIC and w.frequency <= 0.0:
        return f'frequency must be > 0 Hz for {w.kind}, not {w.frequency}'
    if w.kind in ('step', 'steps', 'random_steps') and w.period <= 0.0:
        return f'period must be > 0 s for {w.kind}, not {w.period}'
    if w.duration < 0.0:
        return f'duration must be >= 0 s (0 = endless), not {w.duration}'
    if w.seed < 0:
        return f'seed must be >= 0, not {w.seed}'
    if w.kind == 'steps':
        if not w.levels:
            return 'waveform steps needs a non-empty levels array [N]'
        if not all(math.isfinite(v) for v in w.levels):
            return f'levels must be finite numbers, not {list(w.levels)}'
    return None


@dataclass(frozen=True)
class Trajectory:
    """
    A named experiment: a waveform, how long to run it and how much to leave out.

    ``warmup`` [s] is the start of the run that tracking metrics skip: the
    wire starts cold at its preload, and pulling it up to the first level is
    not tracking.
    """

    name: str
    waveform: Waveform
    duration: float                # s of simulated time to run
    warmup: float                  # s left out of the tracking metrics
    title: str = ''


def paper_trajectories(quick: bool = False) -> Dict[str, Trajectory]:
    """
    Return the trajectories of the paper's Figs. 6-9, inside the rig's 2.9-11.8 N.

    The paper gives the shapes (steps, a random step sequence, sines at 0.05
    and 0.1 Hz, a triangle) but not their levels; these stay between 4 and
    10 N, clear of the preload (below which an SMA wire cannot pull) and of
    the force at the 0.4 A limit.  ``quick`` shortens every run (fewer steps,
    fewer periods) for a smoke test.
    """
    hold = 10.0 if quick else 15.0
    levels = (5.0, 8.0, 6.0) if quick else (5.0, 8.0, 4.5, 10.0, 6.0, 9.0)
    periods = 1 if quick else 2
    first = 8.0   # s: the wire pulls up from its preload to the first level, then holds it
    warm = 10.0   # s: half a period of the slower sine
    trajectories = (
        Trajectory('steps', Waveform('steps', levels=levels, period=hold),
                   hold * len(levels), first, 'steps across the range (Fig. 6)'),
        Trajectory('random_steps',
                   Waveform('random_steps', offset=7.0, amplitude=3.0, period=hold, seed=3),
                   hold * len(levels), first, 'random step sequence'),
        Trajectory('sine_0.05Hz', Waveform('sine', offset=7.0, amplitude=2.5, frequency=0.05),
                   warm + 20.0 * periods, warm, 'sine 0.05 Hz (Fig. 7)'),
        Trajectory('sine_0.1Hz', Waveform('sine', offset=7.0, amplitude=2.5, frequency=0.1),
                   warm + 10.0 * (periods + 1), warm, 'sine 0.1 Hz (Fig. 8)'),
        Trajectory('triangle', Waveform('triangle', offset=7.0, amplitude=2.5, frequency=0.05),
                   warm + 20.0 * periods, warm, 'triangle 0.05 Hz (Fig. 9)'),
    )
    return {t.name: t for t in trajectories}
