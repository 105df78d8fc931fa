"""``tune``: the sweep (pure) and the installed executable (outputs, refusals, apply_to)."""
import io
import json
import os
import subprocess

import numpy as np
import pytest
import yaml

from ros_services import ParamClient
from sma_control.core.parameters import read_controller_file
from sma_control.core.parameters import law_entries, load_params_file
from sma_control.ident.bag_io import read_bag
from sma_control.rosutil.node_process import NodeProcess, RosTestNode, executable_path
from sma_loop.demo import model_file
from sma_loop.progress import ProgressBar
from sma_control.report import Trace
from sma_control.core.parameters import validate_parameters
from sma_loop.sweep import (Candidate, candidates, gain_grid, hold_current_swing,
                            pi_candidates, pole_grid, rank, run_candidate, sweep, SweepSetup,
                            trajectory_named, validate_setup)
from sma_loop.tune_candidates import (chosen_parameters, KindsError, make_candidates,
                                      start_candidate)

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
MODEL_KEYS = ('model.b1', 'model.a1', 'model.force_offset', 'model.force_scale',
              'model.current_offset', 'model.current_scale', 'model.input')


def shipped_path() -> str:
    return model_file('tvp', 'paper_rig', {'tvp_file': ''})


def shipped() -> dict:
    return read_controller_file(shipped_path())


def runaway() -> dict:
    """Return a file whose own model has no steady state: as a plant it runs away."""
    return dict(shipped(), **{'model.a1': [-1.2]})


def write(path, values: dict) -> str:
    with open(path, 'w') as f:
        yaml.safe_dump({'/**': {'ros__parameters': values}}, f)
    return str(path)


# --- the sweep, in process -----------------------------------------------------------------
def test_the_grid_lies_inside_the_unit_square_and_runs_each_pair_once():
    assert pole_grid(4) == [0.125, 0.375, 0.625, 0.875]
    todo = candidates(10, [0.0, 0.1, 0.1], [False])
    assert len(todo) == 2 * 55                     # two distinct deadbands, 55 unordered pairs
    assert len(set(todo)) == len(todo)
    assert all(0.0 < a <= b < 1.0 for a, b in (c.poles for c in todo))
    assert len(candidates(3, [0.0], [False, True])) == 12
    with pytest.raises(ValueError, match='at least 1 point'):
        pole_grid(0)


def test_a_diverging_candidate_is_skipped_with_its_reason():
    setup = SweepSetup(runaway(), 'model', trajectory_named('steps'))
    outcome, _ = run_candidate(setup, Candidate((0.5, 0.5), 0.0, False))
    assert not outcome.ran and outcome.failure.startswith('diverged at')
    result = sweep(setup, candidates(2, [0.0], [False]))
    assert len(result.outcomes) == 3 and len(result.failed) == 3 and rank(result.outcomes) == []


def test_constraints_rank_feasible_candidates_first_each_by_iae():
    setup = SweepSetup(shipped(), 'paper_rig', trajectory_named('steps'), max_overshoot=1.0)
    outcomes = sweep(setup, candidates(3, [0.0], [False])).outcomes
    assert all(o.ran for o in outcomes)
    ranked = rank(outcomes)
    feasible = [o.feasible for o in ranked]
    assert feasible == sorted(feasible, reverse=True) and any(feasible) and not all(feasible)
    for group in (True, False):
        iae = [o.score.iae for o in ranked if o.feasible == group]
        assert iae == sorted(iae)
    for o in ranked:
        assert o.feasible == (o.score.overshoot <= 1.0)
        assert bool(o.violations) == (not o.feasible)


def test_a_pool_of_workers_scores_exactly_what_this_process_scores():
    setup = SweepSetup(shipped(), 'paper_rig', trajectory_named('steps'), seed=2)
    todo = candidates(2, [0.0], [False])
    here = sweep(setup, todo, workers=1)
    pool = sweep(setup, todo, workers=2, pool_threshold=0.0)
    assert here.workers == 1 and pool.workers == 2
    assert [o.score for o in pool.outcomes] == [o.score for o in here.outcomes]


def test_the_progress_bar_waits_a_second_then_draws_tenths_in_a_log():
    quiet = io.StringIO()
    bar = ProgressBar('tune', stream=quiet, after=10.0)
    for done in range(1, 51):
        bar(done, 50)
    assert quiet.getvalue() == ''
    log = io.StringIO()
    bar = ProgressBar('tune', stream=log, after=0.0)
    for done in range(1, 51):
        bar(done, 50)
    lines = log.getvalue().splitlines()
    assert 10 <= len(lines) <= 11 and lines[-1].startswith('tune [' + '#' * 30 + '] 50/50')


# --- the executable ------------------------------------------------------------------------
def tune(*params: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    cmd = [executable_path('tune'), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
def test_tune_writes_a_file_the_controller_loads_and_a_report(tmp_path):
    out, rep = tmp_path / 'tuned.yaml', tmp_path / 'report'
    res = tune(f'params_file:={shipped_path()}', 'plant:=paper_rig', 'poles_grid:=3',
               f'output:={out}', f'report:={rep}', 'deadbands:=[0.0, 0.05]', 'kinds:=[tvp]')
    assert res.returncode == 0, res.stderr
    assert '12 runs' in res.stdout and '0 skipped' in res.stdout
    assert '(start file)' in res.stdout and 'chosen: poles [' in res.stdout
    assert 'IAE ' in res.stdout and 'start file ' in res.stdout
    written, start = load_params_file(str(out)), shipped()
    for key in MODEL_KEYS:
        assert written[key] == start[key], key           # the model entries unchanged
    # a whole law of its kind, model.kind first: it loads whole (ros2 param load)
    assert list(written)[0] == 'model.kind' and set(law_entries('tvp')) <= set(written)
    summary = json.loads((rep / 'summary.json').read_text())
    chosen = summary['chosen']
    assert written['poles'] == chosen['poles'] and set(chosen['poles']) <= set(pole_grid(3))
    assert written['error_deadband'] == chosen['error_deadband'] in (0.0, 0.05)
    assert chosen['iae'] <= summary['start']['iae']
    # max_current_swing 0.1 A (on by default): three candidates hunt in a hold
    assert summary['counts'] == {'ran': 13, 'feasible': 10, 'skipped': 0}
    text = out.read_text()
    assert 'written by sma_control tune' in text and f'tuned from: {shipped_path()}' in text
    assert 'the start file said:' in text and 'written by sma_control identify' in text
    for name in ('iae_grid.png', 'best_trace.png'):
        assert (rep / name).read_bytes()[:8] == PNG_MAGIC
    rows = (rep / 'candidates.csv').read_text().splitlines()
    assert len(rows) == 1 + 13
    # the start file's run and the tuned one, each a bag (an identification bag too)
    assert sorted(p.name for p in (rep / 'bags').iterdir()) == ['start_file', 'tuned']
    for run in ('start_file', 'tuned'):
        series = read_bag(str(rep / 'bags' / run))
        assert len(series.force.value) > 100 and len(series.current.value) > 100
        assert '/controller/state' in series.topics
    # the controller takes the file as it is
    ns = f'/tune_test_{os.getpid()}'
    with NodeProcess('controller', ros_args=['--params-file', str(out), '-r', f'__ns:={ns}']) \
            as controller, RosTestNode('probe') as ros:
        params = ParamClient(ros, f'{ns}/controller')
        assert params.ready(), controller.output()
        got = params.get(['poles', 'model.b1'])
        assert got['poles'] == written['poles']
        assert got['model.b1'] == start['model.b1']
        assert controller.alive(), controller.output()


@pytest.mark.ros
def test_tune_pushes_the_chosen_poles_to_a_running_controller(tmp_path):
    ns = f'/tune_apply_{os.getpid()}'
    with NodeProcess('controller', ros_args=['--params-file', shipped_path(),
                                             '-r', f'__ns:={ns}']) as controller, \
            RosTestNode('probe') as ros:
        params = ParamClient(ros, f'{ns}/controller')
        assert params.ready(), controller.output()
        res = tune(f'params_file:={shipped_path()}', 'plant:=model', 'poles_grid:=2',
                   f'apply_to:={ns}/controller', f'report:={tmp_path / "r"}', 'kinds:=[tvp]')
        assert res.returncode == 0, res.stderr + controller.output()
        assert f'applied 3 tuned parameters to {ns}/controller atomically' in res.stdout
        chosen = json.loads((tmp_path / 'r' / 'summary.json').read_text())['chosen']
        assert params.get_one('poles') == chosen['poles']


@pytest.mark.ros
def test_tune_chooses_a_pi_law_writes_it_whole_and_switches_a_running_controller(tmp_path):
    ns = f'/tune_pi_{os.getpid()}'
    out = tmp_path / 'pi.yaml'
    with NodeProcess('controller', ros_args=['--params-file', shipped_path(),
                                             '-r', f'__ns:={ns}']) as controller, \
            RosTestNode('probe') as ros:
        params = ParamClient(ros, f'{ns}/controller')
        assert params.ready(), controller.output()
        res = tune(f'params_file:={shipped_path()}', 'plant:=paper_rig', 'kinds:=[pi]',
                   'gains_grid:=2', f'output:={out}', f'apply_to:={ns}/controller')
        assert res.returncode == 0, res.stderr + controller.output()
        assert '4 runs' in res.stdout and 'chosen: model.kind pi, kp ' in res.stdout
        written = read_controller_file(str(out), check=True)   # the controller's validation
        assert list(written)[0] == 'model.kind' and written['model.kind'] == 'pi'
        assert set(law_entries('pi')) <= set(written) and 'model.b1' not in written
        assert (written['kp'], written['ki']) in {(kp, ki) for kp in gain_grid('kp', 2)
                                                  for ki in gain_grid('ki', 2)}
        assert f'applied 6 tuned parameters to {ns}/controller atomically' in res.stdout
        held = params.get(['model.kind', 'kp', 'ki', 'model.sample_time'])
        assert held == {'model.kind': 'pi', 'kp': written['kp'], 'ki': written['ki'],
                        'model.sample_time': 0.05}
        assert controller.alive(), controller.output()


@pytest.mark.ros
@pytest.mark.parametrize('make,params,code,message', [
    (lambda d: write(d / 'bad.yaml', dict(shipped(), poles=[1.2, 0.5])), [], 1,
     "fails the controller's validation: poles must each lie in (0, 1)"),
    (lambda d: write(d / 'typo.yaml', dict(shipped(), pols=[0.5, 0.5])), [], 1,
     "['pols'] are not controller parameters"),
    (lambda d: str(d / 'none.yaml'), [], 1, 'cannot read controller parameters'),
    (lambda d: shipped_path(), ['trajectory:=zigzag'], 2,
     "unknown trajectory 'zigzag': choose from steps, random_steps"),
    (lambda d: shipped_path(), ['poles_grid:=0'], 2, 'poles_grid must be at least 1'),
    (lambda d: shipped_path(), ['plant:=rig'], 2, "plant must be one of paper_rig, "
     "flexinol_ht, sublayer_ht, bias_spring, model, not 'rig'"),
    (lambda d: shipped_path(), ['max_overshoot:=-1.0'], 2, 'max_overshoot must be'),
    (lambda d: write(d / 'runaway.yaml', runaway()), ['poles_grid:=2', 'gains_grid:=1'], 1,
     'all 5 candidates were skipped'),          # 3 pole pairs, 1 pi, the start file
    (lambda d: shipped_path(), ['plant:=paper_rig', 'poles_grid:=2', 'gains_grid:=1',
                                'max_overshoot:=0.001'],
     1, 'no candidate meets the constraints'),
    (lambda d: shipped_path(), ['kinds:=[hysteresis]'], 1,
     "kinds: ['hysteresis'] cannot be candidates for a tvp file"),
    (lambda d: shipped_path(), ['kinds:=[pid]'], 2, "kinds must name controller kinds"),
    (lambda d: shipped_path(), ['gains_grid:=0'], 2, 'gains_grid must be 1 to 50 points'),
    (lambda d: write(d / 'pi.yaml', {'model.kind': 'pi', 'model.sample_time': 0.05,
                                     'kp': 0.1, 'ki': 0.1}), ['plant:=model'], 1,
     "plant:=model runs the params_file's own model, and a pi file has none"),
    (lambda d: shipped_path(), ['poles_grid:=2', 'apply_to:=/no/such_controller'], 1,
     'no parameter service /no/such_controller/set_parameters_atomically'),
])
def test_bad_input_is_refused_with_the_reason_and_writes_nothing(
        tmp_path, make, params, code, message):
    out = tmp_path / 'tuned.yaml'
    res = tune(f'params_file:={make(tmp_path)}', f'output:={out}', *params)
    assert res.returncode == code, res.stdout + res.stderr
    assert message in res.stderr and 'Traceback' not in res.stderr, res.stderr
    assert not out.exists()


@pytest.mark.ros
def test_an_existing_output_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / 'tuned.yaml'
    out.write_text('# mine\n')
    res = tune(f'params_file:={shipped_path()}', f'output:={out}', 'poles_grid:=2')
    assert res.returncode == 1 and 'exists (set overwrite:=true to replace it)' in res.stderr
    assert out.read_text() == '# mine\n'
    res = tune(f'params_file:={shipped_path()}', f'output:={out}', 'poles_grid:=2',
               'overwrite:=true')
    assert res.returncode == 0, res.stderr
    assert np.asarray(load_params_file(str(out))['poles']).shape == (2,)


def test_hold_current_swing_is_a_constraint_of_the_score():
    """A candidate whose current swings in a hold more than max_current_swing is infeasible."""
    t = [0.05 * k for k in range(400)]                 # two 10 s holds
    ref = [4.0 if x < 10.0 else 6.0 for x in t]
    cur = [0.3 if x < 10.0 else (0.1 if int(x / 0.5) % 2 else 0.4) for x in t]
    trace = Trace(t, ref, ref, cur)
    assert hold_current_swing(trace, 0.0) == pytest.approx(0.3)
    assert hold_current_swing(Trace(t, ref, ref, [0.3] * 400), 0.0) == 0.0
    free = SweepSetup(shipped(), 'paper_rig', trajectory_named('steps'))
    assert free.max_current_swing == 0.0 and validate_setup(free) is None
    capped = SweepSetup(shipped(), 'paper_rig', trajectory_named('steps'), max_current_swing=0.1)
    outcome, _ = run_candidate(capped, Candidate((0.05, 0.05), 0.0, False))
    assert outcome.ran and not outcome.feasible
    assert any(v.startswith('current swing in a hold ') for v in outcome.violations)
    outcome, _ = run_candidate(capped, Candidate((0.8, 0.8), 0.0, False))
    assert outcome.feasible, outcome.violations
    bad = SweepSetup(shipped(), 'paper_rig', trajectory_named('steps'), max_current_swing=-1.0)
    assert 'max_current_swing must be' in validate_setup(bad)


# --- fixed-gain pi candidates and the swing constraint (pure) --------------------------------
def test_the_pi_grid_spans_the_pi_kinds_own_tune_span_log_spaced():
    from sma_control.core.pi_control import PI
    rows = {r.name: r for r in PI.option_rows}
    for name in ('kp', 'ki'):
        lo, hi = rows[name].tune_span
        assert 0.0 < lo < hi <= rows[name].value_range[1]      # inside what the law accepts
        grid = gain_grid(name, 5)
        assert grid[0] == pytest.approx(lo) and grid[-1] == pytest.approx(hi)
        ratios = np.diff(np.log(grid))
        assert np.allclose(ratios, ratios[0]) and ratios[0] > 0.0   # evenly in log
        assert gain_grid(name, 1) == [pytest.approx(np.sqrt(lo * hi))]
    with pytest.raises(ValueError, match='at least 1 point'):
        gain_grid('kp', 0)
    todo = pi_candidates(3, [0.0, 0.05, 0.05])
    assert len(todo) == 2 * 9 and len(set(todo)) == len(todo)
    assert {c.gains for c in todo} == {(kp, ki) for kp in gain_grid('kp', 3)
                                       for ki in gain_grid('ki', 3)}
    c = todo[0]
    assert c.is_pi and c.poles == () and c.label().startswith('pi kp ')
    assert c.parameters() == {'model.kind': 'pi', 'kp': c.gains[0], 'ki': c.gains[1],
                              'error_deadband': 0.0, 'feedforward': False}


def test_kinds_choose_the_candidates_and_refuse_a_kind_tune_cannot_make():
    values = shipped()
    v = {'kinds': [], 'poles_grid': 3, 'gains_grid': 2, 'deadbands': [],
         'try_feedforward': False}
    start = start_candidate(values)
    both = make_candidates(v, values, start)
    assert sum(c.is_pi for c in both) == 4 and sum(not c.is_pi for c in both) == 6
    assert all(c.is_pi for c in make_candidates(dict(v, kinds=['pi']), values, start))
    assert not any(c.is_pi for c in make_candidates(dict(v, kinds=['tvp']), values, start))
    with pytest.raises(KindsError, match=r"\['hysteresis'\] cannot be candidates for a tvp"):
        make_candidates(dict(v, kinds=['hysteresis']), values, start)
    pi_file = {'model.kind': 'pi', 'model.sample_time': 0.05, 'kp': 0.1, 'ki': 0.1}
    own = start_candidate(pi_file)
    assert own.is_pi and own.gains == (0.1, 0.1)
    assert all(c.is_pi for c in make_candidates(v, pi_file, own))   # a pi file: no poles


def test_a_pi_candidate_runs_on_the_start_files_plant_and_is_written_as_a_whole_pi_file():
    from sma_loop.tune_cli import whole_law
    hysteresis = read_controller_file(model_file('hysteresis', 'flexinol_ht', {}))
    tvp = shipped()
    pi = Candidate((), 0.0, False, 'pi', (0.3, 0.3))
    for values, plant in ((tvp, 'model'), (tvp, 'paper_rig'), (hysteresis, 'model')):
        outcome, trace = run_candidate(SweepSetup(values, plant, trajectory_named('steps')), pi)
        assert outcome.ran, (plant, outcome.failure)
        assert outcome.score.iae < 100.0 and max(trace.current) <= 0.4
    chosen = chosen_parameters(pi, tvp)
    assert chosen['model.sample_time'] == 0.05                # a tvp file: the loop's period
    assert chosen_parameters(pi, dict(tvp, **{'model.sample_time': 0.02}))[
        'model.sample_time'] == 0.02
    for start in (tvp, hysteresis):
        written = whole_law(start, chosen)
        assert list(written)[0] == 'model.kind' and written['model.kind'] == 'pi'
        assert set(law_entries('pi')) <= set(written)
        others = set(law_entries(start['model.kind'])) - set(law_entries('pi'))
        assert not others & set(written), others & set(written)   # no other kind's law
        assert validate_parameters(written) is None
    with pytest.raises(ValueError, match='a pi file has none'):
        run_candidate(SweepSetup(dict(chosen, **{'model.sample_time': 0.05}), 'model',
                                 trajectory_named('steps')), pi)


def test_tune_holds_every_plant_to_max_current_swing_on_by_default():
    from sma_loop.tune_cli import _setup, SPECS
    spec = next(s for s in SPECS if s.name == 'max_current_swing')
    assert spec.default == 0.1
    v = {s.name: s.default for s in SPECS}
    for plant in ('model', 'paper_rig', 'flexinol_ht'):
        assert _setup(dict(v, plant=plant), shipped()).max_current_swing == 0.1
    # the hysteresis file on flexinol_ht: poles that hunt in the holds are infeasible
    setup = _setup(dict(v, plant='flexinol_ht'),
                   read_controller_file(model_file('hysteresis', 'flexinol_ht', {})))
    outcome, _ = run_candidate(setup, Candidate((0.01, 0.01), 0.0, True))
    assert outcome.ran and any(x.startswith('current swing in a hold ')
                               for x in outcome.violations), outcome.violations
