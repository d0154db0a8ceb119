"""Multistart in parallel worker processes (:func:`wmr_ocp.switched.starts.solve_with_start`
with ``workers > 1``): each worker builds the model once with the ``rebuild`` function,
makes its translations once, and solves the starts it is given; the best point comes
back by variable name."""

from __future__ import annotations

import time

from wmr_ocp.errors import FaultError, WmrOcpError
from wmr_ocp.switched.discretize import discretization
from wmr_ocp.switched.points import load_by_name, values_by_name
from wmr_ocp.switched.starts import StartRecord, better, make_record, one_start, start_plan


def run_parallel(m, backend, formulation, c4, strategy, rebuild, workers, on_start):
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    from wmr_ocp.pool import process_pool

    cfg = getattr(backend, "config", None)
    if rebuild is None or cfg is None:
        raise WmrOcpError(
            "parallel starts need a rebuild function and a solver from the registry; "
            "use workers = 1 for a model edited in code"
        )
    given = values_by_name(m)
    N = discretization(m).N
    plan = start_plan(strategy, formulation)
    records: list[StartRecord | None] = [None] * len(plan)
    results: dict[int, tuple] = {}
    with process_pool(workers) as pool:
        futs = {
            pool.submit(_start_worker, rebuild, N, given, kind, seed, formulation, c4, cfg): i
            for i, (kind, seed) in enumerate(plan)
        }
        for f in as_completed(futs):
            i = futs[f]
            try:
                res, iters, seconds, values = f.result()
            except BrokenProcessPool as exc:
                done = sum(r is not None for r in records)
                raise FaultError(
                    f"a start worker process died ({exc}) after {done} of {len(plan)} "
                    f"starts; this solve has no result and nothing of it was written "
                    "(fewer --workers if memory ran out)"
                ) from None
            rec = make_record(i, plan[i][0], plan[i][1], N, res, iters, seconds)
            records[i] = rec
            results[i] = (res, values)
            if on_start is not None:
                on_start(rec)
    best_i = None
    for i in range(len(plan)):
        if better(results[i][0], None if best_i is None else results[best_i][0]):
            best_i = i
    res, values = results[best_i]
    load_by_name(m, values)
    records[best_i].chosen = True
    return res, [res], records


_WORKER_MODELS: dict[bytes, tuple] = {}
"""A worker process's model and backend per (rebuild, N, solver): its later starts reuse
the build and the translations."""


def _start_worker(rebuild, N, given, kind, seed, formulation, c4, cfg):
    """One start in a worker process: build (once), load the given point, solve."""
    import hashlib
    import pickle

    t = time.perf_counter()
    key = hashlib.sha256(pickle.dumps((rebuild, N, cfg))).digest()
    if key not in _WORKER_MODELS:
        _WORKER_MODELS.clear()
        _WORKER_MODELS[key] = (rebuild(N), cfg.backend())
    m, backend = _WORKER_MODELS[key]
    load_by_name(m, given)
    res, _, iters = one_start(m, backend, kind, seed, formulation, c4)
    res.log = ""
    return res, iters, time.perf_counter() - t, values_by_name(m)
