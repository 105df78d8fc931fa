"""
``tune -p plant:=live`` around a lockstep ``sim_plant``: the issue-19 targets.

1. ``sim_plant`` (lockstep, the preset) and ``controller`` (the start file),
   each its own process on simulated time, and the installed ``tune`` with
   ``plant:=live`` on them: its wall time, its trials and their wire time.
2. Then, on the same running loop with the chosen parameters applied, the
   check: reference 4 -> 8 -> 5 -> 6.5 N, 60 s each (a trial of
   ``sma_loop.live_trial`` with a 60 s rest at 4 N and 20 s windows):
   each step's overshoot, and over the last 20 s of each level mean |e|,
   force ripple and current swing (p-p), against the targets.

    python bench/bench_tune_live.py --preset flexinol_ht --file config/flexinol_hysteresis.yaml \
        [--tune max_trials:=30 ...]
    python bench/bench_tune_live.py --preset sublayer_ht      # no --file: identify one first

Without ``--file`` the start file is the one identify writes for the preset:
``excite -p design:=auto`` recorded twice in process (``sma_loop.wire_trial``,
seeds 0 and 1), ``model:=auto`` fitted on the first and validated on the
second, with the rig's limits (``wire_trial.trial_parameters``).
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

import benchlib  # noqa: I100,F401 - sets the DDS domain first

import rclpy
from rclpy.context import Context
from rclpy.node import Node

from sma_control.ident.model_fits import compare
from sma_control.ident.param_file import params_text
from sma_control.rosutil.node_process import executable_path, NodeProcess
from sma_hw.plant.families import family_of
from sma_loop.live_trial import TrialShape
from sma_loop.live_wire import LiveController
from sma_loop.tune_live import LiveSettings, LiveTuner, start_candidate
from sma_loop.tune_live_cli import TRIAL_PARAMETERS
from sma_loop.wire_trial import force_span, record, trial_parameters, TrialWire

TARGETS = {'overshoot': 3.0, 'mean_abs_error': 0.1, 'ripple': 0.15, 'swing': 0.1}
CHECK = TrialShape(4.0, (8.0, 5.0, 6.5), rest=60.0, hold=60.0, window=20.0)


def check(ns: str) -> None:
    """Run the 4 -> 8 -> 5 -> 6.5 N check on the controller as it is; print the figures."""
    context = Context()
    rclpy.init(args=[], context=context)
    node = Node('bench_check', context=context)
    live = LiveController(node, f'{ns}/controller')
    try:
        live.find()
        values = live.get(list(TRIAL_PARAMETERS))
        assert live.wait_for_rows(20.0), 'no ~/state rows'
        tuner = LiveTuner(live, LiveSettings(CHECK, force_max=12.0, max_current_swing=0.0),
                          values, log=lambda _line: None)
        started = time.monotonic()
        trial = tuner.run(start_candidate(values), 'check')
        print(f'check with {trial.candidate.label()}: {time.monotonic() - started:.1f} s wall')
        if not trial.ran:
            print(f'  check aborted: {trial.aborted}')
            return
        print('| level N | overshoot % | mean abs e N | ripple N p-p | swing A p-p |')
        print('|---|---|---|---|---|')
        for level in trial.score.levels:
            print(f'| {level.level:g} | {level.overshoot:.1f} | {level.mean_abs_error:.3f} | '
                  f'{level.ripple:.3f} | {level.swing:.3f} |')
        s = trial.score
        worst = {'overshoot': s.overshoot, 'mean_abs_error': s.mean_abs_error,
                 'ripple': s.ripple, 'swing': s.swing}
        print('worst: ' + ', '.join(
            f'{k} {v:.3f} (target <= {TARGETS[k]:g}: {"met" if v <= TARGETS[k] else "MISSED"})'
            for k, v in worst.items()))
    finally:
        live.close()
        node.destroy_node()
        rclpy.shutdown(context=context)


def identified_file(preset: str, folder: str) -> str:
    """Record and identify ``preset`` in process; write identify's file; return its path."""
    wire = TrialWire.of_preset(preset)
    fit, validation = record(wire, seed=0), record(wire, seed=1)
    comparison = compare(*fit.main_part(), fit.period, 'auto',
                         validation_bag=(*validation.main_part(), f'{preset} seed 1'))
    rt2 = ', '.join(f'{k} {r.validation_rt2:.4f}' for k, r in comparison.results.items())
    print(f'identify on {preset}: writes {comparison.chosen}; validation R_T^2 {rt2}')
    path = os.path.join(folder, f'{preset}_identified.yaml')
    with open(path, 'w') as f:
        f.write(params_text(trial_parameters(comparison, comparison.chosen,
                                             force_span(wire.params, wire.physics)),
                            [f'identify model:=auto on {preset} (bench_tune_live.py)']))
    return path


def main() -> int:
    """Run tune live and the check; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--preset', default='flexinol_ht')
    parser.add_argument('--file', default='',
                        help="start controller file (default: identify's for the preset)")
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--check-first', action='store_true',
                        help='also run the check on the start file, before tune')
    parser.add_argument('--tune', nargs='*', default=[],
                        help='extra tune parameters, e.g. deadbands:=[0.0,0.05]')
    args = parser.parse_args()
    ns = f'/bench_live_{os.getpid()}'
    folder = tempfile.mkdtemp(prefix='bench_tune_live_')
    args.file = args.file or identified_file(args.preset, folder)
    common = ['-r', f'__ns:={ns}', '-r', f'/diagnostics:={ns}/diagnostics',
              '-r', f'/clock:={ns}/clock']
    plant = NodeProcess('sim_plant', {'physics': family_of(args.preset),
                                      'preset': args.preset, 'seed': args.seed,
                                      'lockstep': True, 'use_sim_time': True,
                                      'lockstep_timeout': 5.0}, ros_args=common)
    controller = NodeProcess('controller', {'use_sim_time': True},
                             ros_args=['--params-file', args.file] + common)
    try:
        params = [f'params_file:={args.file}', 'plant:=live', f'apply_to:={ns}/controller',
                  f'report:={folder}/report', f'output:={folder}/tuned.yaml',
                  'max_trials:=30'] + args.tune
        cmd = [executable_path('tune'), '--ros-args']
        for p in params:
            cmd += ['-p', p]
        cmd += ['-r', f'/diagnostics:={ns}/diagnostics']
        time.sleep(2.0)
        if args.check_first:
            print(f'the start file {os.path.basename(args.file)}, untuned:')
            check(ns)
        started = time.monotonic()
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        wall = time.monotonic() - started
        lines = [x for x in res.stdout.splitlines() if not x.startswith('tune [')]
        print('\n'.join(lines))
        if res.returncode != 0:
            print(res.stderr.strip())
        match = re.search(r'(\d+) live trials, (\d+) s of wire time', res.stdout)
        trials, wire = (match.group(1), match.group(2)) if match else ('-', '-')
        print(f'tune live on {args.preset} from {os.path.basename(args.file)}: exit '
              f'{res.returncode}, {wall:.1f} s wall, {trials} trials, {wire} s of wire time '
              f'(targets: <= 30 trials, <= 1800 s wire, <= 180 s wall); report {folder}/report')
        check(ns)
    finally:
        controller.stop()
        plant.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
