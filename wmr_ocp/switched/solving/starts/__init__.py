"""Start strategies for the embedded solve: where a cold NLP solve begins.

The embedded problem of a switched system is a nonconvex NLP, and a local solver such as
IPOPT stops at the local optimum next to its start. The strategies below give the solve
better starts and keep the best local optimum found:

* ``linear``: one solve from the model's current point (the builder's straight line from
  ``z0`` to the target, ``alpha = 1/K``, zero controls): the plain cold solve;
* ``penalty``: the quadratic penalty continuation (26)-(27) from that point, used as a
  globalizer (its early stages hardly enforce the state equations, so the path is free to
  take a better shape), then the asked formulation from its end point;
* ``grid`` (or ``grid:L``): continuation in the grid: solve on ``N / 2**L`` intervals, put
  the solution on the next grid, ``N / 2**(L-1)``, as its start, and so on up to ``N``
  (``L = 3`` by default: N/8, N/4, N/2, N). States are interpolated linearly between the
  coarse grid's time points; controls and mode weights, piecewise constant, take the value
  of the coarse interval that holds the fine interval's midpoint (exact when the fine grid
  refines the coarse one);
* ``multistart:K``: ``K`` starts, the best local optimum kept. Start 0 is ``linear``,
  start 1 ``penalty``; the others are drawn at random from
  ``numpy.random.default_rng([seed, i])``: even ones a random switched schedule (the
  horizon cut into 2-5 blocks of one mode each,
  :func:`~wmr_ocp.switched.model.points.randomize_sequence`),
  odd ones uniform mode weights followed by the penalty continuation like start 1; the
  controls uniform on the middle third of their bounds. A last ``restart`` solves once
  more from the best point, cold (which sometimes leaves it for a better one). The draw
  depends only on the seed and the start's index,
  so a result is reproduced from ``(strategy, seed)``. Starts run one after the other on
  the model itself (one translation per formulation), or in parallel worker processes
  when a ``rebuild`` function and ``workers > 1`` are given.

* ``auto`` (or ``auto:K``; the default): the starts that paid on the robot's cases,
  chosen by the grid's size: on grids of at most 16 intervals the last ``sequence``
  draw of ``multistart:K`` and a coarse start (the solution on ``N // 4`` intervals put
  on the grid, with ``rebuild``), each followed by a cold re-solve of its end point
  unless it ended more than 5 % above the best; on finer grids the ``penalty`` start
  and a cold re-solve of it (:mod:`~.auto` says what was measured). Its starts run one
  after the other on the model itself.

Each start is recorded as a :class:`StartRecord` (kind, seed, status, objective, time),
and the best one's values are left in the model.

The modules: :mod:`~.plan` (the strategies as data, the records), :mod:`~.serial`,
:mod:`~.parallel`, :mod:`~.grid` and :mod:`~.auto` (the ways to run them).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.registry import SolverConfig
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.model import discretization, set_formulation
from wmr_ocp.switched.solving.continuation import DEFAULT_PENALTY_WEIGHTS, check_penalty_weights
from wmr_ocp.switched.solving.starts.auto import run_auto
from wmr_ocp.switched.solving.starts.grid import run_grid
from wmr_ocp.switched.solving.starts.parallel import run_parallel
from wmr_ocp.switched.solving.starts.plan import (
    DEFAULT_START,
    MAX_STARTS,
    START_KINDS,
    StartOutcome,
    StartRecord,
    StartStrategy,
    parse_start,
    start_plan,
)
from wmr_ocp.switched.solving.starts.serial import restart, run_serial

__all__ = [
    "DEFAULT_START",
    "MAX_STARTS",
    "START_KINDS",
    "StartOutcome",
    "StartRecord",
    "StartStrategy",
    "parse_start",
    "solve",
    "start_plan",
]


def solve(
    m: pyo.Block,
    solver: Backend | SolverConfig,
    strategy: str | StartStrategy = "linear",
    *,
    formulation: str = "hard",
    penalty_weights: Sequence[float] = DEFAULT_PENALTY_WEIGHTS,
    rebuild: Callable[[int], pyo.Block] | None = None,
    workers: int = 1,
    on_start: Callable[[StartRecord], None] | None = None,
) -> StartOutcome:
    """Solve a discretized model with a start strategy; the best point stays in ``m``.

    Parameters
    ----------
    m
        A discretized model (its current point is the ``linear`` start).
    solver
        A backend, or a solver configuration (a backend is made from it).
    strategy
        A :class:`StartStrategy` or its text (see :func:`parse_start`): ``"linear"``,
        ``"penalty"``, ``"grid[:L]"``, ``"multistart:K"``, ``"auto[:K]"`` (the default
        of the command line).
    formulation
        ``"hard"`` (the state equations as constraints) or ``"penalty"`` (the
        continuation (26)-(27) over ``penalty_weights``): every start ends with it.
    penalty_weights
        The weights ``c4`` of the continuation, in order.
    rebuild
        ``rebuild(N)``: a new discretized model of the same declaration on ``N``
        intervals. Needed by ``grid``, and by parallel starts (each worker builds its
        own; it must be picklable for those: a module-level function or a
        ``functools.partial`` of one); ``auto`` builds its coarse start with it
        (without it, that start is ``linear``).
    workers
        Parallel worker processes for ``multistart`` (1: one after the other on ``m``).
    on_start
        Called with each finished start's record (progress display).

    Returns
    -------
    StartOutcome
        The chosen result (its ``wall_time_s`` covers every start), the stages of its
        final solve, and every start's record.
    """
    if not isinstance(solver, SolverConfig | Backend):
        raise WmrOcpError(
            "solver must be a SolverConfig (solver_config('ipopt')) or a backend, got "
            f"{type(solver).__name__}"
        )
    discretization(m)  # a model that is not discretized (or not a model) is said here
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise WmrOcpError(f"workers must be an integer >= 1 (processes), got {workers!r}")
    backend = solver.backend() if isinstance(solver, SolverConfig) else solver
    strategy = parse_start(strategy)
    weights = check_penalty_weights(formulation, penalty_weights)
    t0 = time.perf_counter()
    if strategy.kind == "grid":
        res, stages, records = run_grid(
            m, backend, formulation, weights, strategy, rebuild, on_start
        )
    elif strategy.kind == "auto":
        res, stages, records = run_auto(
            m, backend, formulation, weights, strategy, on_start, rebuild
        )
    elif strategy.kind == "multistart" and workers > 1 and strategy.starts > 1:
        res, stages, records = run_parallel(
            m, backend, formulation, weights, strategy, rebuild, workers, on_start
        )
    else:
        res, stages, records = run_serial(m, backend, formulation, weights, strategy, on_start)
    if strategy.kind == "multistart" and strategy.starts > 1 and res.success:
        res, stages = restart(m, backend, formulation, weights, res, stages, records, on_start)
    set_formulation(m, formulation)
    total = SolveResult(**{**res.__dict__})
    total.wall_time_s = time.perf_counter() - t0
    if len(records) > 1:
        total.iterations = sum(r.iterations or 0 for r in records)
    return StartOutcome(total, stages, records, strategy)
