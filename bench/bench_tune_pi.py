"""
``tune``'s candidate set on the shipped files: pi candidates and the current-swing constraint.

For each shipped file on its own preset and on its own model (``plant:=model``),
the in-process sweep ``tune`` runs by default (``poles_grid`` 10, the file's
poles; ``gains_grid`` 5, the pi kind's kp x ki grid over its ``tune_span``;
``max_current_swing`` 0.1 A; no other constraint), on the paper's steps:
how many candidates ran, how many meet the swing constraint (of each kind),
and the best of each kind.  ``--wide`` also sweeps a wider kp x ki grid
(kp 0.003-1 A/N, ki 0.001-3 A/(N s)) on each preset: the measurement the
pi kind's ``tune_span`` was chosen from.  Pure python (no ROS).

    python bench/bench_tune_pi.py [--wide] [--workers 2]
"""
import argparse
from typing import List

from sma_control.core.parameters import read_controller_file
from sma_loop.demo import model_file
from sma_loop.sweep import (Candidate, candidates, pi_candidates, rank, sweep, SweepSetup,
                            trajectory_named)
from sma_loop.tune_candidates import start_candidate

#: (preset, model file kind): the shipped files of the demo
FILES = (('paper_rig', 'tvp'), ('paper_rig', 'hysteresis'), ('flexinol_ht', 'hysteresis'))
SWING = 0.1     # A, tune's default max_current_swing


def best(outcomes, pi: bool) -> str:
    """Return the best candidate of one kind that meets the constraint, as text."""
    ranked = [o for o in rank(outcomes) if o.candidate.is_pi == pi and o.feasible]
    if not ranked:
        return 'none feasible'
    o = ranked[0]
    return (f'{o.candidate.setting()}: IAE {o.score.iae:.1f} N s, overshoot '
            f'{o.score.overshoot:.1f} %')


def main() -> None:
    """Sweep each shipped file as tune does by default; print the counts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--wide', action='store_true')
    parser.add_argument('--workers', type=int, default=0)
    args = parser.parse_args()
    steps = trajectory_named('steps')
    print('| file | plant | runs | feasible (swing <= 0.1 A) | poles feasible | pi feasible '
          '| start swing-feasible | best poles | best pi |')
    print('|---|---|---|---|---|---|---|---|---|')
    for preset, kind in FILES:
        path = model_file(kind, preset, {})
        values = read_controller_file(path)
        start = start_candidate(values)
        todo = (candidates(10, [start.error_deadband], [start.feedforward])
                + pi_candidates(5, [start.error_deadband]))
        for plant in (preset, 'model'):
            setup = SweepSetup(values, plant, steps, max_current_swing=SWING)
            outcomes = sweep(setup, todo + [start] if start not in todo else todo,
                             args.workers).outcomes
            ran = [o for o in outcomes if o.ran and o.candidate in todo]
            poles = [o for o in ran if not o.candidate.is_pi]
            pis = [o for o in ran if o.candidate.is_pi]
            own = next(o for o in outcomes if o.candidate == start)
            name = path.rsplit('/', 1)[-1]
            print(f'| {name} | {plant} | {len(ran)} | {sum(o.feasible for o in ran)} '
                  f'| {sum(o.feasible for o in poles)}/{len(poles)} '
                  f'| {sum(o.feasible for o in pis)}/{len(pis)} '
                  f'| {"yes" if own.feasible else "; ".join(own.violations) or own.failure} '
                  f'| {best(outcomes, False)} | {best(outcomes, True)} |')
    if args.wide:
        wide(steps, args.workers)


def wide(steps, workers: int) -> None:
    """Print every candidate of the wide kp x ki grid on each preset."""
    kps = [0.003, 0.01, 0.03, 0.1, 0.3, 1.0]
    kis = [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0]
    for preset, kind in (('paper_rig', 'tvp'), ('flexinol_ht', 'hysteresis')):
        values = read_controller_file(model_file(kind, preset, {}))
        setup = SweepSetup(values, preset, steps, max_current_swing=SWING)
        todo: List[Candidate] = [Candidate((), 0.0, False, 'pi', (kp, ki))
                                 for kp in kps for ki in kis]
        print(f'\nwide grid on {preset} ({kind} file\'s limits): kp A/N, ki A/(N s), IAE N s, '
              f'overshoot %, constraints')
        for o in sweep(setup, todo, workers).outcomes:
            kp, ki = o.candidate.gains
            text = (f'IAE {o.score.iae:.1f} overshoot {o.score.overshoot:.1f} '
                    f'{"; ".join(o.violations) or "met"}' if o.ran else o.failure)
            print(f'  kp {kp:g} ki {ki:g}: {text}')


if __name__ == '__main__':
    main()
