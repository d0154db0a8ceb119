"""How many runs a study has, and roughly how long they take, counted from its axes.

Listing the runs (:meth:`~wmr_ocp.hilare.study.spec.StudySpec.runs`) makes and hashes one
object per run: with two long axes (3000 grid sizes and 1000 repetitions) that is three
million objects, minutes and gigabytes before the first line. The count here is
arithmetic on the axes (each method on the grids up to its ``N_max``), so the command
says the size, and refuses a very large study (:data:`~wmr_ocp.limits.MAX_STUDY_RUNS`),
before anything is listed.

The time is a rough guess, not a measurement: one embedded IPOPT solve takes about
:data:`SOLVE_S_PER_INTERVAL` per interval on case 1 (N = 80: 2.3 s; N = 10: 0.3 s), a
run adds :data:`RUN_S_BASE` for its model and translation, a start strategy solves
several times, and an MINLP run is guessed as :data:`MINLP_SOLVES` embedded solves, at
most its time limit. Other problems and solvers can be much faster or slower.
"""

from __future__ import annotations

from dataclasses import dataclass

from wmr_ocp.hilare.study.spec import MethodSpec, StudySpec
from wmr_ocp.switched.backends.registry import TIME_LIMIT_OPTION
from wmr_ocp.switched.solving.starts import parse_start

RUN_S_BASE = 0.5
"""Seconds of every run besides its solves: the model, its translation, the process."""

SOLVE_S_PER_INTERVAL = 0.03
"""Seconds of one embedded solve (IPOPT, hard state equations), per interval."""

PENALTY_SOLVES = 3.0
"""A penalty continuation, counted in hard solves (five weights, each from the last)."""

MINLP_SOLVES = 20.0
"""An MINLP run, counted in embedded solves (capped by the method's time limit)."""

STO_SOLVES = 3.0
"""A switching-time optimization, counted in embedded solves (two solves on a grid finer
than the original one)."""


@dataclass(frozen=True)
class StudySize:
    """The size of a study, before its runs are listed.

    Attributes
    ----------
    runs : int
        Number of runs (what :meth:`StudySpec.runs` would list).
    seconds : float
        Rough sum of the run times [s] (one worker).
    left_out : int
        Runs of the product of the axes and the methods that the methods' ``N_max``
        leave out.
    """

    runs: int
    seconds: float
    left_out: int


def _start_solves(start: str) -> float:
    strategy = parse_start(start or "linear")
    if strategy.kind == "multistart":  # most starts are followed by a continuation
        return 1.0 + PENALTY_SOLVES * (strategy.starts - 1)
    if strategy.kind == "penalty":
        return 1.0 + PENALTY_SOLVES
    if strategy.kind == "grid":  # the coarser grids together cost about one solve
        return 2.0
    if strategy.kind == "auto":  # measured: 1.6-2.8 cold solves (by iterations)
        return 2.0
    return 1.0


def run_seconds(study: StudySpec, method: MethodSpec, N: int, eq: str, warm: bool) -> float:
    """A rough guess of one run's wall time [s] (see the module's text)."""
    solve = SOLVE_S_PER_INTERVAL * N * (PENALTY_SOLVES if eq == "penalty" else 1.0)
    embedded = solve * _start_solves(method.start or study.start) + (solve if warm else 0.0)
    if method.formulation == "minlp":
        minlp = MINLP_SOLVES * solve
        limit = method.options.get(TIME_LIMIT_OPTION.get(method.solver, ""))
        if isinstance(limit, int | float) and limit > 0:
            minlp = min(minlp, float(limit))
        # SCIP is started from the rounded embedded solution.
        return RUN_S_BASE + minlp + (embedded if method.solver == "scip" else 0.0)
    if method.formulation == "sur":  # the re-solve with the rounded modes
        return RUN_S_BASE + embedded + solve
    if method.formulation == "cia":  # the schedule simulated and re-solved (CIA is fast)
        sto = STO_SOLVES * solve if method.switch_times else 0.0
        return RUN_S_BASE + embedded + 2 * solve + sto
    return RUN_S_BASE + embedded


def study_size(study: StudySpec) -> StudySize:
    """Count the runs of ``study`` and guess their time, without listing them.

    Parameters
    ----------
    study
        A validated study.

    Returns
    -------
    StudySize
        Equal in ``runs`` to ``len(study.runs())``, at the cost of a few loops over the
        axes.
    """
    per_grid = len(study.schemes) * study.repetitions
    runs = seconds = 0.0
    for meth in study.methods:
        Ns = [N for N in study.N if meth.N_max is None or N <= meth.N_max]
        runs += len(Ns) * len(study.state_equations) * len(study.warm_start)
        for N in Ns:
            for eq in study.state_equations:
                for warm in study.warm_start:
                    seconds += run_seconds(study, meth, N, eq, warm)
    full = len(study.N) * len(study.state_equations) * len(study.warm_start)
    total = int(runs) * per_grid
    return StudySize(
        runs=total,
        seconds=seconds * per_grid,
        left_out=full * len(study.methods) * per_grid - total,
    )
