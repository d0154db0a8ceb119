"""What ``wmr-ocp solve`` and ``wmr-ocp run`` do with a problem file (any switched problem).

The command line checks the flags and calls :func:`solve_problem` or :func:`run_problem`
with plain values; they write the same files as for the robot's scenarios:

* solve: ``summary.json`` (status, objective, times, metrics, mode domain, the start
  strategy and its starts, the published values and the relative error, and the value of
  the sum-up-rounded switched schedule with its switches), ``solution.csv``
  (:meth:`~wmr_ocp.switched.solution.Solution.to_dataframe`) and ``plan.png``;
* run: ``steps.csv`` and ``trajectory.csv`` (as the run goes), ``summary.json`` and
  ``closed_loop.png``, against :class:`~wmr_ocp.switched.vfplant.VectorFieldPlant`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import write_csv, write_text
from wmr_ocp.switched.discretize import discretization, set_mode_domain
from wmr_ocp.switched.horizon import run_closed_loop
from wmr_ocp.switched.plots import plot_solution, save_figure
from wmr_ocp.switched.problemfile import ProblemFile, build_problem
from wmr_ocp.switched.solution import Solution
from wmr_ocp.switched.solve import DEFAULT_C4, round_and_resolve
from wmr_ocp.switched.solvers.registry import BOUND_KIND, SolverConfig
from wmr_ocp.switched.solvers.result import SolveResult
from wmr_ocp.switched.starts import StartRecord, StartStrategy, solve_with_start
from wmr_ocp.switched.vfplant import VectorFieldPlant


def solve_minlp(m, cfg: SolverConfig) -> dict:
    """Solve a model as the mixed-integer problem (alpha in {0, 1}); the summary's part
    that says so: the mode domain and what the solver's bound is worth."""
    set_mode_domain(m, "minlp")
    res = cfg.backend().solve(m)
    return {
        "result": res,
        "mode_domain": "minlp",
        "bound_kind": BOUND_KIND.get(cfg.name, "none"),
        "start_strategy": None,
        "starts": [],
    }


def solve_model(
    m,
    cfg: SolverConfig,
    *,
    integer: bool = False,
    formulation: str = "hard",
    c4: Sequence[float] = DEFAULT_C4,
    strategy: str | StartStrategy | None = None,
    rebuild: Callable[[int], pyo.Block] | None = None,
    workers: int = 1,
    on_start: Callable[[StartRecord], None] | None = None,
) -> tuple[SolveResult, list[SolveResult], dict]:
    """Solve a discretized model as the command line does: the mixed-integer problem with
    ``integer``, else the embedded one with the start strategy.

    Returns
    -------
    (result, penalty stages, summary part: mode domain, bound kind, starts)
    """
    if integer:
        part = solve_minlp(m, cfg)
        return part.pop("result"), [], part
    outcome = solve_with_start(
        m,
        cfg.backend(),
        formulation,
        c4,
        strategy=strategy or "linear",
        rebuild=rebuild,
        workers=workers,
        on_start=on_start,
    )
    part = {"mode_domain": "embedded", "bound_kind": "none", **outcome.summary()}
    return outcome.result, outcome.stages, part


def solve_problem(
    pf: ProblemFile,
    cfg: SolverConfig,
    out: Path,
    *,
    N: int | None = None,
    scheme: str | None = None,
    formulation: str = "hard",
    strategy=None,
    workers: int = 1,
    integer: bool = False,
    plot: bool = True,
    on_start=None,
) -> dict:
    """Solve a problem file and write ``summary.json``, ``solution.csv`` and ``plan.png``.

    Returns
    -------
    dict
        The summary (as written).
    """
    m = pf.build(N, scheme)
    disc = discretization(m)
    res, stages, part = solve_model(
        m,
        cfg,
        integer=integer,
        formulation=formulation,
        strategy=strategy,
        rebuild=functools.partial(build_problem, str(pf.path), scheme=disc.scheme),
        workers=workers,
        on_start=on_start,
    )
    sol = Solution.from_model(m)
    res.metrics = sol.metrics
    summary = res.to_dict() | {
        "problem": pf.name,
        "problem_file": str(pf.path),
        "N": disc.N,
        "scheme": disc.scheme,
        "formulation": formulation,
        "stages": [s.to_dict() for s in stages],
        **part,
        "published": pf.published,
        "source": pf.source,
    }
    ref = pf.published["integer" if integer else "relaxed"]
    if ref is not None and res.success:
        summary["relative_error"] = abs(res.objective - ref) / abs(ref)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "solution.csv", sol.to_dataframe())
    if plot:
        title = f"{pf.name}: N = {disc.N}, {disc.scheme}, {part['mode_domain']}"
        fig, _ = plot_solution(sol, title=f"{title}; J = {res.objective:.6g}")
        save_figure(fig, out / "plan.png")
    if not integer and res.success:
        # A switched schedule from the relaxed solution: sum-up rounding, then the rest
        # solved again (a simulation when the problem has no continuous controls).
        # (``switches`` stays the relaxed solution's, as in every other summary.)
        switched, _, switches = round_and_resolve(m, cfg.backend(), formulation)
        summary |= {
            "switched_objective": switched.objective,
            "switched_status": switched.status,
            "switched_success": switched.success,
            "switched_switches": switches,
        }
    write_text(out / "summary.json", dumps_json(summary) + "\n")  # last: the run finished
    return summary


def problem_plant(pf: ProblemFile) -> VectorFieldPlant:
    """The plant of a problem file's closed loop: its own vector field, integrated.

    Raises
    ------
    WmrOcpError
        For a vector field the plant cannot evaluate at its own time (a UserCodeError)
        or a horizon it cannot sample, naming the file.
    """
    with pf.in_file():
        return VectorFieldPlant(pf.declaration())


def run_problem(
    pf: ProblemFile,
    cfg: SolverConfig,
    out: Path,
    *,
    steps: int | None = None,
    window: int | None = None,
    realization: str = "duty_cycle",
    strategy=None,
    plot: bool = True,
    on_step=None,
    plant: VectorFieldPlant | None = None,
) -> dict:
    """The closed loop of a problem file against its own vector field (``plant``, by
    default :func:`problem_plant`); writes ``steps.csv``, ``trajectory.csv``,
    ``summary.json`` and ``closed_loop.png``."""
    ocp = pf.declaration()
    plant = problem_plant(pf) if plant is None else plant
    m = pf.build()
    with pf.in_file():  # the plant's integration of the file's field, for one
        run = run_closed_loop(
            m,
            cfg.backend(),
            plant,
            steps=steps,
            window=window,
            realization=realization,
            start=strategy or "linear",
            on_step=on_step,
            out_dir=out,
        )
    z = plant.state()
    target = ocp.target or (None,) * len(ocp.states)
    err = [z[i] - v for i, v in enumerate(target) if v is not None]
    times = np.array([r["solve_time_s"] for r in run.steps])
    summary = {
        "problem": pf.name,
        "problem_file": str(pf.path),
        "final_state": dict(zip(ocp.states, z.tolist(), strict=True)),
        "final_error": float(np.linalg.norm(err)) if err else None,
        "steps": len(run.steps),
        "failed_steps": int(sum(bool(r["fallback"]) for r in run.steps)),
        "wall_time_s": run.wall_time_s,
        "initial_plan_s": run.initial_plan_s,
        "median_step_s": float(np.median(times)),
        "max_step_s": float(np.max(times)),
        "translations": run.translations,
        "start_strategy": run.start_strategy,
        "starts": [r.to_dict() for r in run.starts],
    }
    if plot:
        # What was applied (each step's weights and controls, the plant's states), not
        # the last plan, whose past intervals are pinned and say nothing of the run.
        frame = plant.frame()
        applied = Solution.from_closed_loop(frame, run.steps, run.grid, m.K, m.KU)
        title = f"{pf.name}: closed loop, the applied schedule and the plant (dotted)"
        fig, _ = plot_solution(applied, title=title, closed_loop=frame)
        save_figure(fig, out / "closed_loop.png")
    write_text(out / "summary.json", dumps_json(summary) + "\n")  # last: the run finished
    return summary
