"""
Start-up parameter checks of the installed executables (real rcl argument parsing).

A ``-p`` override or a ``--params-file`` entry that rcl applies to the node
(its name, ``/**``, a matching wildcard) but that the node does not declare
is refused with the nearest declared name; entries for other nodes are not.
An integer given for a double parameter is that double.
"""
import importlib
import os
import subprocess
import sys

import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters

from ros_services import call_once, ParamClient
from sma_control.rosutil import cli, runner
from sma_control.rosutil.node_process import executable_path, NodeProcess, RosTestNode

pytestmark = pytest.mark.ros


def start(exe: str, *ros_args: str, timeout: float = 30.0, cwd=None):
    return subprocess.run([executable_path(exe), '--ros-args', *ros_args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize('exe, args, message', [
    ('controller', ['-p', 'pole:=[0.5, 0.5]'], "unknown parameter 'pole' (did you mean 'poles'?)"),
    ('controller', ['-p', 'max_curent:=0.3'],
     "unknown parameter 'max_curent' (did you mean 'max_current'?)"),
    ('hardware', ['-p', 'port:=/dev/ttyUSB0'],
     "unknown parameter 'port' (did you mean 'serial.port'?)"),
    ('sim_plant', ['-p', 'plant.diamter:=0.0002'],
     "unknown parameter 'plant.diamter' (did you mean 'plant.diameter'?)"),
    ('reference', ['-p', 'wave_form:=sine'],
     "unknown parameter 'wave_form' (did you mean 'waveform'?)"),
    ('identify', ['-p', 'bags:=/tmp/x'], "unknown parameter 'bags' (did you mean 'bag'?)"),
    ('demo', ['-p', 'quik:=true'], "unknown parameter 'quik' (did you mean 'quick'?)"),
])
def test_unknown_parameter_is_refused_with_the_nearest_name(exe, args, message, tmp_path):
    res = start(exe, *args, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert f'[{exe}] error: {message}' in res.stderr
    assert f"'{exe} --help' lists the parameters" in res.stderr
    assert 'Traceback' not in res.stderr
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize('exe', sorted(cli.console_scripts()))
def test_every_executable_refuses_an_undeclared_parameter(exe, tmp_path):
    # a node created without node_options() would never see the override
    res = start(exe, '-p', 'no_such_parameter:=1', cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert f"[{exe}] error: unknown parameter 'no_such_parameter'" in res.stderr, res.stderr
    assert os.listdir(tmp_path) == []


def test_excite_refuses_a_typo_before_creating_its_bag(tmp_path):
    res = start('excite', '-p', f'output:={tmp_path / "bag"}', '-p', 'sample:=10',
                cwd=tmp_path)
    assert res.returncode == 2
    assert "[excite] error: unknown parameter 'sample' (did you mean 'samples'?)" in res.stderr
    assert os.listdir(tmp_path) == []


def _params_file(tmp_path, text: str) -> str:
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize('key', ['/**', 'controller', '/controller', '/**/controller'])
def test_params_file_entry_for_this_node_is_checked(tmp_path, key):
    path = _params_file(tmp_path, f'{key}:\n  ros__parameters:\n    poles: [0.7, 0.7]\n'
                                  '    feed_forward: true\n')
    res = start('controller', '--params-file', path)
    assert res.returncode == 2
    assert "unknown parameter 'feed_forward' (did you mean 'feedforward'?)" in res.stderr


def test_params_file_entries_for_other_nodes_are_not_errors(tmp_path):
    path = _params_file(tmp_path, (
        '/**/controller:\n  ros__parameters:\n    poles: [0.7, 0.7]\n'
        'sim_plant:\n  ros__parameters:\n    preset: flexinol_ht\n'
        '/left_wire/controller:\n  ros__parameters:\n    no_such_thing: 1\n'))
    with NodeProcess('controller', ros_args=['--params-file', path]) as ctrl, \
            RosTestNode('probe') as ros:
        assert ParamClient(ros, '/controller').get_one('poles') == [0.7, 0.7], ctrl.output()
        assert ctrl.alive()


def test_broken_ros_arguments_are_one_error_line(tmp_path):
    res = start('controller', '-p', 'poles')
    assert res.returncode == 2
    assert "[controller] error: invalid ROS arguments: failed to initialize rcl: " \
           "Couldn't parse parameter override rule: '-p poles'" in res.stderr
    assert 'Traceback' not in res.stderr and '.c:' not in res.stderr.split('error:')[1]
    # the one line only: not rcl's own '[ERROR] [rcl]: Failed to parse global arguments'
    assert res.stderr.startswith('[controller] error: invalid ROS arguments'), res.stderr
    assert 'Failed to parse global arguments' not in res.stderr + res.stdout
    res = start('controller', '--params-file', str(tmp_path / 'missing.yaml'))
    assert res.returncode == 2 and "Couldn't parse params file" in res.stderr


def test_the_executor_is_the_nodes_own_unless_the_environment_names_one(monkeypatch):
    monkeypatch.delenv(runner.EXECUTOR_ENV, raising=False)
    # the per-sample nodes' own is the single-threaded one (docs/reliability.md, the soak)
    assert runner.executor_name(runner.PER_SAMPLE_EXECUTOR) == 'single'
    assert runner.executor_name('events') == 'events'
    assert runner.executor_name() == 'single'
    monkeypatch.setenv(runner.EXECUTOR_ENV, 'events')
    assert runner.executor_name(runner.PER_SAMPLE_EXECUTOR) == 'events'
    monkeypatch.setenv(runner.EXECUTOR_ENV, 'single')
    assert runner.executor_name('events') == 'single'
    monkeypatch.setenv(runner.EXECUTOR_ENV, '')
    assert runner.executor_name('events') == 'events'


@pytest.mark.parametrize('exe', ['controller', 'sim_plant', 'reference'])
def test_an_unknown_executor_is_one_error_line(exe):
    env = dict(os.environ, SMA_EXECUTOR='fast')
    res = subprocess.run([executable_path(exe)], env=env, capture_output=True, text=True,
                         timeout=30.0)
    assert res.returncode == 2
    assert res.stderr.strip() == (f"[{exe}] error: SMA_EXECUTOR must be one of single, "
                                  "events, not 'fast'"), res.stderr


def test_integers_for_doubles_are_taken_as_doubles():
    with NodeProcess('controller', ros_args=['-p', 'force_timeout:=2', '-p', 'poles:=[0, 1]',
                                             '-p', 'model.a1:=[-1]']) as bad, \
            NodeProcess('reference', ros_args=['-p', 'offset:=7', '-p', 'levels:=[4, 6]',
                                               '-r', '__ns:=/ints']) as ref, \
            RosTestNode('probe') as ros:
        bad.proc.wait(30)
        # converted, then validated like any double: poles must lie in (0, 1)
        assert bad.proc.returncode == 2
        assert 'poles must each lie in (0, 1)' in bad.output()
        params = ParamClient(ros, '/ints/reference')
        values = params.get(['offset', 'levels'])
        assert values['offset'] == 7.0 and isinstance(values['offset'], float), ref.output()
        assert values['levels'] == [4.0, 6.0] and isinstance(values['levels'][0], float)
        # at run time rclpy refuses the integer before the node sees it (docs/cli.md)
        assert params.set_one('offset', 8).reason == \
            "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.INTEGER'"
        assert params.set_one('offset', 8.0).successful


def test_the_emulators_printed_parameters_start_hardware(tmp_path):
    """Paste what ``python -m sma_hw.emulator`` prints: hardware starts with those values."""
    emu = subprocess.Popen([sys.executable, '-m', 'sma_hw.emulator'], stdout=subprocess.PIPE,
                           text=True)
    try:
        emu.stdout.readline()
        line = emu.stdout.readline()
        assert line.startswith('  hardware parameters: -p driver:=serial'), line
        args = line.split(':', 1)[1].split()
        assert '-p' in args and 'current_gain:=8190.0' in args
        with NodeProcess('hardware', ros_args=args) as hw, RosTestNode('probe') as ros:
            values = ParamClient(ros, '/hardware').get(['current_gain', 'force_offset',
                                                        'serial.port'])
            assert values['current_gain'] == 8190.0, hw.output()
            assert values['force_offset'] == 1000.0
            assert values['serial.port'].startswith('/dev/')
    finally:
        emu.terminate()
        emu.wait(10)


#: how ros2cli's ``ros2 param describe`` names each rcl_interfaces ParameterType
DESCRIBE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'boolean', ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
}


@pytest.mark.parametrize('exe', ['controller', 'sim_plant', 'reference'])
def test_help_type_names_are_those_of_ros2_param_describe(exe):
    module = importlib.import_module(cli.console_scripts()[exe].split(':')[0])
    _, specs = cli.module_convention(module)
    names = [s.name for s in specs]
    with NodeProcess(exe, ros_args=['-r', f'__ns:=/describe_{exe}']) as proc, \
            RosTestNode('probe') as ros:
        reply = call_once(ros, DescribeParameters, f'/describe_{exe}/{exe}/describe_parameters',
                          DescribeParameters.Request(names=names))
        assert len(reply.descriptors) == len(names), proc.output()
    described = {d.name: DESCRIBE_NAMES[d.type] for d in reply.descriptors}
    assert described == {s.name: cli.type_name(s) for s in specs}
