"""
The installed ``controller`` with a ``model.kind: pi`` file, over real DDS.

Every command is checked against :class:`FixedPI` fed the same samples, the
kind is switched to pi at run time (bumpless, as one atomic set), and a pi
file the node must refuse at start is refused with its reason.
"""
import pytest

from sma_control.core.parameters import config_from_parameters, read_controller_file
from sma_control.core.pi_control import FixedPI
from sma_control.ident.param_file import params_text
from sma_control.rosutil.node_process import NodeProcess, RosTestNode

from test_controller_node import Loop, TIMEOUT  # noqa: I100 - test helpers

pytestmark = pytest.mark.ros

PI_FILE = {'model.kind': 'pi', 'kp': 0.02, 'ki': 0.05, 'model.sample_time': 0.05,
           'feedforward': False}


def write_params(path, params) -> str:
    path.write_text(params_text(params, ['pi file for a test']))
    return str(path)


def test_the_node_runs_the_pi_law_of_its_file(tmp_path):
    path = write_params(tmp_path / 'pi.yaml', PI_FILE)
    with RosTestNode() as ros, NodeProcess('controller', ros_args=['--params-file', path]):
        loop = Loop(ros, period=0.05)
        loop.wait_connected()
        core = FixedPI(config_from_parameters(read_controller_file(path, check=True)))
        loop.reference(6.0)
        for force in (5.0, 5.2, 5.5, 5.4, 5.9, 6.1):
            state = loop.force(force)
            expect = core.step(force, 6.0)
            assert state['command'] == pytest.approx(expect.command, abs=1e-12)
            assert (state['kp'], state['ki']) == (0.02, 0.05)
        assert loop.commands[-1] == pytest.approx(core.command, abs=1e-12)
        assert loop.labels.split(',')[8] == 'command'


def test_a_switch_to_pi_at_run_time_continues_from_the_command():
    with RosTestNode() as ros, NodeProcess('controller'):
        loop = Loop(ros, period=0.05)
        loop.wait_connected()
        loop.reference(6.0)
        for _ in range(3):
            before = loop.force(5.9)['command']
        results = loop.set(atomic=True, **{k.replace('.', '__'): v for k, v in PI_FILE.items()})
        assert all(r.successful for r in results), [r.reason for r in results]
        after = loop.force(5.9)['command']     # same error: only ki Ts e is added
        assert after == pytest.approx(before + 0.05 * 0.05 * 0.1, abs=1e-9)


def test_a_pi_file_without_gains_is_refused_at_start(tmp_path):
    path = write_params(tmp_path / 'pi.yaml', {**PI_FILE, 'kp': 0.0, 'ki': 0.0})
    with NodeProcess('controller', ros_args=['--params-file', path]) as proc:
        proc.proc.wait(TIMEOUT)
        assert proc.proc.returncode not in (0, None)
        out = proc.output()
    assert 'invalid parameters: model.kind is pi but kp and ki are both 0' in out, out
