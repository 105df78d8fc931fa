"""
What the rig's one per-sample sequence (``sma_hw.rig_rules.RigRules``) costs, on one core.

A sample and a command of the engine's ``WirePlant`` on a backend that does
nothing (no physics), against the same steps written out inline (the
supervisor's watchdog, the read, ``check_sample``, the limited command: the
engine's code before the rules had a module of their own).  The difference
is what the shared sequence adds to each engine sample; compare it with the
tens of microseconds of a sample of the simulated wire
(``bench_engine.py``).  Runs alternate; each figure is the best of
``--repeats``, in CPU time (``time.process_time``).

    python bench/bench_rig_rules.py [--repeats 31] [--samples 20000]
"""
import argparse
import time
from typing import Callable, List

import benchlib  # noqa: I100 - the machine line

from sma_hw.backends import ForceSample
from sma_hw.safety import SafetyConfig, SafetySupervisor
from sma_loop.engine import WirePlant


class NullRig:
    """A backend that reads a constant force and applies what it is given."""

    reading = ForceSample(5.0, False, 5.0)

    def sample(self, t: float) -> ForceSample:
        """Return the constant reading."""
        return self.reading

    def apply(self, current: float, t: float) -> float:
        """Apply ``current`` as given."""
        return current


def through_rules(samples: int) -> float:
    """Return CPU s of ``samples`` samples and commands of a WirePlant on the null rig."""
    plant = WirePlant('paper_rig', 0)
    plant.start()
    plant.rules.backend = NullRig()
    sample, apply = plant.sample, plant.apply
    start = time.process_time()
    for k in range(samples):
        t = k * 0.05
        sample(t)
        apply(0.2, t)
    return time.process_time() - start


def inline(samples: int) -> float:
    """Return CPU s of the same steps written inline around one SafetySupervisor."""
    rig = NullRig()
    supervisor = SafetySupervisor(SafetyConfig())
    supervisor.disarm_watchdog()
    current = rig.apply(0.0, 0.0)
    start = time.process_time()
    for k in range(samples):
        t = k * 0.05
        if supervisor.watchdog_expired(t):
            current = rig.apply(0.0, t)
        reading = rig.sample(t)
        if supervisor.check_sample(reading.force, reading.saturated, current, t):
            current = rig.apply(0.0, t)
        current = rig.apply(supervisor.command(0.2, t).current, t)
    return time.process_time() - start


def main() -> None:
    """Print the per-sample cost of both, and the difference."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=31, help='runs of each')
    parser.add_argument('--samples', type=int, default=20000, help='samples per run')
    args = parser.parse_args()
    benchlib.print_machine()
    runs: List[Callable[[int], float]] = [through_rules, inline]
    best = {f.__name__: float('inf') for f in runs}
    for r in range(args.repeats):
        for f in (runs if r % 2 else runs[::-1]):
            best[f.__name__] = min(best[f.__name__], f(args.samples) / args.samples)
    rules, plain = best['through_rules'] * 1e6, best['inline'] * 1e6
    print(f'per sample and command, best of {args.repeats} x {args.samples} (CPU us): '
          f'RigRules via WirePlant {rules:.2f}, inline {plain:.2f}, '
          f'difference {rules - plain:+.2f} us')


if __name__ == '__main__':
    main()
