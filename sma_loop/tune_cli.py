"""
``tune``: choose the closed-loop poles of a controller file on a closed loop simulated in process.

A short-lived rclpy node like ``identify``: its options are ROS parameters
(``--ros-args -p params_file:=... -p output:=...``) and ``apply_to`` reaches
a running controller's parameter service.  Order of work, so that bad input
writes nothing: check the parameters, the start file (the controller's own
validation) and the output paths, find ``apply_to``'s service, run the start
file and the sweep (:mod:`sma_loop.sweep`), print the ranked table and the
chosen point against the start file, and only then write the parameter file
(the start file with the chosen poles and options: its model entries
unchanged) and the report, then push to the controller if asked.  Exit
status: 0 on success, 1 when the input, the constraints or the controller
refused, 2 for invalid parameters.
"""
import math
import os
import shutil
from typing import Any, Dict, List, Optional


from sma_control.core.controller_kinds import KINDS
from sma_control.core.parameters import (DEFAULTS, law_entries, ParamsFileError,
                                         read_controller_file)
from sma_control.core.pi_control import KIND as PI_KIND
from sma_control.ident.param_file import leading_comments, params_text
from sma_control.output_files import check_outputs, NewFiles, OutputError
from sma_control.rosutil.apply_params import ApplyError, ParameterPusher
from sma_control.rosutil.params import ParamSpec, Values
from sma_control.rosutil.runner import main_once_for, OneShotNode
from sma_control.trajectories import paper_trajectories
from sma_loop import tune_live_cli, tune_report
from sma_loop.live_wire import LiveError
from sma_loop.progress import ProgressBar
from sma_loop.sweep import (Candidate, gain_grid, gain_span, MODEL_PLANT, PLANTS, pole_grid,
                            rank, run_candidate, sweep, SweepSetup, trajectory_named,
                            validate_setup)
from sma_loop.tune_candidates import (candidate_kinds, chosen_parameters, file_kind,
                                      kind_of_candidate, KindsError, make_candidates,
                                      start_candidate)

#: most points per pole axis (50 x 50: 1275 distinct pairs)
MAX_GRID = 50

PURPOSE = ('Sweep the closed-loop poles (and, where asked, error_deadband and feedforward) '
           'of a controller parameter file, and a fixed-gain pi law\'s kp x ki grid, on a '
           'closed loop simulated in this process -- the '
           "controller's own core around a simulator preset or the file's own model -- rank "
           'the candidates by IAE under the overshoot, settling and current-swing constraints, '
           'and write the '
           'best as a parameter file the controller loads as it is (model entries unchanged), '
           'a report folder, and/or push it to a running controller (apply_to). plant:=live: '
           'trials on the running controller apply_to and its wire instead (ranked on the '
           "file's model first; start parameters restored on any error or signal). Runs once "
           'and exits: 0 done, 1 the input, the constraints or the controller refused, 2 invalid '
           'parameters.')

SPECS = [
    ParamSpec('params_file', '', 'controller parameter file to start from (e.g. written by '
              'identify): its model, limits and options; the sweep varies the poles'),
    ParamSpec('plant', 'model', "the plant of the simulated loop: 'model' (the file's own "
              "model), or a simulator preset; 'live': trials on the running controller "
              "apply_to and its wire", constraints=' | '.join(PLANTS + (tune_live_cli.LIVE,))),
    ParamSpec('trajectory', 'steps', 'reference trajectory of the runs (the demo\'s): '
              + ', '.join(paper_trajectories()),
              constraints=' | '.join(paper_trajectories())),
    ParamSpec('poles_grid', 10, 'points per pole axis: poles (i + 0.5) / n, i = 0..n-1, '
              'each unordered pair once', constraints=f'1 to {MAX_GRID}'),
    ParamSpec('kinds', [], "candidate kinds: the file's model.kind (its poles) and/or 'pi' "
              "(a kp x ki grid); empty = both (a pi file: pi)", element_type=str,
              constraints=f"the file's kind | {PI_KIND}"),
    ParamSpec('gains_grid', 5, f'points per pi gain axis, log-spaced over kp '
              f'{gain_span("kp")[0]:g}..{gain_span("kp")[1]:g} A/N and ki '
              f'{gain_span("ki")[0]:g}..{gain_span("ki")[1]:g} A/(N s) (the pi kind\'s '
              f'tune_span)', constraints=f'1 to {MAX_GRID}'),
    ParamSpec('output', '', "parameter file to write with the chosen poles or gains "
              "('' = none)"),
    ParamSpec('overwrite', False, 'replace an existing output file or report files'),
    ParamSpec('report', '', "folder for table.md, candidates.csv, summary.json and the "
              "plots ('' = none)"),
    ParamSpec('apply_to', '', "controller node to push the chosen poles and options to, "
              "e.g. 'controller' or '/left_wire/controller' ('' = none)"),
    ParamSpec('max_overshoot', 0.0, 'largest step overshoot a candidate may have '
              '(0 = no constraint)', constraints='>= 0', unit='%'),
    ParamSpec('max_settling_time', 0.0, 'every step must settle within this '
              '(0 = no constraint)', constraints='>= 0', unit='s'),
    ParamSpec('deadbands', [], 'error_deadband values to try (empty = keep the file\'s)',
              element_type=float, unit='N'),
    ParamSpec('try_feedforward', False, 'try feedforward both off and on (false = keep the '
              'file\'s)'),
    ParamSpec('seed', 0, 'noise seed of the simulated wire (presets only)',
              constraints='>= 0'),
    ParamSpec('workers', 0, 'processes for the sweep (0 = one per available core)',
              constraints='>= 0'),
    # plant:=live (docs/tune.md, "tune -p plant:=live")
    ParamSpec('trial_base', 4.0, 'live: the rest level each trial starts at', unit='N'),
    ParamSpec('trial_levels', [8.0, 5.0, 6.5], 'live: the levels a trial steps through after '
              'its rest, up and down through the band', element_type=float, unit='N'),
    ParamSpec('trial_rest', 10.0, 'live: the rest at trial_base before the steps', unit='s',
              constraints='> 0'),
    ParamSpec('trial_hold', 25.0, 'live: the hold at each level (long enough to see hunting)',
              unit='s', constraints='> 0'),
    ParamSpec('trial_window', 10.0, 'live: the end of each hold that mean |e|, ripple and '
              'current swing are scored over', unit='s', constraints='0 < window <= trial_hold'),
    ParamSpec('force_min', 0.0, 'live: a force below this aborts the trial (start parameters '
              'back, rest at trial_base)', unit='N'),
    ParamSpec('force_max', 10.0, 'live: a force above this aborts the trial', unit='N'),
    ParamSpec('max_trials', 20, 'live: most trials on the wire, the start parameters\' '
              'included', constraints='>= 1'),
    ParamSpec('time_budget', 1800.0, 'live: most wire time of all trials (simulated time on a '
              'lockstep plant)', unit='s', constraints='>= one trial'),
    ParamSpec('live_candidates', 3, "live: the best of the model sweep's ranking tried live "
              'before the local search', constraints='>= 0'),
    ParamSpec('max_current_swing', 0.1, 'largest current swing (p-p) in a hold a candidate '
              'may have, on every plant (simulated: the second half of each hold of 2 s or '
              'more; live: each hold\'s trial_window): hunting ages a wire (0 = no '
              'constraint)', unit='A', constraints='>= 0'),
    ParamSpec('live_step', 0.05, 'live: first pole step of the local search around the best '
              'trial (halved down to 0.01)', constraints='in (0, 0.5)'),
]


class TuneError(RuntimeError):
    """Tuning cannot go on for a reason the user must act on."""


def _validate(v: Values) -> Optional[str]:
    if not v['params_file']:
        return 'params_file is required: tune --ros-args -p params_file:=<controller yaml>'
    try:
        trajectory_named(v['trajectory'])
    except ValueError as exc:
        return str(exc)
    if v['poles_grid'] < 1:
        return f'poles_grid must be at least 1 point per pole axis, not {v["poles_grid"]}'
    if v['poles_grid'] > MAX_GRID:
        return f'poles_grid must be at most {MAX_GRID}, not {v["poles_grid"]}'
    if not 1 <= v['gains_grid'] <= MAX_GRID:
        return f'gains_grid must be 1 to {MAX_GRID} points per gain axis, not {v["gains_grid"]}'
    unknown = [k for k in v['kinds'] if k not in KINDS]
    if unknown:
        return f'kinds must name controller kinds ({", ".join(KINDS)}), not {unknown}'
    bad = [d for d in v['deadbands'] if not (math.isfinite(d) and 0.0 <= d <= 100.0)]
    if bad:
        return f'deadbands must be numbers in [0, 100] N, not {bad}'
    if v['workers'] < 0:
        return f'workers must be >= 0 (0 = one per core), not {v["workers"]}'
    if v['plant'] == tune_live_cli.LIVE:
        return tune_live_cli.validate_live(v) or validate_setup(
            _setup(dict(v, plant=MODEL_PLANT), {}))
    return validate_setup(_setup(v, {}))


def _setup(v: Values, controller: Dict[str, Any]) -> SweepSetup:
    return SweepSetup(controller, v['plant'], trajectory_named(v['trajectory']),
                      int(v['seed']), float(v['max_overshoot']),
                      float(v['max_settling_time']), float(v['max_current_swing']))


def read_start_file(path: str) -> Dict[str, Any]:
    """Return the controller parameters of ``path``, checked as the controller checks them."""
    try:
        return read_controller_file(path, check=True)
    except ParamsFileError as exc:
        raise TuneError(f'params_file: {exc}') from exc


def whole_law(start_values: Dict[str, Any], tuned: Dict[str, Any]) -> Dict[str, Any]:
    """
    Return the output file's entries: the start file's, tuned, as a whole law of its kind.

    ``model.kind`` first and every entry of the kind's law (``law_entries``,
    the defaults where the start file had none), so that the file loads
    whole into a running controller of any kind (``ros2 param load``).
    """
    own = file_kind(start_values)
    kind = tuned.get('model.kind', own)
    law = {name: DEFAULTS[name] for name in law_entries(kind)}
    # another kind chosen (pi): the start kind's own law entries go, the limits stay
    dropped = set(law_entries(own)) - set(law_entries(kind))
    kept = {k: x for k, x in start_values.items() if k not in dropped}
    return {**law, **kept, 'model.kind': kind, **tuned}


class TuneNode(OneShotNode):
    """Holds the parameters; ``run`` does the work once."""

    def __init__(self) -> None:
        super().__init__('tune', SPECS, _validate)

    def _check_outputs(self) -> None:
        """Every output path, before any work: usable, free, apart from each other."""
        v = self.params.values
        files = (tune_report.LIVE_FILES if v['plant'] == tune_live_cli.LIVE
                 else tune_report.FILES)
        check_outputs(v['output'], v['report'], files + (tune_report.BAGS,), v['overwrite'])

    def run(self) -> int:
        """Tune, print, write, apply; raise TuneError with the reason on failure."""
        v = self.params.values
        start_values = read_start_file(v['params_file'])
        self._check_outputs()
        if v['plant'] == tune_live_cli.LIVE:
            return tune_live_cli.run_live(self, v, start_values, whole_law)
        start = start_candidate(start_values)
        todo = make_candidates(v, start_values, start)
        if v['plant'] == MODEL_PLANT and file_kind(start_values) == PI_KIND:
            raise TuneError("plant:=model runs the params_file's own model, and a pi file has "
                            'none: choose a simulator preset (plant:=paper_rig, ...) or '
                            'plant:=live')
        pusher = ParameterPusher(self, v['apply_to']) if v['apply_to'] else None
        setup = _setup(v, start_values)
        trajectory = setup.trajectory
        print(f'tune: {v["params_file"]} on plant {setup.plant}, trajectory {trajectory.name} '
              f'({trajectory.duration:g} s, scored after {trajectory.warmup:g} s): '
              f'{len(todo)} candidates and the start file')
        if setup.plant == 'model':
            print("note: the plant is the file's own model: no noise, no quantisation, no "
                  'hysteresis beyond the model\'s; fast poles look better here than on a wire')
        start_outcome, start_trace = run_candidate(setup, start)
        bar = ProgressBar('tune')
        try:
            result = sweep(setup, todo, int(v['workers']), bar)
        finally:
            bar.close()
        # the start file competes unless kinds leaves its kind out (kinds:=[pi] on a tvp file)
        racing = kind_of_candidate(start, start_values) in candidate_kinds(v, start_values)
        outcomes = result.outcomes + ([] if start in todo or not racing else [start_outcome])
        ranked = rank(outcomes)
        failed = [o for o in outcomes if not o.ran]
        print(f'{len(result.outcomes)} runs ({result.samples} samples) in {result.seconds:.1f} s '
              f'on {result.workers} process{"es" if result.workers > 1 else ""}; '
              f'{len(failed)} skipped')
        for o in failed[:5]:
            print(f'  skipped {o.candidate.label()}: {o.failure}')
        if len(failed) > 5:
            print(f'  ... and {len(failed) - 5} more (all in the report\'s candidates.csv)')
        table = tune_report.format_ranked(ranked, start_outcome)
        print('\n' + tune_report.format_ranked(ranked, start_outcome, top=10) + '\n')
        best = ranked[0] if ranked and ranked[0].feasible else None
        settings = self._settings(setup, result)
        traces = {}
        if start_outcome.ran:
            traces['start file'] = start_trace
        if best is not None:
            print('\n'.join(tune_report.comparison(best, start_outcome)))
            traces['tuned'] = (start_trace if best.candidate == start
                               else run_candidate(setup, best.candidate)[1])
        write_output = bool(v['output']) and best is not None
        with NewFiles(v['overwrite'], prefix='.tune_') as files:
            if v['report']:     # first: it creates the folder, which may hold the output
                title = (f'tune: {os.path.basename(v["params_file"])}, plant {setup.plant}, '
                         f'{trajectory.title or trajectory.name}')
                data = tune_report.summary(settings, ranked, start_outcome, best, failed)
                tune_report.write_report(files.folder(v['report'], tune_report.FILES), table,
                                         outcomes, data, pole_grid(int(v['poles_grid'])),
                                         best, start, traces or {'start file': start_trace},
                                         title, trajectory.warmup)
            if write_output:
                params = whole_law(start_values, chosen_parameters(best.candidate, start_values))
                files.text(v['output'], params_text(params, self._comments(
                    setup, best, start_outcome, result, len(failed))))
            files.commit()     # every file, or (a name taken meanwhile) none
        if v['report']:
            runs = self._write_bags(setup, start, best)
            print(f'wrote report {v["report"]}/ ({", ".join(tune_report.FILES)}, '
                  f'{tune_report.BAGS}/: {", ".join(runs)})')
        if best is None:
            raise TuneError(self._no_winner(ranked, len(outcomes)))
        chosen = chosen_parameters(best.candidate, start_values)
        if write_output:
            print(f'wrote {v["output"]}')
        if pusher is not None:
            print(pusher.push(chosen, 'tuned'))
        return 0

    def _write_bags(self, setup: SweepSetup, start: Candidate, best) -> List[str]:
        """Run the start file and the tuned candidate again, each as a bag in report/bags/."""
        v = self.params.values
        folder = os.path.join(v['report'], tune_report.BAGS)
        if v['overwrite'] and os.path.isdir(folder):
            shutil.rmtree(folder)              # an earlier tune's bags (overwrite:=true)
        os.makedirs(folder)
        runs = {tune_report.START_BAG: start}
        if best is not None:
            runs[tune_report.TUNED_BAG] = best.candidate
        for name, candidate in runs.items():
            run_candidate(setup, candidate, bag=os.path.join(folder, name))
        return list(runs)

    def _settings(self, setup: SweepSetup, result) -> Dict[str, Any]:
        v = self.params.values
        return {'params_file': os.path.abspath(v['params_file']), 'plant': setup.plant,
                'seed': setup.seed, 'trajectory': setup.trajectory.name,
                'poles_grid': v['poles_grid'], 'deadbands': list(v['deadbands']),
                'try_feedforward': v['try_feedforward'], 'objective': 'IAE',
                'kinds': candidate_kinds(v, setup.controller),
                'gains_grid': v['gains_grid'],
                'kp_grid': gain_grid('kp', int(v['gains_grid'])),
                'ki_grid': gain_grid('ki', int(v['gains_grid'])),
                'max_overshoot': setup.max_overshoot,
                'max_settling_time': setup.max_settling_time,
                'max_current_swing': setup.max_current_swing,
                'seconds': result.seconds, 'workers': result.workers}

    def _grids(self, setup: SweepSetup) -> str:
        v = self.params.values
        kinds = candidate_kinds(v, setup.controller)
        grids = []
        if file_kind(setup.controller) in kinds and file_kind(setup.controller) != PI_KIND:
            grids.append(f'{v["poles_grid"]} x {v["poles_grid"]} pole grid')
        if PI_KIND in kinds:
            grids.append(f'{v["gains_grid"]} x {v["gains_grid"]} pi kp x ki grid')
        return ' and '.join(grids)

    @staticmethod
    def _no_winner(ranked: List, total: int) -> str:
        if not ranked:
            return f'all {total} candidates were skipped (see above): no parameter file written'
        best = ranked[0]
        return (f'no candidate meets the constraints (the lowest IAE, '
                f'{best.candidate.label()}, misses {"; ".join(best.violations)}): relax '
                f'max_overshoot, max_settling_time or max_current_swing; no parameter file '
                f'written')

    def _comments(self, setup: SweepSetup, best, start, result, skipped: int) -> List[str]:
        v = self.params.values
        c, s = best.candidate, best.score
        constraints = ', '.join(
            f'{name} {value:g} {unit}' for name, value, unit in (
                ('max_overshoot', setup.max_overshoot, '%'),
                ('max_settling_time', setup.max_settling_time, 's'),
                ('max_current_swing', setup.max_current_swing, 'A')) if value > 0.0) or 'none'
        plant = ("the file's own model" if setup.plant == 'model'
                 else f'simulator preset {setup.plant} (seed {setup.seed})')
        lines = [
            'Controller parameters written by sma_control tune; load with',
            '  controller --ros-args --params-file <this file>',
            f'tuned from: {os.path.abspath(v["params_file"])} '
            + ('(a pi law: no model)' if c.is_pi else '(model entries unchanged)'),
            f'plant: {plant}; trajectory: {setup.trajectory.name}, '
            f'{setup.trajectory.duration:g} s, scored after {setup.trajectory.warmup:g} s',
            f'objective: IAE; constraints: {constraints}',
            f'candidates: {self._grids(setup)}, {len(result.outcomes)} runs, {skipped} skipped',
            (f'chosen: model.kind pi, kp {c.gains[0]:.6g} A/N, ki {c.gains[1]:.6g} A/(N s), '
             f'error_deadband {c.error_deadband:g} N' if c.is_pi else
             f'chosen: poles [{c.poles[0]:.6g}, {c.poles[1]:.6g}], error_deadband '
             f'{c.error_deadband:g} N, feedforward {str(c.feedforward).lower()}')
            + f': IAE {s.iae:.4g} N s, worst overshoot {s.overshoot:.3g} %, settled {s.settled}',
        ]
        if c.is_pi and file_kind(setup.controller) != PI_KIND:
            lines.append(f'the {file_kind(setup.controller)} law of the start file was not '
                         f'chosen: its model entries are not in this pi file')
        if start.ran:
            lines.append(f'start file: IAE {start.score.iae:.4g} N s '
                         f'({start.candidate.setting()})')
        old = leading_comments(v['params_file'])
        if old:
            lines.append('the start file said:')
            lines += [f'  {line}' for line in old]
        return lines


#: what ends ``tune`` with status 1 (the start file, the runs, a file or the controller refused)
ERRORS = (TuneError, ApplyError, OutputError, LiveError, KindsError)

main = main_once_for(TuneNode, ERRORS)
