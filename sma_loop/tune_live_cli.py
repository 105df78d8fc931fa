"""
What ``tune`` does with ``plant:=live``: check, rank on the model, try live, finish or restore.

Order, so that bad input changes nothing: the controller's parameter
service, its model against ``params_file``'s, its ``reference_limits``
against the trial, its ``~/state`` rows flowing (force samples answered);
then the ``plant:=model`` sweep ranks the candidates (in this process or a
pool); then the live trials (:mod:`sma_loop.tune_live`), recorded in one
bag; then the best trial's parameters set and the output and report
written.  Anything that ends the trials early restores the controller's
start parameters first.
"""
import os
import statistics
import time
from typing import Any, Callable, Dict, List, Mapping

from sma_control.core.controller_kinds import kind_of
from sma_control.core.parameters import DEFAULTS
from sma_control.ident.param_file import leading_comments, params_text
from sma_control.output_files import NewFiles
from sma_loop import tune_report
from sma_loop.live_trial import TrialShape, validate_shape
from sma_loop.live_wire import Interrupted, LiveController, LiveError, same
from sma_loop.progress import ProgressBar
from sma_loop.engine import SAMPLE_RATE
from sma_loop.sweep import sweep, SweepSetup, trajectory_named
from sma_loop.tune_candidates import (candidate_kinds, chosen_parameters, file_kind,
                                      make_candidates, PI_KIND, start_candidate)
from sma_loop.tune_live import describe, LiveSettings, LiveTuner, model_ranking, TrialBag

#: the controller parameters a live trial sets: every one a candidate of either kind changes
#: (the file kind's poles and options; a pi law's kind, gains and period), so that each trial,
#: and the restore, sets the same whole set in one atomic call
TRIAL_PARAMETERS = ('model.kind', 'poles', 'error_deadband', 'feedforward', 'kp', 'ki',
                    'model.sample_time')
#: ``~/state`` rows whose stamps give the force period (a pi candidate's ki is meant at it)
PERIOD_ROWS = 21
#: wall seconds to wait for the first ``~/state`` row
FIRST_ROW_TIMEOUT = 10.0
#: the plant name
LIVE = 'live'


def settings_from(v: Mapping[str, Any]) -> LiveSettings:
    """Return the live settings of tune's parameter values ``v``."""
    shape = TrialShape(float(v['trial_base']), tuple(float(x) for x in v['trial_levels']),
                       float(v['trial_rest']), float(v['trial_hold']), float(v['trial_window']))
    return LiveSettings(shape, float(v['force_min']), float(v['force_max']),
                        int(v['max_trials']), float(v['time_budget']),
                        int(v['live_candidates']), float(v['max_overshoot']),
                        float(v['max_current_swing']), float(v['live_step']))


def validate_live(v: Mapping[str, Any]) -> str:
    """Return why the live parameters cannot be used ('' when they can, or not live)."""
    if v['plant'] != LIVE:
        return ''
    if not v['apply_to']:
        return 'plant:=live tunes a running controller: name it with apply_to (e.g. controller)'
    if not v['report']:
        return 'plant:=live records every trial: give a report folder (report:=<folder>)'
    s = settings_from(v)
    reason = validate_shape(s.shape, s.force_min, s.force_max)
    if reason:
        return reason
    if s.max_trials < 1:
        return f'max_trials must be >= 1, not {s.max_trials}'
    if not s.time_budget >= s.shape.duration:
        return (f'time_budget {s.time_budget:g} s is shorter than one trial '
                f'({s.shape.duration:g} s)')
    if s.live_candidates < 0:
        return f'live_candidates must be >= 0, not {s.live_candidates}'
    if not s.max_current_swing >= 0.0:
        return f'max_current_swing must be >= 0 A (0 = none), not {s.max_current_swing}'
    if not 0.0 < s.step < 0.5:
        return f'live_step must lie in (0, 0.5), not {s.step}'
    return ''


def _check_matched(live: LiveController, start_values: Mapping[str, Any],
                   shape: TrialShape) -> None:
    """Raise LiveError unless the controller runs params_file's model and admits the trial."""
    kind = start_values.get('model.kind', DEFAULTS['model.kind'])
    names = ['model.kind'] + [n for n in kind_of(kind).entries if n != 'model.kind']
    held = live.get(names + ['reference_limits'])
    differ = [n for n in names if not same(held[n], start_values.get(n, DEFAULTS.get(n)))]
    if differ:
        raise LiveError(f'controller {live.name} does not run params_file\'s model: {differ} '
                        f'differ (start it with that file, or tune from its own); nothing '
                        f'changed')
    lo, hi = held['reference_limits']
    levels = (shape.base,) + tuple(shape.levels)
    if not all(lo <= x <= hi for x in levels):
        raise LiveError(f'the trial levels {list(levels)} N leave controller {live.name}\'s '
                        f'reference_limits [{lo:g}, {hi:g}] N; nothing changed')


def force_period(live: LiveController, timeout: float = FIRST_ROW_TIMEOUT) -> float:
    """
    Return the median period [s] of the controller's ``~/state`` stamps (1/SAMPLE_RATE if few).

    A pi candidate integrates ki over the period the force samples come at;
    a tvp controller does not state it (``model.sample_time`` 0), the rows do.
    """
    stamps: List[float] = []
    end = time.monotonic() + timeout
    while len(stamps) < PERIOD_ROWS and time.monotonic() < end:
        live.check_interrupt()
        live.spin(0.05)
        while live.rows:
            stamps.append(live.rows.popleft().stamp)
    steps = [b - a for a, b in zip(stamps, stamps[1:]) if b > a]
    return statistics.median(steps) if steps else 1.0 / SAMPLE_RATE


def run_live(node, v: Mapping[str, Any], start_values: Dict[str, Any],
             whole_law: Callable[[Dict[str, Any], Dict[str, Any]], Dict[str, Any]]) -> int:
    """Tune on the running controller ``apply_to``; 0 when the best trial is applied."""
    settings = settings_from(v)
    shape = settings.shape
    live = LiveController(node, v['apply_to'])
    try:
        live.find()
        start = live.get(list(TRIAL_PARAMETERS))
        _check_matched(live, start_values, shape)
        if not live.wait_for_rows(FIRST_ROW_TIMEOUT):
            raise LiveError(f'controller {live.name} is not matched to a wire: no row on '
                            f'{live.name}/state within {FIRST_ROW_TIMEOUT:g} s (is the rig or '
                            f'sim_plant running, on this ROS domain?); nothing changed')
        if file_kind(start_values) == PI_KIND:
            raise LiveError("plant:=live ranks the candidates on params_file's model first, "
                            'and a pi file has none: start from a file of a kind with a model '
                            '(identify writes one); nothing changed')
        period = force_period(live)
        live.stop_watching()           # no rows pile up during the model ranking
        first = start_candidate(start)
        setup = SweepSetup(dict(start_values, **start), 'model', trajectory_named(v['trajectory']),
                           int(v['seed']), float(v['max_overshoot']), 0.0,
                           float(v['max_current_swing']))
        todo = make_candidates(v, start_values, first)
        print(f'tune: {v["params_file"]} live on {live.name}: trials of {shape.duration:g} s '
              f'(rest {shape.rest:g} s at {shape.base:g} N, {shape.hold:g} s at each of '
              f'{list(shape.levels)} N), at most {settings.max_trials} trials and '
              f'{settings.time_budget:g} s of wire time; ranking {len(todo)} candidates on the '
              f"file's model first")
        bar = ProgressBar('tune')
        try:
            result = sweep(setup, todo, int(v['workers']), bar)
        finally:
            bar.close()
        ranked = model_ranking(result.outcomes, first)
        print(f'model ranking: {len(result.outcomes)} runs in {result.seconds:.1f} s; '
              f'{len(ranked)} ran; trying the best {settings.live_candidates} live')
        bag_path = os.path.join(v['report'], tune_report.BAGS, tune_report.LIVE_BAG)
        if os.path.isdir(bag_path) and v['overwrite']:
            import shutil
            shutil.rmtree(bag_path)
        os.makedirs(os.path.dirname(bag_path), exist_ok=True)
        bag = TrialBag(bag_path, f'{live.name}/state', live.reference_topic)
        live.watch_state()
        if not live.wait_for_rows(FIRST_ROW_TIMEOUT):
            bag.close()
            raise LiveError(f'no force: controller {live.name} sent no row on {live.name}/state '
                            f'within {FIRST_ROW_TIMEOUT:g} s after the model ranking; nothing '
                            f'changed')
        live.record = True
        live.watch_errors = True
        live.errors.clear()
        live.catch_signals()
        tuner = LiveTuner(live, settings, start, bag, period=period,
                          kinds=candidate_kinds(v, start_values))
        try:
            tuner.search(first, ranked)
            ranking = tuner.ranked()
            best = ranking[0] if ranking and ranking[0].feasible else None
            if best is None:
                why = (f'the best, trial {ranking[0].number}, misses '
                       f'{"; ".join(ranking[0].violations)}' if ranking
                       else 'none ran to its end')
                raise LiveError(f'no live trial meets the constraints ({why}): relax '
                                f'max_current_swing or max_overshoot, or widen the search')
            refusal = live.set(tuner.trial_values(best.candidate))
            if refusal:
                raise LiveError(f'controller {live.name} refused the best trial\'s parameters '
                                f'({refusal})')
            live.publish_reference(shape.base)
        except (LiveError, Interrupted) as exc:
            _restore(tuner, live, shape)
            bag.event({'event': 'restored', 'reason': str(exc)})
            if isinstance(exc, Interrupted):
                print(f'{exc}: start parameters of {live.name} restored')
                raise KeyboardInterrupt from None
            raise LiveError(f'{exc}; start parameters of {live.name} restored') from None
        except BaseException:
            _restore(tuner, live, shape)
            raise
        finally:
            bag.close()
            live.release_signals()
        bag_note = f'{bag_path} ({len(tuner.trials)} trials)'
        print(f'{len(tuner.trials)} live trials, {tuner.wire_time:.0f} s of wire time; chosen: '
              f'trial {best.number}\n{describe(best)}')
        print('\n' + tune_report.format_trials(tuner.trials, best) + '\n')
        _write(v, start_values, start, tuner, best, whole_law, result)
        print(f'applied {len(tuner.trial_values(best.candidate))} tuned parameters to '
              f'{live.name} atomically; recorded every trial in {bag_note}')
        return 0
    finally:
        live.close()


def _restore(tuner: LiveTuner, live: LiveController, shape: TrialShape) -> None:
    """Put the start parameters back; a failure to do so is said, never hidden."""
    try:
        tuner.restore()
        live.publish_reference(shape.base)
    except LiveError as exc:
        raise LiveError(f'{exc}: the start parameters could NOT be restored; set them by hand: '
                        f'{tuner.start}') from None


def _write(v, start_values, start, tuner: LiveTuner, best, whole_law, result) -> None:
    settings = {'params_file': os.path.abspath(v['params_file']), 'plant': LIVE,
                'controller': tuner.live.name, 'trial': vars(tuner.settings.shape),
                'force_limits': [tuner.settings.force_min, tuner.settings.force_max],
                'max_trials': tuner.settings.max_trials,
                'time_budget': tuner.settings.time_budget,
                'live_candidates': tuner.settings.live_candidates,
                'max_overshoot': tuner.settings.max_overshoot,
                'max_current_swing': tuner.settings.max_current_swing,
                'kinds': candidate_kinds(v, start_values),
                'force_period': tuner.period,
                'model_runs': len(result.outcomes), 'wire_time': tuner.wire_time}
    title = f'tune live: {os.path.basename(v["params_file"])} on {tuner.live.name}'
    with NewFiles(v['overwrite'], prefix='.tune_') as files:
        folder = files.folder(v['report'], tune_report.LIVE_FILES)
        tune_report.write_live_report(folder, tuner.trials, best,
                                      tune_report.live_summary(settings, tuner.trials, best,
                                                               start), title)
        if v['output']:
            s = best.score
            lines: List[str] = [
                'Controller parameters written by sma_control tune; load with',
                '  controller --ros-args --params-file <this file>',
                f'tuned from: {os.path.abspath(v["params_file"])} '
                + ('(a pi law: no model)' if best.candidate.is_pi
                   else '(model entries unchanged)'),
                f'plant: live, on {tuner.live.name}: {len(tuner.trials)} trials, '
                f'{tuner.wire_time:.0f} s of wire time',
                f'chosen: trial {best.number} ({best.origin}), {best.candidate.label()}: IAE '
                f'{s.iae:.4g} N s, overshoot {s.overshoot:.3g} %, mean |e| '
                f'{s.mean_abs_error:.3g} N, ripple {s.ripple:.3g} N, swing {s.swing:.3g} A',
            ]
            old = leading_comments(v['params_file'])
            if old:
                lines.append('the start file said:')
                lines += [f'  {line}' for line in old]
            files.text(v['output'], params_text(
                whole_law(start_values, chosen_parameters(best.candidate, start, tuner.period)),
                lines))
        files.commit()
    if v['output']:
        print(f'wrote {v["output"]}')
    print(f'wrote report {v["report"]}/ ({", ".join(tune_report.LIVE_FILES)})')
