"""Output folders that are whole: one command at a time, no stale files, no partial lines.

Every command that writes a folder (``simulate``, ``solve``, ``run``) does so inside
:func:`output_folder`, which

* makes the folder and holds an exclusive lock on ``DIR/.lock`` while the command runs
  (:func:`folder_lock`, the same lock a study holds): a second command on the same
  folder is a clear error instead of two writers interleaving one ``steps.csv``;
* removes the files of an earlier run (:data:`OUTPUT_FILES`, every command's file names,
  and only those), so that a run stopped half-way never leaves the last run's
  ``summary.json`` beside its own ``steps.csv``: a folder holds one run's files, and
  ``summary.json`` is there only when that run finished;
* writes each whole file atomically (:func:`write_text`, :func:`write_csv`,
  :func:`atomic`: a temporary file beside it, then a rename), and the logs that grow
  as a run goes line by line (:class:`LineLog`: each chunk in one ``write``, cut back to
  its last whole line if the disk fills up).

A fault of the disk or of the folder (full, a file-size limit, a folder where a file
should be) ends the command with one line naming the path (:class:`OutputError`, exit
status 1); what was written before it stays whole. What stands in the way of a path (a
symbolic link that leads nowhere, a folder where a file goes, a read-only file) is found
before the work by :func:`broken_link`, :func:`file_problem` and :func:`folder_problem`;
:func:`writing` names the file of a write that fails anyway (``write()`` on a full disk
does not set ``OSError.filename``).
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from wmr_ocp.errors import FaultError, UnwrittenFileError, WmrOcpError

FIGURE_FORMATS = ("png", "pdf", "svg")
"""The formats of ``--format``: a figure is written as ``<name>.<format>``."""

OUTPUT_FILES = (
    "summary.json",
    "solution.csv",
    "schedule.csv",
    "steps.csv",
    "trajectory.csv",
    "events.csv",
    "closed_loop.gif",
    *(f"{name}.{fmt}" for name in ("plan", "closed_loop", "simulation") for fmt in FIGURE_FORMATS),
)
"""The files the commands write into their folder (a study's folder has its own)."""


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
    if path.exists() and not path.is_file():
        return f"{path} is not a regular file (a pipe or a device), where a file is written"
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


OutputError = UnwrittenFileError
"""A file of the output folder could not be written: a fault (exit status 1)."""


def cannot_write(path: str | Path, exc: OSError) -> UnwrittenFileError:
    """The error for a failed write of ``path``."""
    return UnwrittenFileError(path, reason(exc))


def _make_folder(out: Path) -> None:
    if problem := folder_problem(out):
        raise WmrOcpError(f"--out cannot be used: {problem}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise WmrOcpError(f"--out {out} exists and is not a folder") from None
    except OSError as exc:
        raise WmrOcpError(f"--out {out} cannot be made: {reason(exc)}") from None


@contextlib.contextmanager
def folder_lock(folder: str | Path, what: str = "a study") -> Iterator[None]:
    """Hold ``folder/.lock`` exclusively for the block.

    Parameters
    ----------
    folder
        The folder (made if missing).
    what
        What holds it, for the message of a second process (``"a study"``,
        ``"wmr-ocp run"``).

    Raises
    ------
    WmrOcpError
        If another process holds it, or the lock file cannot be opened.
    """
    try:
        import fcntl
    except ImportError:  # no advisory locks on this system: run unguarded
        yield
        return
    path = Path(folder) / ".lock"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(path, "a+")
    except OSError as exc:
        raise WmrOcpError(
            f"cannot open the lock file {path}: {reason(exc)}; move it away or give another --out"
        ) from None
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            who = fh.read().strip() or "another process"
            raise WmrOcpError(
                f"another command is running on {folder} ({who} holds {path}); wait for "
                "it to finish or give another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{what} (pid {os.getpid()})")
        fh.flush()
        yield
    finally:
        fh.close()


@contextlib.contextmanager
def output_folder(out: str | Path, command: str, inputs=()) -> Iterator[Path]:
    """The output folder of one command, locked, without an earlier run's files.

    Parameters
    ----------
    out
        The folder (made if missing).
    command
        The command that writes it (``"wmr-ocp run"``), for the lock's message.
    inputs
        The command's input files: none may be one of the files it writes (a scenario
        named ``events.csv`` in its own ``--out`` would be written over).

    Yields
    ------
    Path
        The folder.

    Raises
    ------
    WmrOcpError
        If the folder cannot be used, an input is an output, or another command holds it.
    """
    out = Path(out)
    for given in inputs:
        p = Path(given)
        if p.name in OUTPUT_FILES and p.resolve().parent == out.resolve():
            raise WmrOcpError(
                f"{given} is an input of {command}, and {command} writes a file of that "
                f"name into --out {out}: give another --out, or rename the input"
            )
    _make_folder(out)
    with folder_lock(out, command):
        for name in OUTPUT_FILES:
            for stale in (out / name, temporary(out / name)):
                try:
                    if stale.is_dir() and not stale.is_symlink():
                        raise WmrOcpError(
                            f"{stale} is a folder where {command} writes a file; move it away"
                        )
                    stale.unlink(missing_ok=True)
                except OSError as exc:
                    raise FaultError(
                        f"cannot remove {stale} of an earlier run ({reason(exc)}); "
                        "remove it, or give another --out"
                    ) from None
        yield out


def temporary(path: Path) -> Path:
    """Where :func:`atomic` writes ``path`` first: beside it, with its suffix kept (writers
    such as Pillow's choose the format by the suffix)."""
    return path.with_name(f"{path.stem}.tmp{path.suffix}")


def atomic(path: str | Path, write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` then rename ``tmp`` to ``path``; on a fault neither is left half."""
    path = Path(path)
    tmp = temporary(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise cannot_write(path, exc) from None
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write a whole text file atomically."""
    return atomic(path, lambda tmp: tmp.write_text(text))


def write_csv(path: str | Path, frame) -> Path:
    """Write a DataFrame as CSV atomically, without its index. Numbers are written in
    their shortest exact form (they read back bit for bit: the time grid of the CSV is
    the loop's and the plant's)."""
    return atomic(path, lambda tmp: frame.to_csv(tmp, index=False))


class LineLog:
    """A text file that grows by whole lines, for logs read while a run goes on.

    Each :meth:`write` is one ``os.write`` of whole lines, so a killed process leaves the
    file at a line's end; if the disk fills up (or a file-size limit is hit) mid-write,
    the file is cut back to where it was and :class:`OutputError` is raised.

    Parameters
    ----------
    path
        The file (created, or emptied).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise cannot_write(self.path, exc) from None
        self.size = 0

    def write(self, text: str) -> None:
        """Append ``text`` (whole lines)."""
        data = text.encode()
        done = 0
        try:
            while done < len(data):
                done += os.write(self._fd, data[done:])
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self.size)
                os.lseek(self._fd, self.size, os.SEEK_SET)
            raise cannot_write(self.path, exc) from None
        self.size += done

    def cut_back(self, size: int) -> None:
        """Cut the file back to ``size`` bytes (an earlier :attr:`size`): what was written
        after it is dropped (best effort: on a failing device the cut can fail too)."""
        with contextlib.suppress(OSError):
            os.ftruncate(self._fd, size)
            os.lseek(self._fd, size, os.SEEK_SET)
            self.size = size

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> LineLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Figures:
    """Figures written after the data files: a figure that cannot be written (a full
    disk, a file-size limit) does not stop the others nor lose the data, and is said at
    the end (:meth:`check`) as one :class:`OutputError`.

    Use::

        figures = Figures()
        figures.write(out / "plan.png", lambda path: save_figure(make(), path))
        ...
        figures.check()  # raises for the first figure that failed
    """

    def __init__(self) -> None:
        self.failed: list[tuple[Path, str]] = []

    def write(self, path: Path, save: Callable[[Path], object]) -> None:
        """Run ``save(path)``; a write fault of it is kept for :meth:`check`."""
        try:
            save(path)
        except UnwrittenFileError as exc:
            self.failed.append((Path(path), exc.reason))

    def check(self, kept: str = "") -> None:
        """Raise for the first failed figure, saying what was kept."""
        if self.failed:
            path, why = self.failed[0]
            more = f" (and {len(self.failed) - 1} more figures)" if len(self.failed) > 1 else ""
            raise UnwrittenFileError(path, f"{why}{more}; {kept}" if kept else why + more)
