#!/usr/bin/env python3
"""
The hunting watch on the demo's runs: how many findings each of the 40 makes.

    python bench/bench_hunting_watch.py          # ~10 s, in process, seed 0

Every preset x trajectory x controller of the demo runs through the
in-process engine (the controller node's own supervisor); a finding is a
stretch of ``~/state`` rows whose ``hunting`` field is above 0.  A quiet
loop makes none; the demo's steps must not look like hunting.
"""
from sma_control.core.parameters import read_controller_file
from sma_control.core.supervisor import STATE_FIELDS
from sma_control.trajectories import paper_trajectories
from sma_loop.engine import LoopController, run_loop, WirePlant
from sma_loop.model_files import CONTROLLERS, model_file, PRESETS

HUNTING = STATE_FIELDS.index('hunting')
DEADBAND = 0.1    # N, the demo's default deadband (its gain_scheduled_deadband)


class StateRows:
    """The engine's bag interface, keeping only the state rows."""

    def __init__(self) -> None:
        self.rows = []

    def sample(self, ns, force, row, current) -> None:
        """Keep one answered sample's row."""
        if row is not None:
            self.rows.append(row)

    def reference(self, ns, value) -> None:
        """Ignore the reference messages."""


def main() -> None:
    """Print one line per run: findings and the largest swing found."""
    total = 0
    for preset in PRESETS:
        for trajectory in paper_trajectories().values():
            for name, (kind, deadband) in CONTROLLERS.items():
                params = read_controller_file(model_file(kind, preset, {}))
                if deadband:
                    params['error_deadband'] = DEADBAND
                rows = StateRows()
                run_loop(LoopController.from_parameters(params), WirePlant(preset, seed=0),
                         trajectory.waveform, trajectory.duration, bag=rows)
                field = [row[HUNTING] for row in rows.rows]
                found = sum(1 for a, b in zip(field, field[1:]) if b > 0.0 and a == 0.0)
                total += found
                print(f'{preset:12s} {trajectory.name:13s} {name:24s} findings {found}  '
                      f'largest swing {max(field):.3f} A')
    print(f'findings in all runs: {total}')


if __name__ == '__main__':
    main()
