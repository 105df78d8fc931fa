"""
Result files a tool writes: checked before the work, never clobbered, with the user's umask.

A tool that works for minutes (``identify`` on a long bag) must not find out
at the end that it cannot write, nor replace a file that someone else
created in the meantime.  So:

* ``check_outputs`` (``check_file``, ``check_folder``) looks at every output
  path before any work: the folder exists (or can be created) and accepts a
  file, the name is free unless overwriting is asked for, and an output file
  and a report folder are not the same path nor point into each other
  (``check_apart``);
* ``NewFiles`` writes every result under a temporary name next to its final
  one and then gives all of them their final names at once: each is
  hard-linked (fails if the name exists: no check-then-write race) and the
  temporary name removed, and if one name is taken, the ones already placed
  are removed again, so either every file is written or none.  With
  ``overwrite`` the names are replaced atomically instead.

Files are created with mode 0666 minus the umask, as ``open`` does (0644
under the usual 022), not the 0600 of ``tempfile``.  No ROS imports here.
"""
import errno
import os
import shutil
import tempfile
from typing import Iterable, List, Optional, Tuple

#: errors of os.link on a filesystem without hard links (FAT, some network mounts)
_NO_HARD_LINKS = {errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK}


class OutputError(RuntimeError):
    """An output path cannot be used; the message says which and why."""


def _probe(folder: str) -> Optional[str]:
    """Return why ``folder`` accepts no new file, or None (tries one, unnamed where possible)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def check_outputs(output: str, report: str, names: Iterable[str], overwrite: bool) -> None:
    """
    Check an output file and a report folder of ``names`` ('' = not written).

    Raise OutputError naming the first problem.  The output may lie in the
    report folder (under a name that is not one of the report's), which is
    then created for both.
    """
    names = list(names)
    if output and report:
        check_apart(output, report, names)
    if report:
        check_folder(report, names, overwrite)
    if output:
        in_report = bool(report) and (os.path.realpath(os.path.dirname(os.path.abspath(output)))
                                      == os.path.realpath(report))
        check_file(output, overwrite, folder_made=in_report)


def check_file(path: str, overwrite: bool, what: str = 'output',
               folder_made: bool = False) -> None:
    """
    Raise OutputError unless a file can be written at ``path``.

    Its folder must exist and accept files, unless ``folder_made`` (it is
    created for the results, and checked as such).
    """
    if os.path.isdir(path):
        raise OutputError(f'{what} {path} is a folder, not a file')
    if os.path.lexists(path) and not overwrite:
        raise OutputError(f'{what} {path} exists (set overwrite:=true to replace it)')
    if folder_made:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise OutputError(f'{what} {path}: folder {folder} does not exist (create it first)')
    problem = _probe(folder)
    if problem:
        raise OutputError(f'{what} {path}: cannot write in folder {folder} ({problem})')


def check_folder(folder: str, names: Iterable[str], overwrite: bool,
                 what: str = 'report') -> None:
    """Raise OutputError unless ``names`` can be written into ``folder`` (created if missing)."""
    names = list(names)
    if os.path.lexists(folder) and not os.path.isdir(folder):
        raise OutputError(f'{what} {folder} exists and is not a folder')
    if os.path.isdir(folder):
        problem = _probe(folder)
        if problem:
            raise OutputError(f'{what} {folder}: cannot write in it ({problem})')
        clash = [n for n in names if os.path.lexists(os.path.join(folder, n))]
        if clash and not overwrite:
            raise OutputError(f'{what} folder {folder} already has {clash} (set '
                              f'overwrite:=true to replace them)')
        return
    parent = os.path.dirname(os.path.abspath(folder))
    while not os.path.lexists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise OutputError(f'{what} {folder}: cannot create it, {parent} is not a folder')
    problem = _probe(parent)
    if problem:
        raise OutputError(f'{what} {folder}: cannot create it in {parent} ({problem})')


def check_new_folder(path: str, what: str = 'output') -> None:
    """Raise OutputError unless a folder can be created at ``path`` (never over anything)."""
    if os.path.lexists(path):
        raise OutputError(f'{what} {path} exists; refusing to overwrite it (choose another '
                          f'{what})')
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise OutputError(f'{what} {path}: folder {parent} does not exist (create it first)')
    problem = _probe(parent)
    if problem:
        raise OutputError(f'{what} {path}: cannot write in folder {parent} ({problem})')


def check_apart(output: str, folder: str, names: Iterable[str]) -> None:
    """Raise OutputError if the output file and the report folder name each other."""
    out, rep = os.path.realpath(output), os.path.realpath(folder)
    if out == rep:
        raise OutputError(f'output and report are the same path {output}: output is a file, '
                          f'report a folder; give them different paths')
    if os.path.dirname(out) == rep and os.path.basename(out) in set(names):
        raise OutputError(f'output {output} is the file {os.path.basename(out)} of report '
                          f'folder {folder}: choose another output name or folder')
    if rep.startswith(out + os.sep):
        raise OutputError(f'report {folder} lies inside output {output}, which is a file')


def _create(path: str):
    """Open a new file for writing with mode 0666 minus the umask; FileExistsError if taken."""
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)


class NewFiles:
    """
    Stage result files under temporary names; ``commit`` names them all, or none.

    Use as a context manager: on leaving it, temporaries (and folders this
    object created) that were not committed are removed.
    """

    def __init__(self, overwrite: bool = False, prefix: str = '.sma_') -> None:
        self.overwrite = overwrite
        self.prefix = prefix
        self._pending: List[Tuple[str, str]] = []     # (temporary, final)
        self._staging: List[str] = []                 # temporary folders
        self._created: List[str] = []                 # folders made for the results

    def __enter__(self) -> 'NewFiles':
        return self

    def __exit__(self, *exc) -> None:
        self.discard()

    def text(self, path: str, text: str) -> None:
        """Stage ``text`` as the file ``path``."""
        folder = os.path.dirname(os.path.abspath(path))
        for attempt in range(100):
            tmp = os.path.join(folder, f'{self.prefix}{os.getpid()}_{attempt}_'
                                       f'{os.path.basename(path)}')
            try:
                fd = _create(tmp)
            except FileExistsError:
                continue
            self._pending.append((tmp, path))
            with os.fdopen(fd, 'w') as f:
                f.write(text)
            return
        raise OutputError(f'cannot create a temporary file next to {path}')

    def folder(self, folder: str, names: Iterable[str]) -> str:
        """
        Return a temporary folder in ``folder`` to write ``names`` into, staged for it.

        ``folder`` and missing parents are created now (and removed again if
        nothing is committed).
        """
        missing = []
        path = os.path.abspath(folder)
        while not os.path.lexists(path):
            missing.append(path)
            path = os.path.dirname(path)
        for path in reversed(missing):
            os.mkdir(path)
            self._created.append(path)
        staging = tempfile.mkdtemp(prefix=self.prefix, dir=folder)
        self._staging.append(staging)
        self._pending += [(os.path.join(staging, n), os.path.join(folder, n)) for n in names]
        return staging

    def commit(self) -> List[str]:
        """Give every staged file its final name; return the names (OutputError: none placed)."""
        placed: List[Tuple[str, Tuple[int, int]]] = []      # (final, its file id)
        try:
            for tmp, final in self._pending:
                if self.overwrite:
                    os.replace(tmp, final)
                else:
                    self._place_new(tmp, final)
                    st = os.stat(final)
                    placed.append((final, (st.st_dev, st.st_ino)))
        except BaseException:
            for final, file_id in placed:
                _remove_if_ours(final, file_id)
            raise
        finals = [final for _, final in self._pending]
        self._created.clear()          # committed folders stay
        self.discard()
        return finals

    def _place_new(self, tmp: str, final: str) -> None:
        try:
            os.link(tmp, final)
            return
        except FileExistsError:
            raise OutputError(f'{final} appeared while the results were computed (another '
                              f'run?): not replaced, and nothing was written (set '
                              f'overwrite:=true to replace it)') from None
        except OSError as exc:
            if exc.errno not in _NO_HARD_LINKS:
                raise
        try:                             # no hard links here: exclusive create, then copy
            fd = _create(final)
        except FileExistsError:
            raise OutputError(f'{final} appeared while the results were computed: not '
                              f'replaced, and nothing was written') from None
        with os.fdopen(fd, 'wb') as dst, open(tmp, 'rb') as src:
            shutil.copyfileobj(src, dst)

    def discard(self) -> None:
        """Remove the temporaries not committed, and folders made only for them."""
        for tmp, _ in self._pending:
            if os.path.lexists(tmp):
                os.remove(tmp)
        for staging in self._staging:
            shutil.rmtree(staging, ignore_errors=True)
        for path in reversed(self._created):
            try:
                os.rmdir(path)
            except OSError:
                pass
        self._pending, self._staging, self._created = [], [], []


def _remove_if_ours(final: str, file_id: Tuple[int, int]) -> None:
    """Undo a placement: remove ``final`` only if it is still the file placed there."""
    try:
        st = os.stat(final)
        if (st.st_dev, st.st_ino) == file_id:
            os.remove(final)
    except OSError:
        pass
