"""Starts in parallel worker processes: each worker builds the model once with the
``rebuild`` function, makes its translations once, and solves the starts it is given;
the best start's point (by variable name), stages and multipliers come back, as from the
serial starts."""

from __future__ import annotations

import time

from wmr_ocp.errors import FaultError, WmrOcpError
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.result import best_index
from wmr_ocp.switched.model import discretization, set_formulation
from wmr_ocp.switched.model.points import load_by_name, values_by_name
from wmr_ocp.switched.solving.starts.plan import StartRecord, make_record, start_plan
from wmr_ocp.switched.solving.starts.serial import one_start


def run_parallel(m, backend: Backend, formulation, weights, strategy, rebuild, workers, on_start):
    """Every start of ``strategy`` in ``workers`` processes.

    Returns
    -------
    (result, stages, records)

    Raises
    ------
    FaultError
        If a worker process died (no start of this solve is kept).
    """
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    from wmr_ocp.pool import process_pool

    if rebuild is None:
        raise WmrOcpError(
            "parallel starts need a rebuild function (a new model of the same declaration "
            "per worker); use workers = 1 for a model edited in code"
        )
    cfg = backend.config
    given = values_by_name(m)
    N = discretization(m).N
    plan = start_plan(strategy, formulation)
    records: list[StartRecord | None] = [None] * len(plan)
    results: dict[int, tuple] = {}
    with process_pool(workers) as pool:
        futs = {
            pool.submit(_start_worker, rebuild, N, given, kind, seed, formulation, weights, cfg): i
            for i, (kind, seed) in enumerate(plan)
        }
        for f in as_completed(futs):
            i = futs[f]
            try:
                res, stages, iters, prep, seconds, values, lam = f.result()
            except BrokenProcessPool as exc:
                done = sum(r is not None for r in records)
                raise FaultError(
                    f"a start worker process died ({exc}) after {done} of {len(plan)} "
                    f"starts; this solve has no result and nothing of it was written "
                    "(fewer --workers if memory ran out)"
                ) from None
            rec = make_record(i, plan[i][0], plan[i][1], N, res, iters, seconds, prep)
            records[i] = rec
            results[i] = (res, stages, values, lam)
            if on_start is not None:
                on_start(rec)
    chosen = best_index([results[i][0] for i in range(len(plan))])
    chosen = 0 if chosen is None else chosen
    res, stages, values, lam = results[chosen]
    load_by_name(m, values)
    # The workers' models are builds of the same declaration: the same NLP, the same
    # order of variables and rows, so the chosen start's multipliers fit this model's.
    set_formulation(m, formulation)
    backend.prepare(m)
    backend.set_multipliers(m, lam)
    records[chosen].chosen = True
    return res, stages, records


_WORKER_MODELS: dict[bytes, tuple] = {}
"""A worker process's model and backend per (rebuild, N, solver): its later starts reuse
the build and the translations."""


def _start_worker(rebuild, N, given, kind, seed, formulation, weights, cfg):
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
    backend.forget_multipliers(m)  # a cold start, as in the serial path
    res, stages, iters, prep = one_start(m, backend, kind, seed, formulation, weights)
    for r in (res, *stages):
        r.log = ""  # a solver's log stays in its worker
    seconds = time.perf_counter() - t
    return res, stages, iters, prep, seconds, values_by_name(m), backend.multipliers(m)
