"""Output paths: what stands in the way of writing them, said before the work; and a write
that fails after the work, said with the file's name.

A symbolic link that leads nowhere, a folder where a file is to be written (or a file
where a folder is to be made), a read-only file: each would otherwise end in an OSError
after the work is done. The checks below are for before; :func:`writing` is for a write
that fails anyway (a full disk, a file-size limit), whose OSError may not even carry the
file's name (``write()`` on a full disk does not set ``OSError.filename``).
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path

from wmr_ocp.errors import UnwrittenFileError


def broken_link(path: Path) -> str | None:
    """Why ``path`` is a symbolic link that cannot be followed, or None.

    Parameters
    ----------
    path
        Any path; only a symbolic link can be broken.

    Returns
    -------
    str or None
        ``"<path> is a symbolic link to <target>, which does not exist"`` (or a loop, or
        another reason), None if ``path`` is no link or one that leads somewhere.
    """
    if not path.is_symlink():
        return None
    try:
        path.stat()
    except OSError as exc:
        target = os.readlink(path)
        if exc.errno == errno.ELOOP:
            return f"{path} is a symbolic link in a loop (it points to {target})"
        if exc.errno in (errno.ENOENT, errno.ENOTDIR):
            return f"{path} is a symbolic link to {target}, which does not exist"
        return f"{path} is a symbolic link to {target}, which cannot be followed ({reason(exc)})"
    return None


def file_problem(path: Path) -> str | None:
    """Why the file ``path`` cannot be written (created or replaced), or None.

    Only what stands at ``path`` itself is checked (its folder is the caller's).
    """
    if problem := broken_link(path):
        return problem
    if path.is_dir():
        return f"{path} is a folder, where a file is written"
    if path.exists() and not os.access(path, os.W_OK):
        return f"{path} is read-only"
    return None


def folder_problem(path: Path) -> str | None:
    """Why files cannot be written into the folder ``path`` (made if missing), or None."""
    if problem := broken_link(path):
        return problem
    if path.exists() and not path.is_dir():
        return f"{path} is a file, where a folder is made"
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        return f"no permission to write in the folder {path}"
    return None


def reason(exc: OSError) -> str:
    """The operating system's words for ``exc`` ("No space left on device")."""
    return exc.strerror or str(exc) or type(exc).__name__


@contextlib.contextmanager
def writing(path: str | Path) -> Iterator[None]:
    """Turn an OSError of the block into an :class:`~wmr_ocp.errors.UnwrittenFileError`
    (a fault) that names ``path``: ``cannot write <path>: <reason>``."""
    try:
        yield
    except OSError as exc:
        raise UnwrittenFileError(path, reason(exc)) from None
