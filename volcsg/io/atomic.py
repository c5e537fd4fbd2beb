"""Atomic writes: every file volcsg writes goes to a temporary beside it and is renamed
into place, so a failed write never leaves a partial file or clobbers an earlier one."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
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
