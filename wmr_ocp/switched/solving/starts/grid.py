"""Continuation in the grid: solve on coarse grids first, each solution the next one's
start."""

from __future__ import annotations

import time

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.model import discretization
from wmr_ocp.switched.model.points import interpolate_solution
from wmr_ocp.switched.solving.starts.plan import StartRecord, make_record
from wmr_ocp.switched.solving.starts.serial import one_start


def run_grid(m, backend: Backend, formulation, weights, strategy, rebuild, on_start) -> tuple:
    """``N / 2**L, ..., N / 2, N``: each level solved from the last one's solution put on
    its grid (:func:`~wmr_ocp.switched.model.points.interpolate_solution`).

    Returns
    -------
    (result, stages, records)
    """
    if rebuild is None:
        raise WmrOcpError("the grid start strategy needs a rebuild(N) function")
    N = discretization(m).N
    sizes = sorted({max(1, N >> k) for k in range(1, strategy.levels + 1)} - {N})
    records: list[StartRecord] = []
    prev = None
    for i, n in enumerate([*sizes, N]):
        t = time.perf_counter()
        level = m if n == N else rebuild(n)
        if prev is not None:
            interpolate_solution(prev, level)
        # One backend for every level: it keeps a translation per model.
        res, stages, iters, prep = one_start(level, backend, "linear", None, formulation, weights)
        rec = make_record(i, "grid", None, n, res, iters, time.perf_counter() - t, prep)
        records.append(rec)
        if on_start is not None:
            on_start(rec)
        prev = level
    records[-1].chosen = True
    return res, stages, records
