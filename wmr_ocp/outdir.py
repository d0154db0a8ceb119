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
status 1); what was written before it stays whole.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from wmr_ocp.errors import WmrOcpError

OUTPUT_FILES = (
    "summary.json",
    "solution.csv",
    "plan.png",
    "steps.csv",
    "trajectory.csv",
    "events.csv",
    "closed_loop.png",
    "closed_loop.gif",
    "simulation.png",
)
"""The files the commands write into their folder (a study's folder has its own)."""


class OutputError(WmrOcpError):
    """A file of the output folder could not be written (exit status 1, not 2: the input
    was fine)."""

    exit_status = 1


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def cannot_write(path: str | Path, exc: OSError) -> OutputError:
    """The error for a failed write of ``path``."""
    return OutputError(f"cannot write {path}: {_why(exc)}")


def _make_folder(out: Path) -> None:
    if out.is_symlink() and not out.exists():
        try:
            target = os.readlink(out)
        except OSError:
            target = "?"
        what = "a loop" if _loops(out) else f"{target}, which does not exist"
        raise WmrOcpError(f"--out {out} is a symbolic link to {what}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise WmrOcpError(f"--out {out} exists and is not a folder") from None
    except OSError as exc:
        raise WmrOcpError(f"--out {out} cannot be made: {_why(exc)}") from None


def _loops(path: Path) -> bool:
    try:
        path.resolve(strict=True)
    except RuntimeError:
        return True
    except OSError as exc:
        return exc.errno == 40  # ELOOP
    return False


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
        raise WmrOcpError(f"cannot open the lock file {path}: {_why(exc)}") from None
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
def output_folder(out: str | Path, command: str) -> Iterator[Path]:
    """The output folder of one command, locked, without an earlier run's files.

    Parameters
    ----------
    out
        The folder (made if missing).
    command
        The command that writes it (``"wmr-ocp run"``), for the lock's message.

    Yields
    ------
    Path
        The folder.
    """
    out = Path(out)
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
                    raise OutputError(
                        f"cannot remove {stale} of an earlier run: {_why(exc)}"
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

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> LineLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
