"""The ``auto`` start strategy (the default): a few starts chosen by the grid's size.

``auto:K`` (``auto`` is ``auto:8``) solves, on the problem's grid:

1. always, the ``linear`` start (the plain cold solve from the model's point), so that
   the result is never worse than that solve;
2. on grids of at most :data:`COARSE_N` intervals, the last ``sequence`` draw of
   ``multistart:K`` (``[seed, 6]``) and the coarse start (the solve on ``N // 4``
   intervals put on the grid, when that grid has at least :data:`COARSE_MIN` intervals
   and a ``rebuild`` function is given), each followed by a cold re-solve of its end
   point unless it ended more than :data:`RESTART_WITHIN` above the best so far;
3. on finer grids, the ``penalty`` continuation from the straight line, then one cold
   re-solve of the best point, kept if better.

Why these starts (coarse grids: the random schedule and the coarse start found the better
optima; fine grids: the penalty start did, for about one cold solve) and what they cost
against one ``linear`` solve is measured by ``benchmarks/bench_starts.py``. A result is
reproduced from ``(strategy, seed)``; every start ends with the asked formulation.
"""

from __future__ import annotations

import time

import pyomo.environ as pyo

from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.result import best_index
from wmr_ocp.switched.model import discretization, set_formulation
from wmr_ocp.switched.model.points import interpolate_solution, restore, snapshot
from wmr_ocp.switched.solving.starts.plan import StartRecord, StartStrategy, make_record
from wmr_ocp.switched.solving.starts.serial import one_start

COARSE_N = 16
"""Grids of at most this many intervals get the coarse start and a random switched
schedule, each followed by its own restart (there they found the better optima); finer
grids get the penalty start (it never won on the coarse ones, where it cost two to three
cold solves; on the finer ones it always did, at about one)."""

COARSE_DIVISOR = 4
"""The coarse start solves on ``N // 4`` intervals (N / 2, N / 3 and other sizes were
measured too: only N / 4 reached case 1's best optimum at N = 12)."""

COARSE_MIN = 3
"""... and only when that grid has at least 3 intervals: the 2-interval solutions (at
N = 4..8) led to no better optimum than the straight line and cost their build."""


RESTART_WITHIN = 0.05
"""On coarse grids a start gets its own restart unless it ended more than 5 % (of the
best objective's size) above the best one so far: the restarts measured lowered a
start's J by 0.0-8.8 %, and one 2.7 % above the best ended 1.8 % below it (case 3 at
N = 16); none more than 5 % above the best ended below it."""


def coarse_size(N: int) -> int | None:
    """Intervals of the coarse start's grid for a problem on ``N`` (None: too few)."""
    n = N // COARSE_DIVISOR
    return n if COARSE_MIN <= n < N else None


def auto_plan(strategy: StartStrategy, N: int, formulation: str = "hard") -> list:
    """The starts of ``auto:K`` on a grid of ``N`` intervals, as ``(kind, seed)`` pairs;
    on coarse grids each is followed by a restart from its end point (unless it ended
    more than :data:`RESTART_WITHIN` above the best).

    ``coarse`` is the solve on :func:`coarse_size` intervals put on the grid (left out on
    a grid too small for it, or without a ``rebuild`` function); the draw is the last
    ``sequence`` start of ``multistart:K`` (``[seed, 6]`` for ``auto``; none for
    ``K < 3``).
    """
    # The straight line is always one of the starts, so that ``auto`` never returns a
    # point worse than the plain cold solve (the penalty start ended at 12 times it with
    # blockSQP on a problem file).
    if N <= COARSE_N:
        last = (strategy.starts - 1) // 2 * 2
        plan = [("sequence", [strategy.seed, last])] if last >= 2 else []
        return [("linear", None), *plan, *([("coarse", None)] if coarse_size(N) else [])]
    # With the penalty formulation every start runs the continuation already.
    return [("linear", None), *([("penalty", None)] if formulation == "hard" else [])]


def _copy_parameters(m, coarse) -> None:
    """The values of ``m``'s Params into the coarse build where a Param of the same name
    and size exists (the initial state, the target, the ground; not those per interval)."""
    mine = {p.name: p for p in m.component_objects(pyo.Param, descend_into=True)}
    for q in coarse.component_objects(pyo.Param, descend_into=True):
        p = mine.get(q.name)
        if p is None or not q.mutable or len(p) != len(q):
            continue
        for idx, qd in q.items():
            if idx in p:
                qd.set_value(pyo.value(p[idx]))


def _near(objective: float, best: float) -> bool:
    """Whether a start's objective is within :data:`RESTART_WITHIN` of the best one."""
    return objective - best <= RESTART_WITHIN * abs(best)


def _all_intervals_on(m) -> bool:
    on = getattr(m, "interval_on", None)
    return on is None or all(pyo.value(v) > 0.5 for v in on.values())


def run_auto(m, backend: Backend, formulation, weights, strategy, on_start, rebuild=None):
    """The starts of :func:`auto_plan` and the restarts; the best point is left in ``m``.

    ``rebuild(n)`` builds the coarse start's model; without it (the closed loop's first
    plan, a model edited in code), or with intervals switched off, the coarse start is a
    ``linear`` one.

    Returns
    -------
    (result, stages, records)
    """
    N = discretization(m).N
    given = snapshot(m)
    records: list[StartRecord] = []
    best: dict = {}
    first: dict = {}

    def record(kind, seed, n, res, iters, t, prep) -> StartRecord:
        rec = make_record(len(records), kind, seed, n, res, iters, time.perf_counter() - t, prep)
        records.append(rec)
        if on_start is not None:
            on_start(rec)
        return rec

    def coarse_point():
        """The coarse solve's solution on ``m``'s grid, or None if it failed."""
        t = time.perf_counter()
        n = coarse_size(N)
        level = rebuild(n)
        _copy_parameters(m, level)
        res, _, iters, prep = one_start(level, backend, "linear", None, formulation, weights)
        record("grid", None, n, res, iters, t, prep)
        restore(m, given)
        if not res.success:
            return None
        interpolate_solution(level, m)
        return snapshot(m)

    def attempt(kind, seed, point):
        """One cold start from ``point``; kept if it beats the best. Returns its
        result."""
        t = time.perf_counter()
        restore(m, point)
        backend.forget_multipliers(m)  # every start is a cold start
        run = "linear" if kind in ("grid", "restart") else kind
        res, stages, iters, prep = one_start(m, backend, run, seed, formulation, weights)
        rec = record(kind, seed, N, res, iters, t, prep)
        if "res" not in first:  # the first start: its failure is the result if all fail
            first.update(res=res, stages=stages, values=snapshot(m))
        old = [best["res"]] if best else []
        if best_index([*old, res]) == len(old):
            best.update(res=res, stages=stages, index=rec.index, values=snapshot(m))
            best["lam"] = backend.multipliers(m)
        return res

    plan = auto_plan(strategy, N, formulation)
    for kind, seed in plan:
        point = given
        if kind == "coarse":
            point = coarse_point() if rebuild is not None and _all_intervals_on(m) else None
            if point is None:  # no coarse start: the straight line has run already
                continue
            kind = "grid"
        res = attempt(kind, seed, point)
        # On coarse grids a start gets its own restart (the restart of the best start
        # alone missed optima that the restart of another start found), unless it ended
        # far above the best.
        if res.success and N <= COARSE_N and _near(res.objective, best["res"].objective):
            attempt("restart", None, snapshot(m))
    if not best:  # every start failed: the first one's result says why
        first_rec = next(r for r in records if r.N == N)
        first_rec.chosen = True
        restore(m, first["values"])
        set_formulation(m, formulation)
        return first["res"], first["stages"], records
    if N > COARSE_N:
        attempt("restart", None, best["values"])
    restore(m, best["values"])
    set_formulation(m, formulation)
    backend.prepare(m)
    backend.set_multipliers(m, best["lam"])
    records[best["index"]].chosen = True
    return best["res"], best["stages"], records
