"""A closed loop's files as the run goes: ``steps.csv`` and ``trajectory.csv``.

``steps.csv`` grows by one whole line as each step finishes; ``trajectory.csv`` by each
step's plant samples, in one write (so a step costs the same at the end of a run as at
its start), and is written whole once more, atomically, when the run ends or stops, so a
run stopped between two writes still leaves complete files. Both end at the last finished
step (:class:`~wmr_ocp.outdir.LineLog` cuts a write that fails back to its last line).
"""

from __future__ import annotations

import contextlib
import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.outdir import LineLog, write_csv
from wmr_ocp.switched.loop.plants import plant_frame

BASE_COLUMNS = (
    "step",
    "t",
    "status",
    "normalized",
    "iterations",
    "solve_time_s",
    "objective",
    "fallback",
    "solve",
)
"""The first columns of ``steps.csv``; ``alpha_<mode>`` (the applied weights),
``<control>_<mode>`` (the applied controls) and :data:`TIMING_COLUMNS` follow. ``solve``
says how the step was solved (:data:`~wmr_ocp.switched.loop.policies.STEP_SOLVES`)."""

TIMING_COLUMNS = ("late", "delay_s", "lead_s")
"""The last columns of ``steps.csv``: whether the step missed its deadline (the previous
plan's interval was applied instead of its own), how long the plant went on with the
previous control into the interval before the step's own reached it (the ``measured``
delay), and how long before its sample instant the step was measured (the delay's
compensation; 0: at the instant)."""


def step_columns(modes: Sequence[str], controls: Sequence[tuple[str, str]]) -> list[str]:
    """Every column of ``steps.csv`` for these modes and ``(mode, control)`` pairs."""
    return [
        *BASE_COLUMNS,
        *(f"alpha_{k}" for k in modes),
        *(f"{c}_{k}" for k, c in controls),
        *TIMING_COLUMNS,
    ]


def step_frame(plant_frame, steps: list[dict], modes):
    """The plant's samples with each step's applied weights and controls (the columns
    ``alpha_<mode>`` and ``<control>_<mode>`` of ``steps.csv``), status and fallback flag
    (a sample at a step's start time belongs to that step)."""
    traj = plant_frame.copy()
    if not steps:
        return traj
    starts = np.array([row["t"] for row in steps], dtype=float)
    j = np.clip(np.searchsorted(starts, traj["t"].to_numpy(), side="right") - 1, 0, len(steps) - 1)
    known = {*BASE_COLUMNS, *TIMING_COLUMNS}
    applied = [
        c
        for c in steps[0]
        if c not in known and not c.startswith("alpha_") and c not in traj.columns
    ]
    for k in [f"alpha_{k}" for k in modes] + applied + ["status", "fallback"]:
        col = np.array([row[k] for row in steps], dtype=object)[j]
        traj[k if k not in ("status", "fallback") else f"solve_{k}"] = col
    return traj


def _csv_line(values) -> str:
    """One CSV line (Python's csv quoting), to be written whole."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


class RunLog:
    """The two files of a closed loop in a folder.

    Parameters
    ----------
    out
        The folder (made if missing).
    columns
        The columns of ``steps.csv`` (:func:`step_columns`).
    grid
        The model's time grid (step ``j`` ends at ``grid[j + 1]``).
    modes
        Mode names (the ``alpha_<mode>`` columns of ``trajectory.csv``).
    """

    def __init__(self, out: str | Path, columns: Sequence[str], grid, modes) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.columns, self.grid, self.modes = list(columns), grid, list(modes)
        self._steps = LineLog(self.out / "steps.csv")
        self._steps.write(_csv_line(self.columns))
        self._traj = LineLog(self.out / "trajectory.csv")
        self._rows = 0
        self.written = 0  # steps whose row and samples are both in the files

    def _plant_rows(self, plant, steps: list[dict]):
        """The plant's samples up to the end of the last finished step, and their count."""
        frame = plant_frame(plant, f"after step {steps[-1]['step']}")
        t_end = float(self.grid[steps[-1]["step"] + 1])
        upto = int((frame["t"].to_numpy() <= t_end + 4 * np.spacing(t_end)).sum())
        return frame.iloc[:upto], upto

    def write(self, plant, steps: list[dict]) -> None:
        """The last step's row, and the plant's samples since the last write.

        Both or neither: if the samples cannot be written (a full disk, a file-size
        limit), the step's row is cut back out of ``steps.csv``, so that the two files
        end at the same step.
        """
        before = self._steps.size
        self._steps.write(_csv_line(steps[-1][c] for c in self.columns))
        frame, upto = self._plant_rows(plant, steps)
        if upto > self._rows:
            chunk = step_frame(frame.iloc[self._rows :], steps, self.modes)
            try:
                self._traj.write(chunk.to_csv(None, header=self._rows == 0, index=False))
            except BaseException:  # a full disk, or an interrupt between the two writes
                self._steps.cut_back(before)
                raise
            self._rows = upto
        self.written = len(steps)

    def close(self, plant, steps: list[dict], quiet: bool = False) -> None:
        """Close the files; ``trajectory.csv`` written whole (``quiet``: a failure to do
        so is not said, since another error or an interrupt is on its way)."""
        self._steps.close()
        self._traj.close()
        steps = steps[: self.written]  # those in steps.csv: the files end together
        if not steps:
            return
        with contextlib.suppress(WmrOcpError) if quiet else contextlib.nullcontext():
            frame, _ = self._plant_rows(plant, steps)
            write_csv(self.out / "trajectory.csv", step_frame(frame, steps, self.modes))
