"""Where a command's time went: named parts, measured as they run, printed as a table.

The command line's ``solve`` and ``run`` print one at the end (unless ``--quiet``), so
that the time outside the solver (the interpreter, imports, the build, the files and
figures) is seen next to the solve's own.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator


def process_age() -> float | None:
    """Seconds since this process started (Linux ``/proc``; None elsewhere)."""
    try:
        with open("/proc/self/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK"), 0.0)
    except (OSError, ValueError, IndexError):
        return None


class Timings:
    """Named parts of a command's wall time, in the order they ran.

    Parameters
    ----------
    process
        The command is the process (the console script): the first part is then the
        interpreter's start and the command line's own imports, from the process's
        start (where :func:`process_age` knows it) to this object's creation.
    """

    def __init__(self, process: bool = False) -> None:
        self.t0 = time.perf_counter()
        self.before = process_age() if process else None  # the process's age now
        self.parts: list[tuple[str, float, int]] = []  # (name, seconds, depth)

    @contextlib.contextmanager
    def part(self, name: str) -> Iterator[None]:
        """Time the ``with`` block as the part ``name``."""
        t = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t)

    def add(self, name: str, seconds: float, depth: int = 0) -> None:
        """A part measured elsewhere (``depth`` 1: a part of the part before it)."""
        self.parts.append((name, float(seconds), depth))

    def report(self) -> str:
        """The table: each part, what was not measured, and the whole process."""
        since = time.perf_counter() - self.t0
        lines = []
        if self.before is not None:
            lines.append(("interpreter start and wmr_ocp.cli import", self.before, 0))
        lines += self.parts
        top = sum(s for _, s, d in self.parts if d == 0)
        lines.append(("other (not measured in parts)", max(since - top, 0.0), 0))
        total = since + (self.before or 0.0)
        width = max(len(n) + 2 * d for n, _, d in lines)
        out = [f"where the time went ({total:.2f} s in all):"]
        for name, s, d in lines:
            out.append(f"  {'  ' * d}{name:<{width - 2 * d}}  {s:7.2f} s")
        return "\n".join(out)
