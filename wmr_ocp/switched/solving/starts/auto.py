"""The ``auto`` start strategy (the default): the starts that paid on the robot's cases,
chosen by the grid's size.

Measured on case 1 for N = 4..80 and on cases 2-3 at N = 80 (benchmarks/bench_starts.py,
benchmarks/README.md):

* on fine grids the penalty continuation from the straight line ends at the best local
  optimum ``multistart:8`` finds, for about the cost of one cold solve, while its random
  starts cost one to three cold solves each and end there too or higher;
* on coarse grids (N <= 16) the penalty start never won and cost two to three cold
  solves; the better optima came from the random switched schedules (``sequence``
  starts, about one cold solve each there) and from a cold re-solve of the best point;
* grid continuation (a coarse solution refined grid by grid) depends on its path: at
  N = 80, of the paths 8-16-32-64-80, 10-20-40-80, 20-40-80 and 16-32-80 only the last
  reached that optimum (the others 0.1-0.7 % higher), from 4-8-16-32-80 or 5-10-20-40-80
  31 % higher; several coarse starts screened at N / 4 with the best carried to N ended
  11 % higher, after 0.5-1 cold solves spent on the way.

* a loose tolerance for the screened starts (1e-4, the winner re-solved at 1e-8) saved
  no iterations worth having (674 -> 703 at N = 8, 914 -> 791 at N = 16) and lost N = 4's
  optimum.

So ``auto:K`` (``auto`` is ``auto:8``) solves, on the problem's grid:

1. on grids of at most :data:`COARSE_N` intervals, the cheap starts of ``multistart:K``:
   ``linear`` and its ``sequence`` draws (the same seeds, ``[seed, i]`` for even ``i``);
2. on finer grids, the ``penalty`` start;
3. a cold re-solve of the best point (``restart``), kept if better: it found the best
   optima at N = 4 and 16 (a second one gained less than 1e-8, relative, at 93
   iterations at N = 16, so there is one).

On coarse grids this costs about four cold solves (the draws are what finds the better
optima there); on fine grids one and a half.

Every start ends with the asked formulation, from the model's given point; a result is
reproduced from ``(strategy, seed)``.
"""

from __future__ import annotations

import time

from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.result import best_index
from wmr_ocp.switched.model import discretization, set_formulation
from wmr_ocp.switched.model.points import restore, snapshot
from wmr_ocp.switched.solving.starts.plan import StartRecord, StartStrategy, make_record
from wmr_ocp.switched.solving.starts.serial import one_start

COARSE_N = 16
"""Grids of at most this many intervals get the random switched schedules (there they
found the better optima, at about one cold solve each); finer grids get the penalty
start (it never won on the coarse ones, where it cost two to three cold solves; on the
finer ones it always did, at about one)."""


def auto_plan(strategy: StartStrategy, N: int, formulation: str = "hard") -> list:
    """The starts of ``auto:K`` on a grid of ``N`` intervals, as ``(kind, seed)`` pairs
    (the restart comes after them)."""
    if N <= COARSE_N:
        return [("linear", None)] + [
            ("sequence", [strategy.seed, i]) for i in range(2, strategy.starts, 2)
        ]
    # With the penalty formulation every start runs the continuation already.
    return [("penalty" if formulation == "hard" else "linear", None)]


def run_auto(m, backend: Backend, formulation, weights, strategy, on_start) -> tuple:
    """The starts of :func:`auto_plan` and the restart; the best point is left in ``m``.

    Returns
    -------
    (result, stages, records)
    """
    N = discretization(m).N
    given = snapshot(m)
    records: list[StartRecord] = []
    best: dict = {}
    first: dict = {}

    def attempt(kind, seed, point) -> bool:
        """One cold start from ``point``; kept if it beats the best (True then)."""
        t = time.perf_counter()
        restore(m, point)
        backend.forget_multipliers(m)  # every start is a cold start
        res, stages, iters, prep = one_start(m, backend, kind, seed, formulation, weights)
        rec = make_record(len(records), kind, seed, N, res, iters, time.perf_counter() - t, prep)
        records.append(rec)
        if on_start is not None:
            on_start(rec)
        if not records[1:]:  # the first start: its failure is the result if all fail
            first.update(res=res, stages=stages, values=snapshot(m))
        old = [best["res"]] if best else []
        if best_index([*old, res]) != len(old):
            return False
        best.update(res=res, stages=stages, index=rec.index, values=snapshot(m))
        best["lam"] = backend.multipliers(m)
        return True

    for kind, seed in auto_plan(strategy, N, formulation):
        attempt(kind, seed, given)
    if not best:  # every start failed: the first one's result says why
        records[0].chosen = True
        restore(m, first["values"])
        set_formulation(m, formulation)
        return first["res"], first["stages"], records
    attempt("restart", None, best["values"])
    restore(m, best["values"])
    set_formulation(m, formulation)
    backend.prepare(m)
    backend.set_multipliers(m, best["lam"])
    records[best["index"]].chosen = True
    return best["res"], best["stages"], records
