"""The installed ``identify`` executable: outputs, refusals, and pushing to a controller."""
import json
import os
import subprocess
import time

import pytest
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import SetParametersResult

from bag_factory import write_project_bag
from ros_services import ParamClient
from sma_control.rosutil.node_process import NodeProcess, RosTestNode, executable_path
from sma_control.core.parameters import law_entries, load_params_file

pytestmark = pytest.mark.ros
MODEL_KEYS = ('model.b1', 'model.a1', 'model.force_offset', 'model.force_scale',
              'model.current_offset', 'model.current_scale', 'model.input')


def identify(*params: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    cmd = [executable_path('identify'), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_project_bag(tmp_path_factory.mktemp('bags') / 'rig', n=600)


def test_identify_writes_params_file_summary_and_plots(bag, tmp_path):
    out, rep = tmp_path / 'model.yaml', tmp_path / 'report'
    res = identify(f'bag:={bag}', f'output:={out}', f'report:={rep}', 'input:=current',
                   'model:=tvp')
    assert res.returncode == 0, res.stderr
    assert 'Rank  n  m  d       YIC   R_T^2' in res.stdout
    assert 'TVP: a1(chi)' in res.stdout and '(one step ahead)' in res.stdout
    values = load_params_file(str(out))
    assert set(MODEL_KEYS) <= set(values) and values['poles'] == [0.8, 0.8]
    assert values['model.input'] == 'current'
    assert all(isinstance(values[k], float) for k in MODEL_KEYS if k not in (
        'model.a1', 'model.input'))
    text = out.read_text()
    assert 'sampling time 0.05 s (20 Hz)' in text and str(bag) in text
    summary = json.loads((rep / 'summary.json').read_text())
    fit = summary['inputs']['current']
    assert len(fit['table']) == 27 and fit['table'][0]['rank'] == 1
    assert values['model.a1'] == pytest.approx(fit['tvp']['a1'])
    assert values['model.b1'] == pytest.approx(fit['tvp']['b1'])
    assert summary['rate_hz'] == pytest.approx(20.0)
    assert set(summary['inputs']) == {'current', 'current_squared'}
    for name in ('data.png', 'fit.png', 'a1_chi.png'):
        assert (rep / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert (rep / 'sdp_a1.csv').read_text().startswith('chi,a1,se,count')


def test_linear_model_file(bag, tmp_path):
    out = tmp_path / 'linear.yaml'
    res = identify(f'bag:={bag}', f'output:={out}', 'model:=linear', 'input:=current')
    assert res.returncode == 0, res.stderr
    assert len(load_params_file(str(out))['model.a1']) == 1


def test_comment_heads_the_file_and_it_still_loads(bag, tmp_path):
    out = tmp_path / 'model.yaml'
    res = identify(f'bag:={bag}', f'output:={out}', 'comment:=left wire (0.15 mm), rig 2')
    assert res.returncode == 0, res.stderr
    assert out.read_text().startswith('# left wire (0.15 mm), rig 2\n# Controller parameters')
    assert set(MODEL_KEYS) <= set(load_params_file(str(out)))


def test_existing_output_refused_and_nothing_written(bag, tmp_path):
    out, rep = tmp_path / 'model.yaml', tmp_path / 'report'
    out.write_text('keep')
    res = identify(f'bag:={bag}', f'output:={out}', f'report:={rep}')
    assert res.returncode == 1
    assert 'exists (set overwrite:=true' in res.stderr
    assert out.read_text() == 'keep' and not rep.exists()
    res = identify(f'bag:={bag}', f'output:={out}', 'overwrite:=true')
    assert res.returncode == 0 and out.read_text() != 'keep'


@pytest.mark.parametrize('params, code, message', [
    (['force_topic:=wrench'], 1, "force topic 'wrench' not in the bag; topics in the bag: "
                                 '/current (std_msgs/msg/Float64, 600 messages), /force'),
    (['bag:=/nonexistent/bag'], 1, 'bag not found: /nonexistent/bag'),
    (['input:=voltage'], 2, 'input must be one of'),
    (['structure_min:=[2,1,1]', 'structure_max:=[1,1,1]'], 2, 'exceeds structure_max'),
    (['poles:=[0.8, 1.2]'], 2, 'poles must each lie in (0, 1)'),
    (['comment:="one\\ntwo"'], 2, 'comment must be a single line'),
])
def test_errors_exit_nonzero_with_reason_and_write_nothing(bag, tmp_path, params, code,
                                                           message):
    out = tmp_path / 'model.yaml'
    res = identify(f'bag:={bag}', f'output:={out}', *params)
    assert res.returncode == code, res.stderr
    assert message in res.stderr
    assert not out.exists()


def test_bag_is_required():
    res = identify()
    assert res.returncode == 2 and 'bag is required' in res.stderr


def test_apply_to_running_controller(bag, tmp_path):
    out = tmp_path / 'model.yaml'
    with NodeProcess('controller') as ctrl, RosTestNode('probe') as ros:
        params = ParamClient(ros, '/controller')
        assert params.ready(), ctrl.output()
        res = identify(f'bag:={bag}', f'output:={out}', 'apply_to:=controller',
                       'input:=current')
        assert res.returncode == 0, res.stderr + ctrl.output()
        assert 'applied 9 model parameters to controller atomically' in res.stdout
        assert ros.spin_until(lambda: '[controller]: model changed (model.b1, model.a1' in
                              ctrl.output(), 5.0), ctrl.output()
        got = params.get(MODEL_KEYS)
    written = load_params_file(str(out))
    assert got['model.b1'] == pytest.approx(written['model.b1'])
    assert got['model.a1'] == pytest.approx(written['model.a1'])
    assert got['model.input'] == written['model.input']


def test_apply_to_a_hysteresis_controller_pushes_the_whole_tvp_law(bag, tmp_path):
    """From hysteresis to tvp: feedforward (on for hysteresis) is pushed off with the model."""
    out = tmp_path / 'model.yaml'
    start = os.path.join(get_package_share_directory('sma_control'), 'config',
                         'sim_hysteresis.yaml')
    with NodeProcess('controller', ros_args=['--params-file', start]) as ctrl, \
            RosTestNode('probe') as ros:
        params = ParamClient(ros, '/controller')
        assert params.ready(), ctrl.output()
        before = params.get(['model.kind', 'feedforward'])
        assert before == {'model.kind': 'hysteresis', 'feedforward': True}
        res = identify(f'bag:={bag}', f'output:={out}', 'apply_to:=controller',
                       'model:=tvp', 'input:=current')
        assert res.returncode == 0, res.stderr + ctrl.output()
        names = [n for n in law_entries('tvp') if n != 'poles']   # the poles stay the user's
        got = params.get(names)
    written = load_params_file(str(out))
    assert list(written)[0] == 'model.kind' and set(names) <= set(written)
    assert got['model.kind'] == 'tvp' and got['feedforward'] is False
    assert got == {n: written[n] for n in names}


def test_apply_to_refused_changes_nothing(bag, tmp_path):
    """A controller that refuses: identify reports it and exits 1; all or none."""
    with RosTestNode('controller') as ros:
        before = {'model.kind': 'tvp', 'model.b1': 1.0, 'model.a1': [-0.5],
                  'model.force_offset': 0.0,
                  'model.force_scale': 1.0, 'model.current_offset': 0.0,
                  'model.current_scale': 1.0, 'model.input': 'current',
                  'feedforward': False}
        ros.node.declare_parameters('', list(before.items()))
        ros.node.add_on_set_parameters_callback(
            lambda params: SetParametersResult(successful=False, reason='test says no'))
        proc = subprocess.Popen(
            [executable_path('identify'), '--ros-args', '-p', f'bag:={bag}',
             '-p', 'apply_to:=/controller'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True)
        ros.spin_until(lambda: proc.poll() is not None, 60.0)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 1
        assert 'refused the model (test says no); none of its parameters changed' in err
        for name, value in before.items():
            got = ros.node.get_parameter(name).value
            assert (list(got) if isinstance(value, list) else got) == value


def test_apply_to_missing_controller_fails_fast_and_writes_nothing(bag, tmp_path):
    out = tmp_path / 'model.yaml'
    start = time.monotonic()
    res = identify(f'bag:={bag}', f'output:={out}', 'apply_to:=/no/such_controller')
    assert res.returncode == 1
    assert 'no parameter service /no/such_controller/set_parameters_atomically' in res.stderr
    assert not os.path.exists(out) and time.monotonic() - start < 30
