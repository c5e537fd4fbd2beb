"""Atomic writes: every file volcsg writes goes to a temporary beside it and is renamed
into place, so a failed write never leaves a partial file or clobbers an earlier one.

Temporaries and staging folders carry the writing process's id
(``.<stem>.volcsg-<pid>.<random><suffix>``, ``.staging-<pid>``): a process that was
killed (SIGKILL, a power cut) leaves them behind, and the next write into the same
folder removes those whose process is gone (:func:`clean_stale`).
"""
from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import tempfile
import threading
from pathlib import Path

_STALE = re.compile(r"\.(?:.+\.volcsg-(\d+)\..*|staging-(\d+))\Z")
_cleaned = set()


def _alive(pid):
    """Whether a process with this id exists (ours counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(folder):
    """Remove the temporaries and staging folders that killed volcsg processes left in
    ``folder``; returns the names removed.

    Parameters
    ----------
    folder : str or Path
        A folder volcsg writes into; missing is fine.

    Returns
    -------
    list of str
        The names removed (files and staging folders whose writing process is gone).
    """
    removed = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        m = _STALE.match(name)
        if not m or _alive(int(m.group(1) or m.group(2))):
            continue
        path = os.path.join(folder, name)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(path)
        removed.append(name)
    return removed


def staging_dir(folder):
    """A fresh staging folder ``folder/.staging-<pid>`` (stale ones cleaned first)."""
    clean_stale(folder)
    path = Path(folder) / f".staging-{os.getpid()}"
    if path.exists():
        shutil.rmtree(path)
    path.mkdir()
    return path


def check_source(path):
    """Raise MeshFileError unless ``path`` is a regular file (or a link to one): "no such
    file" only when nothing is there, else what is there (a folder, a FIFO, a device)."""
    import stat

    from ..errors import MeshFileError
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise MeshFileError(f"{path}: no such file") from None
    except OSError as e:
        raise MeshFileError(f"{path}: cannot read ({e.strerror})") from None
    if not stat.S_ISREG(mode):
        raise MeshFileError(f"{path}: is {kind_of(mode)}, not a regular file")


def kind_of(mode):
    """What a file mode names, for a message: a folder, a device, a FIFO, a socket."""
    import stat
    return ("a folder" if stat.S_ISDIR(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a file")


def check_target(path):
    """Raise MeshFileError unless ``path`` is absent or a regular file (or a link to one):
    a device, a FIFO, a socket or a folder there is never replaced by an output."""
    import stat

    from ..errors import MeshFileError
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as e:
        raise MeshFileError(f"{path}: cannot write there ({e.strerror})") from None
    if not stat.S_ISREG(mode):
        raise MeshFileError(f"{path}: is {kind_of(mode)}, not a regular file; an output is never written over it")


@contextlib.contextmanager
def atomic_path(path):
    """Context manager: a temporary path beside ``path`` that replaces it on success.

    Yields a temporary file name in ``path``'s folder (same extension, so writers that
    choose the format by extension work); when the block succeeds the file is renamed
    onto ``path`` (``os.replace``, atomic on one file system), and when it raises the
    temporary file is removed, the exception propagates and an earlier file at
    ``path`` is left as it was.

    Parameters
    ----------
    path : str or Path
        The final file; missing parent folders are created.

    Yields
    ------
    str
        The temporary path, an existing empty file with the usual permissions
        (``0666`` less the umask).

    Examples
    --------
    >>> with atomic_path("out/grid.txt") as tmp:        # doctest: +SKIP
    ...     open(tmp, "w").write("data")
    """
    path = Path(path)
    check_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    folder = str(path.parent.resolve())
    if folder not in _cleaned:                   # once per folder and process
        _cleaned.add(folder)
        clean_stale(folder)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.volcsg-{os.getpid()}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes 0600; give the file the usual mode
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


LOCK_NAME = ".volcsg.lock"


@contextlib.contextmanager
def one_writer(lock, what):
    """Context manager: this process is the only volcsg writing what ``lock`` guards (an
    output folder's ``.volcsg.lock``, or ``.<name>.volcsg.lock`` beside an output file).

    The lock is an advisory ``flock`` on that file, which holds the writer's process id:
    the kernel drops it when the process ends in any way (SIGKILL included), so a lock
    left by a dead process is stale by construction and simply taken.  A second writer
    is refused at once with :class:`~volcsg.errors.OutputBusyError` naming the process
    that holds it, before it has done any work.  The file is removed on every exit path
    of the block, and the folders made for it are removed again where the block left
    them empty (a failed first run leaves no empty folder).

    Parameters
    ----------
    lock : str or Path
        The lock file; its missing folders are made.
    what : str or Path
        The output it guards, for the message.
    """
    lock = Path(lock)
    made = _made_folders(lock.parent)
    try:
        with _locked(lock, what):
            yield
    finally:
        with interrupts_deferred():
            for folder in reversed(made):
                with contextlib.suppress(OSError):
                    folder.rmdir()


def _made_folders(folder):
    """Make ``folder`` and its missing parents; the folders made, outermost first."""
    folder = Path(folder)
    missing = []
    probe = folder
    while not probe.exists() and probe != probe.parent:
        missing.append(probe)
        probe = probe.parent
    folder.mkdir(parents=True, exist_ok=True)
    return missing[::-1]


@contextlib.contextmanager
def _locked(lock, what):
    import fcntl

    from ..errors import OutputBusyError
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            raise OutputBusyError(f"{what}: another volcsg (process {holder}) is writing there; wait for it to end "
                                  "or choose another output") from None
        try:                            # the file we locked may have been removed by its last
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino     # holder meanwhile: lock anew
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def file_lock(path):
    """The lock file that guards the output file ``path``: ``.<name>.volcsg.lock`` beside it."""
    path = Path(path)
    return path.with_name(f".{path.name}.volcsg.lock")


@contextlib.contextmanager
def interrupts_deferred():
    """Context manager: a Ctrl-C (SIGINT) or a SIGTERM inside the block is held back until
    the block ends, then raised as KeyboardInterrupt (:class:`~volcsg.errors.Terminated`
    for SIGTERM); for moving a set of files that belong together.  Outside the main
    thread (where signals cannot be handled) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from ..errors import Terminated
    got = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    previous_term = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
    if signal.SIGTERM in got:
        raise Terminated
    if got:
        raise KeyboardInterrupt
