"""Switched schedules as files, and their cost in continuous time.

A schedule is a list of pieces ``(mode, t_start, t_end, {control: value})``, one mode and
constant controls each: the rounded schedule of a solve on its grid, the schedule of a
switching-time optimization on its stages, or what a closed loop applied.
:func:`write_schedule` writes them as ``schedule.csv`` (``mode, t_start, t_end`` and one
column ``<control>_<mode>`` per control, empty where its mode is not the piece's).
:func:`evaluate_schedule_continuous` runs them on the declaration's plant (its vector
field integrated to the integrator's tolerances, each regime switch located) and costs
the trajectory with the declaration's own cost, on a grid fine enough that its
quadrature is not the error.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyomo.environ as pyo

from wmr_ocp.outdir import write_csv
from wmr_ocp.switched.model import target_error
from wmr_ocp.switched.solving.schedules import put_on_grid

QUADRATURE_INTERVALS = 1000
"""Intervals of the grid a continuous-time evaluation costs the plant's trajectory on
(the midpoint rule: a relative quadrature error of order 1e-6 on smooth pieces; a piece
boundary inside an interval costs its midpoint's mode there)."""


def merged(pieces: list) -> list:
    """Consecutive pieces of one mode and equal controls as one."""
    out: list = []
    for mode, a, b, u in pieces:
        if out and out[-1][0] == mode and out[-1][3] == u and abs(out[-1][2] - a) <= 1e-12:
            out[-1] = (mode, out[-1][1], b, u)
        else:
            out.append((mode, float(a), float(b), dict(u)))
    return out


def grid_pieces(w: np.ndarray, t, controls: dict, modes) -> list:
    """The pieces of a 0/1 schedule ``w`` (``(N, K)``) on the grid ``t``, with the
    per-interval ``controls`` ``{(mode, control): values}`` of its modes."""
    modes = list(modes)
    pieces = []
    for i in range(len(t) - 1):
        k = modes[int(np.argmax(w[i]))]
        u = {c: float(v[i]) for (kk, c), v in controls.items() if kk == k}
        pieces.append((k, float(t[i]), float(t[i + 1]), u))
    return merged(pieces)


def sto_pieces(sto) -> list:
    """The pieces of a switching-time optimization's result (its sub-intervals)."""
    pieces = []
    for i, s in enumerate(sto.stage_of_interval):
        k = sto.sequence[int(s)]
        u = {
            c: float(v[i])
            for (kk, c), v in sto.controls.items()
            if kk == k and math.isfinite(float(v[i]))
        }
        a, b = float(sto.t[i]), float(sto.t[i + 1])
        if b > a:
            pieces.append((k, a, b, u))
    return merged(pieces)


def write_schedule(path: Path, pieces: list, mode_controls) -> None:
    """``schedule.csv``: ``mode, t_start, t_end`` and a column ``<control>_<mode>`` per
    pair of ``mode_controls`` (empty where the piece is another mode's)."""
    cols = [f"{c}_{k}" for k, c in mode_controls]
    rows = []
    for mode, a, b, u in pieces:
        row = {"mode": mode, "t_start": a, "t_end": b}
        for k, c in mode_controls:
            row[f"{c}_{k}"] = u.get(c) if k == mode else None
        rows.append(row)
    write_csv(path, pd.DataFrame(rows, columns=["mode", "t_start", "t_end", *cols]))


EVALUATION_BUDGET = 100_000
"""Most vector-field evaluations of the continuous-time check of a schedule (about 5-10 s;
the gallery's schedules need up to a third of it): past it, ``summary.json`` has the
check's ``evaluation_error`` instead of a cost."""


def evaluate_schedule_continuous(pf, pieces: list) -> dict:
    """The schedule run on the problem's plant and costed (see the module's text).

    Returns
    -------
    dict
        ``cost`` (the declaration's objective of the plant's trajectory), ``final_state``,
        ``target_error`` (None without a fixed target), ``quadrature_intervals``.
    """
    from wmr_ocp.switched.files.commands import problem_plant

    plant = problem_plant(pf)
    # A check beside the result: it must end in seconds, or say that it could not.
    plant.evaluations_left = EVALUATION_BUDGET
    with pf.in_file():
        plant.apply(pieces)
    frame = plant.frame()
    T_end = float(pieces[-1][2])
    m = pf.build(QUADRATURE_INTERVALS)
    ts = frame["t"].to_numpy(dtype=float)
    ys = {s: frame[s].to_numpy(dtype=float) for s in m.S}
    ends = np.array([b for _, _, b, _ in pieces])

    def interval_at(i, a, b):
        mode, _, _, u = pieces[int(min(np.searchsorted(ends, 0.5 * (a + b)), len(pieces) - 1))]
        return {k: float(k == mode) for k in m.K}, {(mode, c): v for c, v in u.items()}

    put_on_grid(
        m,
        T_end,
        lambda t: {s: np.interp(t, ts, y) for s, y in ys.items()},
        interval_at,
    )
    z = np.array(plant.state(), dtype=float)
    return {
        "cost": float(pyo.value(m.obj)),
        "final_state": dict(zip(m.ocp.states, z.tolist(), strict=True)),
        "target_error": target_error(m.ocp, z),
        "quadrature_intervals": QUADRATURE_INTERVALS,
    }
