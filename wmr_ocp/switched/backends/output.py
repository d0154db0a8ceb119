"""Capturing what compiled solvers print to the process's own stdout and stderr.

Bonmin, Cbc and SCIP write straight to file descriptors 1 and 2, below Python's
``sys.stdout``. To keep a study's terminal readable, and to read the numbers only a log
holds (Bonmin's node count and best bound), the descriptors are pointed at a temporary
file for the duration of a call.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass


@dataclass
class Captured:
    """The text written while :func:`captured_output` was active."""

    text: str = ""


@contextlib.contextmanager
def captured_output() -> Iterator[Captured]:
    """Redirect file descriptors 1 and 2, and Python's ``sys.stdout`` and ``sys.stderr``,
    to a temporary file; yield its text holder.

    Both levels: compiled code writes to the descriptors, and CasADi's solvers write
    through Python's ``sys.stdout`` (which a notebook or a test runner replaces).
    Nested use is fine: the inner capture restores the outer one.
    """
    out = Captured()
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    py = io.StringIO()
    with tempfile.TemporaryFile(mode="w+b") as fh:
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
        try:
            with contextlib.redirect_stdout(py), contextlib.redirect_stderr(py):
                yield out
        finally:
            with contextlib.suppress(Exception):
                sys.stdout.flush()
                sys.stderr.flush()
            # Compiled solvers write through C stdio, which buffers when the output is not
            # a terminal: flush it while the descriptors still point at the file, or the
            # rest of the log leaks to the terminal later.
            _c_flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            fh.seek(0)
            out.text = fh.read().decode("utf-8", errors="replace") + py.getvalue()


class _HeldLines(io.TextIOBase):
    """A ``sys.stderr`` that passes every line on except those holding one of
    ``patterns``, which it keeps (CasADi writes a warning in pieces, so lines are put
    together first)."""

    def __init__(self, target, patterns: tuple[str, ...]) -> None:
        self.target, self.patterns = target, patterns
        self.held: list[str] = []
        self._part = ""

    def write(self, text: str) -> int:
        self._part += text
        *lines, self._part = self._part.split("\n")
        for line in lines:
            if any(p in line for p in self.patterns):
                self.held.append(line)
            else:
                self.target.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.target.flush()

    def close_part(self) -> None:
        """Pass on what was written after the last line break."""
        if self._part:
            self.write("\n")


@contextlib.contextmanager
def held_stderr_lines(*patterns: str) -> Iterator[list[str]]:
    """Hold back the lines that CasADi writes to ``sys.stderr`` and that hold one of
    ``patterns``, for the duration of a call; yields the list of held lines, for the
    caller to show them if they matter (every other line goes through at once)."""
    held = _HeldLines(sys.stderr, patterns)
    try:
        with contextlib.redirect_stderr(held):
            yield held.held
    finally:
        held.close_part()


def _c_flush() -> None:
    """``fflush(NULL)``: every C stdio stream of the process."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).fflush(None)


_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"


def bonmin_log_numbers(text: str) -> dict:
    """Nodes and best bound from a Bonmin (B-BB or B-OA) log.

    Bonmin's CasADi interface reports neither, but its branch and bound (Cbc) prints
    ``Search completed - best objective X, took I iterations and K nodes`` or
    ``Partial search - best objective X (best possible B), took I iterations and K nodes``
    at the end of the run; a completed search has its incumbent as the bound. Without such
    a line (pure outer approximation), the last ``OA converged ... (lower bound B )`` is
    used. Returns ``{"bound": ..., "nodes": ...}`` with the entries it found.
    """
    done = re.compile(
        rf"Search completed - best objective {_NUM}, took \d+ iterations and (\d+) nodes"
    )
    partial = re.compile(
        rf"Partial search - best objective {_NUM} \(best possible {_NUM}\), "
        r"took \d+ iterations and (\d+) nodes"
    )
    oa = re.compile(rf"OA\s+converged in .* found solution of value {_NUM} \(lower bound {_NUM}")
    cbc: dict = {}
    oa_out: dict = {}
    for line in text.splitlines():
        if m := done.search(line):
            cbc = {"bound": float(m.group(1)), "nodes": int(m.group(2))}
        elif m := partial.search(line):
            cbc = {"bound": float(m.group(2)), "nodes": int(m.group(3))}
        elif (m := oa.search(line)) and float(m.group(2)) < 1e49:
            oa_out = {"bound": float(m.group(2))}
    return cbc or oa_out
