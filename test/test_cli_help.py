"""
``<exe> -h`` and ``<exe> --help`` of every installed executable.

Each must print its purpose and every parameter its node declares (type,
default, unit) from the module's own ``SPECS``, and exit 0 quickly without
starting ROS: no rclpy.init (which would create a log file in
``ROS_LOG_DIR``), so no node, no publisher, and no file in the working
directory.  Executables are found in the installed package's console
scripts, so one added to setup.py is checked too.
"""
import importlib
import os
import re
import subprocess

import pytest

from sma_control.rosutil.node_process import executable_path
from sma_control.rosutil import cli

SCRIPTS = cli.console_scripts()
#: the before-stop hook's limit for one --help
HELP_TIMEOUT = 6.0
#: 'N: ...' or '... [Hz]': a unit written into a description instead of ``unit``
UNIT_IN_TEXT = re.compile(r'^(N|A|s|Hz|V): |\[(N|A|s|Hz|V|m|Pa|baud|bits?)\]')


def _setup_py_scripts():
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(here, 'setup.py')) as f:
        text = f.read()
    return dict(re.findall(r"'(\w+) = ([\w.]+:\w+)'", text))


def test_the_installed_executables_are_those_of_setup_py():
    assert SCRIPTS == _setup_py_scripts()
    assert {'controller', 'sim_plant', 'hardware', 'reference', 'excite', 'identify',
            'demo'} <= set(SCRIPTS)


@pytest.mark.parametrize('flag', ['-h', '--help'])
@pytest.mark.parametrize('exe', sorted(SCRIPTS))
def test_help_prints_every_parameter_and_starts_nothing(exe, flag, tmp_path):
    scratch, logs = tmp_path / 'scratch', tmp_path / 'ros_log'
    scratch.mkdir()
    env = dict(os.environ, ROS_LOG_DIR=str(logs))
    res = subprocess.run([executable_path(exe), flag], cwd=scratch, env=env,
                         capture_output=True, text=True, timeout=HELP_TIMEOUT)
    assert res.returncode == 0, res.stderr
    module = importlib.import_module(SCRIPTS[exe].split(':')[0])
    purpose, specs = cli.module_convention(module)
    out = res.stdout
    assert out.startswith(f'{exe}: ') and f'usage: ros2 run sma_control {exe}' in out
    assert ' '.join(out.split()).count(' '.join(purpose.split()[:8])) == 1
    for spec in specs:
        unit = f' [{spec.unit}]' if spec.unit else ''
        line = f'  {spec.name}: {cli.type_name(spec)} = {cli.default_text(spec)}{unit}\n'
        assert line in out, line
    assert os.listdir(scratch) == [], 'help wrote into the working directory'
    assert not logs.exists(), 'help initialised ROS (rcl created its log file)'
    assert res.stderr == ''


def test_help_text_shows_type_default_unit_and_notes():
    from sma_control.nodes import controller_node
    text = cli.format_help('controller', controller_node.PURPOSE, controller_node.SPECS)
    assert '  force_timeout: double = 0.5 [s]\n' in text
    assert '  poles: double array = [0.8, 0.8]\n' in text
    assert '  feedforward: boolean = false\n' in text
    flat = ' '.join(text.split())
    assert 'range 0.0 to 10.0; read-only: set at start' in flat
    assert 'allowed: current | current_squared' in flat


def test_every_executable_module_defines_purpose_and_specs_with_known_types():
    for target in SCRIPTS.values():
        module = importlib.import_module(target.split(':')[0])
        purpose, specs = cli.module_convention(module)
        assert len(purpose.split()) >= 10
        names = [s.name for s in specs]
        assert len(names) == len(set(names)), f'{module.__name__}: duplicate names'
        for spec in specs:
            assert cli.type_name(spec)
            assert spec.description.strip(), spec.name
            assert not UNIT_IN_TEXT.search(spec.description), \
                f'{spec.name}: put the unit in unit=, not in the description'


def test_a_module_without_the_convention_is_refused_when_main_is_made():
    import types
    from sma_control.rosutil.runner import main_for
    module = types.ModuleType('sma_no_convention')
    exec('class Factory:\n    pass\n', module.__dict__)
    module.Factory.__module__ = module.__name__
    import sys
    sys.modules[module.__name__] = module
    try:
        with pytest.raises(TypeError, match='must define PURPOSE and SPECS'):
            main_for(module.Factory)
    finally:
        del sys.modules[module.__name__]


def test_executable_name_and_error_prefix(capsys):
    assert cli.executable_name(['/opt/ros/lib/sma_control/excite', '--ros-args']) == 'excite'
    cli.print_error('output folder /x does not exist', 'identify')
    assert capsys.readouterr().err == '[identify] error: output folder /x does not exist\n'
