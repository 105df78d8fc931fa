"""
The installed ``identify`` and its output paths: checked first, never clobbered, umask modes.

Every path problem must be reported before the bag is read (the bag given
here does not even exist, so a later check would say "bag not found"),
with exit status 1 and nothing written.  A file that appears at the output
while identify works is not replaced.
"""
import os
import stat
import subprocess

import pytest

from bag_factory import write_project_bag
from sma_control.ident.report import report_names
from sma_control.rosutil.node_process import executable_path, RosTestNode

#: the report of the default model (tvp): the TVP pipeline's files, no hysteresis plots
FILES = tuple(report_names(tvp=True, hysteresis=False))

pytestmark = pytest.mark.ros
MISSING_BAG = '/nonexistent/bag'


def identify(*params: str, umask=None, timeout: float = 90.0):
    cmd = [executable_path('identify'), '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          preexec_fn=None if umask is None else (lambda: os.umask(umask)))


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_project_bag(tmp_path_factory.mktemp('bags') / 'rig', n=600)


def _unwritable(tmp_path):
    """Return a folder this process cannot create files in (root ignores modes: /sys)."""
    if os.geteuid() == 0:
        return '/sys'
    folder = tmp_path / 'read_only'
    folder.mkdir()
    folder.chmod(0o555)
    return str(folder)


def _tree(root):
    return sorted(os.path.relpath(os.path.join(d, f), root)
                  for d, dirs, files in os.walk(root) for f in files + dirs)


@pytest.mark.parametrize('case', ['missing_folder', 'unwritable', 'report_unwritable',
                                  'same_path', 'output_is_a_report_file', 'report_in_output',
                                  'report_is_a_file'])
def test_output_paths_are_refused_before_the_bag_is_read(tmp_path, case):
    (tmp_path / 'work').mkdir()
    w = tmp_path / 'work'
    (w / 'a_file').write_text('keep')
    params, message = {
        'missing_folder': ([f'output:={w}/nope/model.yaml'],
                           f'output {w}/nope/model.yaml: folder {w}/nope does not exist '
                           '(create it first)'),
        'unwritable': ([f'output:={_unwritable(tmp_path)}/model.yaml'],
                       f'output {_unwritable(tmp_path)}/model.yaml: cannot write in folder '
                       f'{_unwritable(tmp_path)} ('),
        'report_unwritable': ([f'report:={_unwritable(tmp_path)}/rep/x'],
                              f'report {_unwritable(tmp_path)}/rep/x: cannot create it in '
                              f'{_unwritable(tmp_path)}'),
        'same_path': ([f'output:={w}/x', f'report:={w}/x'],
                      f'output and report are the same path {w}/x'),
        'output_is_a_report_file': ([f'output:={w}/rep/summary.json', f'report:={w}/rep'],
                                    f'output {w}/rep/summary.json is the file summary.json of '
                                    f'report folder {w}/rep'),
        'report_in_output': ([f'output:={w}/model.yaml', f'report:={w}/model.yaml/rep'],
                             f'report {w}/model.yaml/rep lies inside output {w}/model.yaml'),
        'report_is_a_file': ([f'report:={w}/a_file'], f'report {w}/a_file exists and is not a '
                                                      'folder'),
    }[case]
    before = _tree(tmp_path)
    res = identify(f'bag:={MISSING_BAG}', *params)
    assert res.returncode == 1, res.stdout + res.stderr
    assert f'[identify] error: {message}' in res.stderr
    assert 'bag not found' not in res.stderr and 'Traceback' not in res.stderr
    assert _tree(tmp_path) == before
    assert (w / 'a_file').read_text() == 'keep'


def test_output_next_to_the_report_files_is_fine(bag, tmp_path):
    rep = tmp_path / 'rep'
    res = identify(f'bag:={bag}', f'output:={rep}/model.yaml', f'report:={rep}',
                   'input:=current', 'model:=tvp')
    assert res.returncode == 0, res.stderr
    assert sorted(os.listdir(rep)) == sorted(('model.yaml',) + FILES)


@pytest.mark.parametrize('umask, mode', [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_follow_the_umask(bag, tmp_path, umask, mode):
    out, rep = tmp_path / 'model.yaml', tmp_path / 'a' / 'rep'
    res = identify(f'bag:={bag}', f'output:={out}', f'report:={rep}', 'input:=current',
                   'model:=tvp', umask=umask)
    assert res.returncode == 0, res.stderr
    for path in [out] + [rep / name for name in FILES]:
        assert stat.S_IMODE(path.stat().st_mode) == mode, path
    assert stat.S_IMODE(rep.stat().st_mode) == 0o777 & ~umask
    assert sorted(os.listdir(rep)) == sorted(FILES)     # no temporary left
    assert [p for p in os.listdir(tmp_path) if p.startswith('.')] == []


def test_a_file_that_appears_during_the_work_is_not_replaced(bag, tmp_path):
    """
    Make the file appear while identify waits for apply_to's service, after its checks.

    The test's own "controller" offers that service only after a file has
    taken the output's name, so the file certainly appears after the checks.
    """
    out, rep = tmp_path / 'model.yaml', tmp_path / 'rep'
    with RosTestNode('watcher') as ros:
        proc = subprocess.Popen(
            [executable_path('identify'), '--ros-args', '-p', f'bag:={bag}',
             '-p', f'output:={out}', '-p', f'report:={rep}', '-p', 'input:=current',
             '-p', 'apply_to:=/controller'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        service = '/controller/set_parameters_atomically'
        assert ros.spin_until(lambda: ros.node.count_clients(service) > 0, 30.0)
        out.write_text('theirs')
        with RosTestNode('controller') as ctrl:          # its parameter service appears
            assert ctrl.spin_until(lambda: proc.poll() is not None, 90.0)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 1, err
    assert f'[identify] error: {out} appeared while the results were computed' in err
    assert 'not replaced, and nothing was written' in err
    assert out.read_text() == 'theirs'
    assert not rep.exists()
    assert sorted(os.listdir(tmp_path)) == ['model.yaml']


def test_auto_input_says_which_and_by_how_much(bag, tmp_path):
    out = tmp_path / 'model.yaml'
    res = identify(f'bag:={bag}', f'output:={out}')
    assert res.returncode == 0, res.stderr
    line = [ln for ln in res.stdout.splitlines() if ln.startswith('input:=auto picked')]
    assert len(line) == 1, res.stdout
    assert ' against ' in line[0] and 'better by' in line[0]
    assert f'# {line[0]}' in out.read_text()


def test_topics_named_without_a_leading_slash(tmp_path):
    bag = write_project_bag(tmp_path / 'relative', n=600, force_topic='force',
                            current_topic='current')
    out = tmp_path / 'model.yaml'
    res = identify(f'bag:={bag}', f'output:={out}', 'input:=current')
    assert res.returncode == 0, res.stderr
    assert 'topics: force (force), current (current)' in out.read_text()
    res = identify(f'bag:={bag}', 'force_topic:=wrench')
    assert res.returncode == 1
    assert ("force topic 'wrench' not in the bag; topics in the bag: current "
            '(std_msgs/msg/Float64, 600 messages), force') in res.stderr
