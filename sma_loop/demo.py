"""
The ``demo`` executable: linear, gain-scheduled and hysteresis PI on the simulated wire.

For every preset, trajectory (the paper's Figs. 6-9) and controller it runs
sim_plant, controller and reference in this process on simulated time
(:mod:`sma_loop.lockstep`), then prints one table of step and tracking
metrics and writes one PNG per preset and trajectory with the controllers
overlaid.  ``engine:=inprocess`` runs the same loops without DDS
(:mod:`sma_loop.engine`: the controller's core around the simulated wire,
with the nodes' timing), the same traces far faster.  Options are ROS
parameters::

    demo --ros-args -p output_dir:=/tmp/demo -p presets:=[paper_rig] -p quick:=true
"""
import math
import os
import shutil
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from sma_control.core.gains import validate_poles
from sma_control.core.parameters import ParamsFileError, read_controller_file
from sma_control.output_files import check_folder, NewFiles
from sma_control.report import format_table, plot_runs, Score, score, Trace, write_csv
from sma_control.rosutil.params import (create_node, node_options, ParameterSet, ParamSpec,
                                        Values)
from sma_control.rosutil import cli
from sma_control.rosutil.runner import ConfigurationError, init_ros
from sma_control.trajectories import paper_trajectories, Trajectory
from sma_loop.engine import LoopController, run_loop, WirePlant
from sma_loop.model_files import CONTROLLERS, model_file, PRESETS
from sma_loop.run_bag import RunBag

TRAJECTORIES = tuple(paper_trajectories())
ENGINES = ('dds', 'inprocess')
#: the folder of output_dir that holds one bag per run
BAGS = 'bags'

PURPOSE = ('Linear against gain-scheduled PI and the hysteresis-model controller on the '
           'simulated wire: for every preset, trajectory (the paper\'s Figs. 6-9) and '
           'controller it runs sim_plant, controller and reference on simulated time (the '
           'real nodes over DDS in lockstep, or in process with engine:=inprocess), prints a '
           'table of step and tracking metrics and writes table.md, metrics.csv, traces.npz, '
           'one PNG per preset and trajectory and one rosbag2 bag per run (bags/) to '
           'output_dir.')

SPECS = (
    ParamSpec('output_dir', 'demo_output', 'directory for the table, CSV, traces and PNGs '
              '(created if missing; refused if it holds a demo result, unless overwrite)'),
    ParamSpec('overwrite', False, "replace the demo results in output_dir (and remove an "
              "earlier run's PNGs this run does not write)"),
    ParamSpec('presets', list(PRESETS), f'plant presets to run: {", ".join(PRESETS)}'),
    ParamSpec('trajectories', list(TRAJECTORIES),
              f'trajectories to run: {", ".join(TRAJECTORIES)}'),
    ParamSpec('controllers', list(CONTROLLERS),
              f'controllers to compare: {", ".join(CONTROLLERS)}'),
    ParamSpec('quick', False, 'shorter runs (fewer steps and periods): a smoke test'),
    ParamSpec('deadband', 0.1, 'error_deadband of the gain_scheduled_deadband controller',
              constraints='> 0', unit='N'),
    ParamSpec('seed', 0, 'seed of the simulated wire (noise)', constraints='>= 0'),
    ParamSpec('linear_file', '', 'controller params file of the linear PI '
              '(empty: the installed config/sim_linear.yaml)'),
    ParamSpec('tvp_file', '', 'controller params file of the gain-scheduled PI '
              '(empty: the installed config/sim_tvp.yaml)'),
    ParamSpec('hysteresis_file', '', 'controller params file of the hysteresis controller '
              '(empty: the preset\'s own, config/sim_hysteresis.yaml for paper_rig and '
              'config/flexinol_hysteresis.yaml for flexinol_ht)'),
    ParamSpec('poles', [0.0], 'closed-loop poles [lambda1, lambda2] for every controller '
              '([0.0]: those of the model files)', element_type=float),
    ParamSpec('plots', True, 'write the PNG plots'),
    ParamSpec('bags', True, 'write every run as a rosbag2 bag (MCAP) in output_dir/bags/'),
    ParamSpec('engine', 'dds', "'dds': the real nodes over DDS in lockstep; 'inprocess': "
              'the same loops in this process (the core around the simulated wire, the '
              "nodes' timing, the same traces)", constraints=' | '.join(ENGINES)),
)


def validate(values: Values) -> Optional[str]:
    """Return why the options cannot run, or None."""
    for name, known in (('presets', PRESETS), ('trajectories', TRAJECTORIES),
                        ('controllers', tuple(CONTROLLERS))):
        chosen = values[name]
        if not chosen:
            return f'{name} must name at least one of {", ".join(known)}'
        unknown = [c for c in chosen if c not in known]
        if unknown:
            return f'unknown {name} {unknown}: choose from {", ".join(known)}'
    if not (values['deadband'] > 0.0 and math.isfinite(values['deadband'])):
        return f'deadband must be a finite number > 0 N, not {values["deadband"]}'
    if values['engine'] not in ENGINES:
        return f'engine must be one of {", ".join(ENGINES)}, not {values["engine"]!r}'
    if values['seed'] < 0:
        return f'seed must be >= 0, not {values["seed"]}'
    poles = values['poles']
    reason = None if poles == [0.0] else validate_poles(poles)
    if reason:
        return f"{reason} (or [0.0]: the files' poles)"
    for name in ('linear_file', 'tvp_file', 'hysteresis_file'):
        if values[name] and not os.path.isfile(values[name]):
            return f'{name}: no such file {values[name]!r}'
    return None


def read_options(argv: Sequence[str]) -> Values:
    """Parse ``--ros-args -p name:=value`` into validated demo options."""
    context = Context()
    init_ros(list(argv), context=context)
    try:
        options = node_options(context=context, start_parameter_services=False)
        node = create_node(Node, 'demo', **options)
        try:
            values: Values = {}
            ParameterSet(node, SPECS, validate, values.update)
            return values
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def controller_file(path: str) -> Dict[str, object]:
    """Read the parameters a params file gives ``controller`` (``read_controller_file``)."""
    try:
        return read_controller_file(path)
    except ParamsFileError as exc:
        raise ConfigurationError(str(exc)) from exc


class Progress:
    """One status line while the demo runs (rewritten in place on a terminal)."""

    def __init__(self, total: int, stream=sys.stderr) -> None:
        self.total = total
        self.done = 0
        self.stream = stream
        self.tty = stream.isatty()
        self.started = time.monotonic()

    def show(self, label: str, sim_time: float, duration: float) -> None:
        """Report progress inside a run (terminals only: logs get one line per run)."""
        if self.tty:
            self.stream.write(f'\r[{self.done + 1:2d}/{self.total}] {label:<55s} '
                              f't = {sim_time:5.1f}/{duration:.0f} s  ')
            self.stream.flush()

    def finished(self, label: str, samples: int, seconds: float) -> None:
        """Report one finished run."""
        self.done += 1
        rate = samples / seconds if seconds > 0 else math.inf
        text = (f'[{self.done:2d}/{self.total}] {label:<55s} {samples:5d} samples in '
                f'{seconds:5.1f} s ({rate:4.0f}/s)')
        self.stream.write(('\r' + text + '\n') if self.tty else text + '\n')
        self.stream.flush()


def _runs(options: Values) -> List[Tuple[str, Trajectory, str]]:
    trajectories = paper_trajectories(options['quick'])
    return [(preset, trajectories[name], controller)
            for preset in options['presets']
            for name in options['trajectories']
            for controller in options['controllers']]


#: what the demo writes into output_dir besides one PNG per preset and trajectory
RESULT_FILES = ('table.md', 'metrics.csv', 'traces.npz')


def plot_name(preset: str, trajectory: str) -> str:
    """Return the file name of the PNG of ``preset`` and ``trajectory``."""
    return f'{preset}_{trajectory}.png'


#: every name a demo run may write (what an existing output_dir is checked for)
EVERY_FILE = (RESULT_FILES + (BAGS,)
              + tuple(plot_name(p, t) for p in PRESETS for t in TRAJECTORIES))


def run_demo(options: Values, stream=sys.stdout) -> List[Score]:
    """Run every preset x trajectory x controller, print the table, write the files."""
    out = options['output_dir']
    # before any run: an earlier run's results are not replaced unless asked
    check_folder(out, EVERY_FILE, options['overwrite'], what='output_dir')
    runs = _runs(options)
    models = {}
    for preset in options['presets']:
        for controller in options['controllers']:
            kind, deadband = CONTROLLERS[controller]
            params = controller_file(model_file(kind, preset, options))
            if deadband:
                params['error_deadband'] = float(options['deadband'])
            if options['poles'] != [0.0]:
                params['poles'] = [float(p) for p in options['poles']]
            models[preset, controller] = params
    if options['overwrite'] and os.path.isdir(os.path.join(out, BAGS)):
        shutil.rmtree(os.path.join(out, BAGS))      # an earlier run's bags (overwrite:=true)
    if options['bags']:
        os.makedirs(os.path.join(out, BAGS))
    progress = Progress(len(runs))
    scores: List[Score] = []
    traces: Dict[Tuple[str, str], Dict[str, Trace]] = {}
    started = time.monotonic()
    samples = 0
    interrupted = False
    for preset, trajectory, controller in runs:
        label = f'{preset} {trajectory.name} {controller}'
        t0 = time.monotonic()
        bag = (os.path.join(out, BAGS, f'{preset}_{trajectory.name}_{controller}')
               if options['bags'] else None)
        try:
            trace = run_one(
                options['engine'], preset, models[preset, controller], trajectory,
                options['seed'],
                lambda t, label=label, d=trajectory.duration: progress.show(label, t, d), bag)
        except KeyboardInterrupt:
            interrupted = True
            stream.write(f'\n[demo] interrupted during {label}: results of the '
                         f'{len(scores)} finished runs follow\n')
            break
        progress.finished(label, len(trace), time.monotonic() - t0)
        samples += len(trace)
        traces.setdefault((preset, trajectory.name), {})[controller] = trace
        scores.append(score(trace, preset, trajectory.name, controller, trajectory.warmup))
    wall = time.monotonic() - started
    if not scores:
        raise KeyboardInterrupt

    table = format_table(scores)
    stream.write('\n' + table + '\n\n')
    stream.write(summary(scores) + '\n')
    stream.write(f'{len(scores)} runs, {samples} samples ({samples * 0.05:.0f} s simulated at '
                 f'20 Hz) in {wall:.0f} s of wall time; tracking metrics leave out each '
                 'run\'s warm-up (the pull from the preload to the first level)\n')
    plots = [plot_name(*key) for key in traces] if options['plots'] else []
    names = list(RESULT_FILES) + plots
    with NewFiles(options['overwrite'], prefix='.demo_') as files:
        staging = files.folder(out, names)
        with open(os.path.join(staging, 'table.md'), 'w') as f:
            f.write(table + '\n')
        write_csv(scores, os.path.join(staging, 'metrics.csv'))
        _save_traces(traces, os.path.join(staging, 'traces.npz'))
        chosen = paper_trajectories(options['quick'])
        for (preset, name), by_controller in traces.items() if plots else ():
            plot_runs(by_controller, f'{chosen[name].title} - {preset}',
                      os.path.join(staging, plot_name(preset, name)), chosen[name].warmup)
        files.commit()         # every file, or (a name taken meanwhile) none
    for name in set(EVERY_FILE) - set(names):     # an earlier run's (overwrite:=true)
        if os.path.isfile(os.path.join(out, name)):
            os.remove(os.path.join(out, name))
    stream.write(f'wrote {out}/table.md, metrics.csv, traces.npz'
                 + (', one PNG per preset and trajectory' if options['plots'] else '')
                 + (f', one bag per run in {BAGS}/' if options['bags'] else '')
                 + '\n')
    if interrupted:
        raise KeyboardInterrupt
    return scores


def run_one(engine: str, preset: str, controller: Dict[str, object], trajectory: Trajectory,
            seed: int, progress, bag: Optional[str] = None) -> Trace:
    """Run one closed loop on ``engine`` (dds or inprocess); return its trace, write ``bag``."""
    if engine == 'inprocess':
        try:
            loop = LoopController.from_parameters(controller)
        except ValueError as exc:
            raise ConfigurationError(f'controller parameters: {exc}') from exc
        run_bag = RunBag(bag) if bag else None
        try:
            result = run_loop(loop, WirePlant(preset, seed), trajectory.waveform,
                              trajectory.duration, bag=run_bag)
        finally:
            if run_bag is not None:
                run_bag.close()
        if result.failure:
            raise RuntimeError(f'{preset} {trajectory.name}: the run stopped at '
                               f'{result.samples} samples: {result.failure}')
        return result.trace
    from sma_loop.lockstep import LoopSetup, run_closed_loop
    return run_closed_loop(LoopSetup(preset, controller, trajectory.waveform,
                                     trajectory.duration, seed), progress, bag=bag)


def summary(scores: Sequence[Score]) -> str:
    """Return one line per preset: worst step overshoot of each controller, side by side."""
    lines = []
    for preset in dict.fromkeys(s.preset for s in scores):
        parts = []
        for controller in dict.fromkeys(s.controller for s in scores):
            over = [s.overshoot for s in scores
                    if s.preset == preset and s.controller == controller
                    and not math.isnan(s.overshoot)]
            rms = [s.rms_error for s in scores
                   if s.preset == preset and s.controller == controller]
            if rms:
                worst = f'{max(over):.1f} %' if over else '-'
                parts.append(f'{controller}: worst step overshoot {worst}, '
                             f'mean RMS error {np.mean(rms):.3f} N')
        lines.append(f'{preset}: ' + '; '.join(parts))
    return '\n'.join(lines)


def _save_traces(traces: Dict[Tuple[str, str], Dict[str, Trace]], path: str) -> None:
    arrays = {}
    for (preset, name), by_controller in traces.items():
        for controller, trace in by_controller.items():
            for column in ('time', 'reference', 'force', 'current'):
                arrays[f'{preset}/{name}/{controller}/{column}'] = getattr(trace, column)
    np.savez_compressed(path, **arrays)


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Console script: run the demo with the options in ``--ros-args``."""
    argv = list(sys.argv if argv is None else argv)
    cli.exit_on_help(__name__, argv)
    try:
        run_demo(read_options(argv))
    except ConfigurationError as exc:
        cli.print_error(str(exc), 'demo')
        sys.exit(2)
    except RuntimeError as exc:
        cli.print_error(str(exc), 'demo')
        sys.exit(1)
    except KeyboardInterrupt:
        print('[demo] interrupted', file=sys.stderr)
        sys.exit(130)
