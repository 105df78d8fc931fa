"""Result files: the checks before the work, all-or-nothing placement, umask modes."""
import errno
import os
import stat
from types import SimpleNamespace

import pytest

from sma_control.ident.pipeline import Identification, Options
from sma_control import output_files
from sma_control.output_files import check_outputs, NewFiles, OutputError


def test_all_files_placed_with_the_umask_mode(tmp_path):
    old = os.umask(0o027)
    try:
        with NewFiles() as files:
            files.text(str(tmp_path / 'model.yaml'), 'a: 1\n')
            staging = files.folder(str(tmp_path / 'new' / 'rep'), ['summary.json'])
            with open(os.path.join(staging, 'summary.json'), 'w') as f:
                f.write('{}')
            placed = files.commit()
    finally:
        os.umask(old)
    assert sorted(placed) == [str(tmp_path / 'model.yaml'),
                              str(tmp_path / 'new' / 'rep' / 'summary.json')]
    assert (tmp_path / 'model.yaml').read_text() == 'a: 1\n'
    for path in (tmp_path / 'model.yaml', tmp_path / 'new' / 'rep' / 'summary.json'):
        assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert sorted(os.listdir(tmp_path)) == ['model.yaml', 'new']
    assert os.listdir(tmp_path / 'new' / 'rep') == ['summary.json']


def test_a_name_taken_meanwhile_undoes_every_placement(tmp_path):
    out, rep = tmp_path / 'model.yaml', tmp_path / 'rep'
    with NewFiles() as files:
        files.text(str(out), 'ours')
        staging = files.folder(str(rep), ['a.csv', 'b.csv'])
        for name in ('a.csv', 'b.csv'):
            (tmp_path / 'rep' / os.path.basename(staging) / name).write_text('ours')
        (rep / 'b.csv').write_text('theirs')          # appears while we work
        with pytest.raises(OutputError, match='b.csv appeared while the results were '
                                              'computed .*nothing was written'):
            files.commit()
    assert not out.exists() and not (rep / 'a.csv').exists()
    assert (rep / 'b.csv').read_text() == 'theirs'
    assert os.listdir(rep) == ['b.csv']                # staging removed, folder kept (not ours)


def test_nothing_committed_leaves_no_trace(tmp_path):
    with NewFiles() as files:
        files.text(str(tmp_path / 'x.yaml'), 'x')
        files.folder(str(tmp_path / 'deep' / 'rep'), ['s.json'])
    assert os.listdir(tmp_path) == []                  # folders made for it removed too


def test_overwrite_replaces(tmp_path):
    (tmp_path / 'x.yaml').write_text('old')
    with NewFiles(overwrite=True) as files:
        files.text(str(tmp_path / 'x.yaml'), 'new')
        files.commit()
    assert (tmp_path / 'x.yaml').read_text() == 'new'
    assert os.listdir(tmp_path) == ['x.yaml']


def test_without_hard_links_an_exclusive_create_still_never_clobbers(tmp_path, monkeypatch):
    def no_link(src, dst):
        raise OSError(errno.EPERM, 'Operation not permitted')
    monkeypatch.setattr(output_files.os, 'link', no_link)
    with NewFiles() as files:
        files.text(str(tmp_path / 'x.yaml'), 'ours')
        files.commit()
    assert (tmp_path / 'x.yaml').read_text() == 'ours'
    with NewFiles() as files:
        files.text(str(tmp_path / 'x.yaml'), 'again')
        with pytest.raises(OutputError, match='appeared'):
            files.commit()
    assert (tmp_path / 'x.yaml').read_text() == 'ours'
    assert os.listdir(tmp_path) == ['x.yaml']


@pytest.mark.parametrize('output, report, message', [
    ('w/x', 'w/x', 'output and report are the same path'),
    ('w/rep/summary.json', 'w/rep', 'is the file summary.json of report folder'),
    ('w/m.yaml', 'w/m.yaml/rep', 'lies inside output'),
    ('w/none/m.yaml', '', 'folder .*/w/none does not exist'),
    ('w', '', 'is a folder, not a file'),
    ('w/taken', '', r'exists \(set overwrite:=true'),
    ('', 'w/taken', 'exists and is not a folder'),
    ('', 'w/taken/rep', 'cannot create it, .*/w/taken is not a folder'),
])
def test_checks(tmp_path, monkeypatch, output, report, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'w').mkdir()
    (tmp_path / 'w' / 'taken').write_text('keep')
    with pytest.raises(OutputError, match=message):
        check_outputs(output, report, ['summary.json'], overwrite=False)


def test_an_output_in_the_report_folder_to_be_made_is_fine(tmp_path):
    check_outputs(str(tmp_path / 'rep' / 'model.yaml'), str(tmp_path / 'rep'),
                  ['summary.json'], overwrite=False)
    assert os.listdir(tmp_path) == []


def _ident(r_current: float, r_squared: float, chosen: str, input_: str = 'auto'):
    fits = {'current': SimpleNamespace(tvp_rt2_sim=r_current),
            'current_squared': SimpleNamespace(tvp_rt2_sim=r_squared)}
    return Identification(fits=fits, chosen=chosen, period=0.05, samples=100,
                          options=Options(input=input_))


def test_auto_input_choice_says_how_much_and_when_it_cannot_tell():
    close = _ident(0.98566, 0.98567, 'current_squared').input_choice()
    assert close.startswith('input:=auto picked current_squared: TVP R_T^2 0.985670 against '
                            '0.985660 for current (simulation), better by 1e-05')
    assert 'indistinguishable on this data' in close
    clear = _ident(0.80, 0.95, 'current_squared').input_choice()
    assert 'better by 0.15' in clear and 'indistinguishable' not in clear
    assert 'diverges' in _ident(float('nan'), 0.9, 'current_squared').input_choice()
    assert _ident(0.8, 0.9, 'current', input_='current').input_choice() is None
