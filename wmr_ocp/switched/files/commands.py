"""What ``wmr-ocp solve`` and ``wmr-ocp run`` do with a problem file (any switched problem).

The command line checks the flags and calls :func:`solve_problem` or :func:`run_problem`
with plain values; they write the same files as for the robot's scenarios:

* solve: ``summary.json`` (status, objective, times, metrics, mode domain, the start
  strategy and its starts, the published values and the relative error, and the value of
  the sum-up-rounded switched schedule with its switches), ``solution.csv``
  (:meth:`~wmr_ocp.switched.results.solution.Solution.to_dataframe`) and ``plan.png``;
* run: ``steps.csv`` and ``trajectory.csv`` (as the run goes), ``summary.json`` and
  ``closed_loop.png``, against :class:`~wmr_ocp.switched.loop.plants.VectorFieldPlant`;
  for a declaration with regimes against their exact plant
  (:class:`~wmr_ocp.switched.loop.filippov.FilippovPlant`), with ``events.csv``.

A solve of a declaration with regimes adds ``regimes`` to ``summary.json``: the regime
formulation, the eps schedule of its continuation and the switches of the solution
(:func:`~wmr_ocp.switched.results.regimes.regimes_summary`). Under the ``exact``
formulation (the default) the fixed-grid solve is followed by the phase model's, whose
switches are located exactly (:func:`~wmr_ocp.switched.solving.phases.locate_switches`):
the summary's objective, status and ``solution.csv`` are then the phase model's, on its
own grid, and the fixed grid's are kept under ``regimes.exact.fixed_grid``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import Figures, write_csv, write_text
from wmr_ocp.switched.backends import BOUND_KIND, SolverConfig, SolveResult, solver_config
from wmr_ocp.switched.files.problemfile import ProblemFile, build_problem
from wmr_ocp.switched.files.schedule_file import (
    evaluate_schedule_continuous,
    grid_pieces,
    merged,
    sto_pieces,
    write_schedule,
)
from wmr_ocp.switched.loop import FilippovPlant, VectorFieldPlant, run_closed_loop
from wmr_ocp.switched.loop.plants import plant_frame
from wmr_ocp.switched.model import discretization, target_error
from wmr_ocp.switched.results import Solution, plot_solution, save_figure
from wmr_ocp.switched.results.plots import figure_path, mark_events
from wmr_ocp.switched.results.regimes import regimes_summary
from wmr_ocp.switched.solving import (
    DEFAULT_PENALTY_WEIGHTS,
    StartRecord,
    StartStrategy,
    solve,
)
from wmr_ocp.switched.solving.continuation import eps_widths, has_regimes, set_minlp_domain
from wmr_ocp.switched.solving.phases import locate_switches
from wmr_ocp.switched.solving.schedules import relaxed_from_schedule, switched_schedule
from wmr_ocp.switched.solving.switching import check_switch_times


def solve_minlp(m, cfg: SolverConfig) -> dict:
    """Solve a model as the mixed-integer problem (alpha in {0, 1}); the summary's part
    that says so: the mode domain and what the solver's bound is worth. A model with
    regimes is solved once, at the last width of its eps schedule."""
    set_minlp_domain(m)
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
    penalty_weights: Sequence[float] = DEFAULT_PENALTY_WEIGHTS,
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
    outcome = solve(
        m,
        cfg,
        strategy or "linear",
        formulation=formulation,
        penalty_weights=penalty_weights,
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
    rounding: str = "sur",
    max_switches: int | None = None,
    min_dwell: float | None = None,
    switch_times: bool = False,
    on_saved: Callable[[str], None] | None = None,
    regimes: dict | None = None,
    fmt: str = "png",
) -> dict:
    """Solve a problem file and write ``summary.json``, ``solution.csv`` and ``plan.png``
    (``plan.<fmt>``: ``png``, ``pdf`` or ``svg``).

    A relaxed solution is then rounded to a switched schedule (``rounding``: ``sur``, or
    ``cia`` with ``max_switches`` and ``min_dwell``), costed, and with ``switch_times``
    its switching times optimized (:func:`~wmr_ocp.switched.solving.schedules.switched_schedule`;
    ``summary.json``'s ``rounding``). ``regimes`` changes fields of the declaration's
    :class:`~wmr_ocp.switched.model.regimes.Regimes` (``formulation``, ``eps``).
    ``summary.json`` is first written without the rounding, so that an interrupt (or a
    failure) of it loses nothing of the solve; ``on_saved`` is then told what is on disk.

    Returns
    -------
    dict
        The summary (as written).
    """
    if switch_times:
        check_switch_times(pf.declaration())
    m = pf.build(N, scheme, regimes=regimes)
    disc = discretization(m)
    res, stages, part = solve_model(
        m,
        cfg,
        integer=integer,
        formulation=formulation,
        strategy=strategy,
        rebuild=functools.partial(build_problem, str(pf.path), scheme=disc.scheme, regimes=regimes),
        workers=workers,
        on_start=on_start,
    )
    sol = Solution.of_solve(m, res)
    res.metrics = sol.metrics
    located, refused = None, None
    if has_regimes(m) and m.ocp.regimes.formulation == "exact" and not integer and res.success:
        # Pass two: the switches of the fixed grid's regime sequence located exactly.
        try:
            exact = locate_switches(m, cfg.backend())
        except WmrOcpError as exc:  # a sequence the phase model cannot take: said below
            exact, refused = None, str(exc)
        located = None if exact is None else exact.to_dict()
        if exact is not None and exact.success:
            fixed_grid = {"objective": res.objective, "status": res.status}
            res = exact.result
            sol = exact.solution
            res.metrics = sol.metrics
            located["fixed_grid"] = fixed_grid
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
    summary |= target_record(m.ocp, [sol.states[s][-1] for s in m.ocp.states])
    ref = pf.published["integer" if integer else "relaxed"]
    if ref is not None and res.success:
        summary["relative_error"] = abs(res.objective - ref) / abs(ref)
    if has_regimes(m):
        widths = eps_widths(m)[-1:] if integer else eps_widths(m)
        summary["regimes"] = regimes_summary(m, widths, pf.switch_times, located)
        if refused is not None:  # the fixed grid's switches stand, marked approximate
            summary["regimes"]["exact_refused"] = refused
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "solution.csv", sol.to_dataframe())
    free = m.ocp.free_time is not None and not has_regimes(m)
    if (not integer or free) and res.success:
        # The solve is safe on disk before the rounding, which may take long
        # (CIA, the switching times) and may be interrupted.
        write_text(out / "summary.json", dumps_json(summary) + "\n")
        if on_saved is not None:
            kind = "integer" if integer else "relaxed"
            on_saved(f"kept {out}/solution.csv and {out}/summary.json (the {kind} solve)")
        # A switched schedule from the relaxed solution: rounded, then costed (the rest
        # solved again: a simulation when the problem has no continuous controls).
        # (``switches`` stays the relaxed solution's, as in every other summary.)
        # Under a free final time a schedule fixed on the grid keeps one degree of
        # freedom (T_f) for every hard target: its value is its switching times'. (So
        # an integer solve, its switches on the grid, gets them too: its schedule is
        # the first seed.)
        # (the re-solves are NLPs: an integer solve's MINLP solver would not take them)
        nlp = solver_config("ipopt").backend() if integer else cfg.backend()
        schedule, w = switched_schedule(
            m,
            nlp,
            rounding,
            max_switches=max_switches,
            min_dwell=min_dwell,
            switch_times=switch_times or free,
        )
        write_switched_schedule(out, m, schedule, w, pf, summary)
        summary |= {
            "switched_objective": schedule.resolved_objective,
            "switched_status": schedule.resolved_status,
            "switched_success": schedule.resolved_success,
            "switched_switches": schedule.switches,
            "rounding": schedule.to_dict(),
        }
        if free:
            summary |= {
                "switched_objective": schedule.sto_objective,
                "switched_status": schedule.sto_status,
                "switched_success": schedule.sto_objective is not None,
                "switched_switches": schedule.sto_switches,
                "switched_by": "switching times (free final time)",
            }
            better = schedule.sto_objective
            if (
                not integer
                and better is not None
                and better < res.objective - 1e-6 * abs(res.objective)
            ):
                # The switching times found a schedule the relaxed solve missed: solved
                # again from it, the relaxed problem leaves its local optimum.
                again = relaxed_from_schedule(m, schedule.sto, nlp)
                if again is not None:
                    before = {"objective": res.objective, "status": res.status}
                    res, sol = again, Solution.from_model(m)
                    res.metrics = sol.metrics
                    summary |= res.to_dict() | {"relaxed_from_switched": before}
                    if ref is not None:
                        summary["relative_error"] = abs(res.objective - ref) / abs(ref)
                    write_csv(out / "solution.csv", sol.to_dataframe())
    write_text(out / "summary.json", dumps_json(summary) + "\n")  # the solve finished
    figures = Figures()  # after the data: a figure that cannot be written loses nothing
    if plot:
        title = f"{pf.name}: N = {disc.N}, {disc.scheme}, {part['mode_domain']}"
        unit = "s" if pf.time == "seconds" else None
        figures.write(
            figure_path(out, "plan", fmt),
            lambda p: save_figure(
                plot_solution(sol, title=f"{title}; J = {res.objective:.6g}", time_unit=unit)[0],
                p,
            ),
        )
    figures.check(f"summary.json and solution.csv are in {out}/")
    return summary


def problem_plant(pf: ProblemFile) -> VectorFieldPlant | FilippovPlant:
    """The plant of a problem file's closed loop: its own vector field, integrated; for
    a declaration with regimes the exact plant of its regimes, of the file's
    ``plant_problem()`` if it has one (a model mismatch).

    Raises
    ------
    WmrOcpError
        For a vector field the plant cannot evaluate at its own time (a UserCodeError)
        or a horizon it cannot sample, naming the file.
    """
    ocp = pf.plant_declaration()
    with pf.in_file():
        return FilippovPlant(ocp) if ocp.regimes is not None else VectorFieldPlant(ocp)


def run_problem(
    pf: ProblemFile,
    cfg: SolverConfig,
    out: Path,
    *,
    N: int | None = None,
    steps: int | None = None,
    window: int | None = None,
    realization: str = "duty_cycle",
    strategy=None,
    policy: str = "converged",
    delay: str = "none",
    deadline: float | None = None,
    time_base: str | None = None,
    max_switches: int | None = None,
    plot: bool = True,
    on_step=None,
    plant: VectorFieldPlant | None = None,
    plan_cache: str = "off",
    fmt: str = "png",
) -> dict:
    """The closed loop of a problem file against its own vector field (``plant``, by
    default :func:`problem_plant`), its steps solved by the step ``policy``, the weights
    realized by ``realization`` (``cia``: with at most ``max_switches`` switches); writes
    ``steps.csv``, ``trajectory.csv``, ``summary.json`` and ``closed_loop.png``
    (``closed_loop.<fmt>``: ``png``, ``pdf`` or ``svg``). ``plan_cache``: the first plan
    from and into the plan cache (:class:`~wmr_ocp.switched.loop.ClosedLoop`).
    ``time_base``: what the problem's time is (``abstract`` or ``seconds``; by default the
    file's ``META["time"]``)."""
    ocp = pf.declaration()
    plant = problem_plant(pf) if plant is None else plant
    m = pf.build(N)
    with pf.in_file():  # the plant's integration of the file's field, for one
        run = run_closed_loop(
            m,
            cfg,
            plant,
            policy=policy,
            steps=steps,
            window=window,
            realization=realization,
            start=strategy or "linear",
            on_step=on_step,
            out_dir=out,
            delay=delay,
            deadline=deadline,
            time_base=time_base or pf.time,
            plan_cache=plan_cache,
            max_switches=max_switches,
        )
    z = plant.state()
    summary = {
        "problem": pf.name,
        "problem_file": str(pf.path),
        "final_state": dict(zip(ocp.states, z.tolist(), strict=True)),
        "final_error": target_error(ocp, z),
        **run.summary(),
    }
    summary |= target_record(ocp, z)
    if ocp.free_time is not None:  # the time the plans took, step by step
        summary["final_time"] = float(run.grid[len(run.steps)])
    frame = plant_frame(plant, "at the end of the run")
    applied = Solution.from_closed_loop(frame, run.steps, run.grid, m.K, m.KU)
    if run.pieces:  # what the plant was sent, as a schedule
        write_schedule(out / "schedule.csv", merged(run.pieces), list(m.KU))
    if len(run.steps) == discretization(m).N:
        # The declaration's own cost along what was applied, beside the first plan's.
        cost = applied_cost(pf, discretization(m).N, applied)
        plan = run.steps[0]["objective"]
        summary |= {
            "closed_loop_cost": cost,
            "plan_objective": plan,
            "cost_ratio": cost / plan if plan else None,
        }
    if ocp.regimes is not None:  # the controller's regime formulation
        # The closed loop's steps solve on the fixed grid: "exact" declarations step with
        # smoothing (a phase re-solve per step would cost more than a step's budget).
        summary["regimes"] = {
            "formulation": "smoothing"
            if ocp.regimes.formulation == "exact"
            else ocp.regimes.formulation,
            "eps_schedule": eps_widths(m),  # (the grid rule's plan, once decided)
            "declared_formulation": ocp.regimes.formulation,
        }
    if isinstance(plant, FilippovPlant):
        events = plant.events_frame()
        write_csv(out / "events.csv", events)
        summary["regime_events"] = events.to_dict(orient="records")
        summary["final_regime"] = plant.regime
    write_text(out / "summary.json", dumps_json(summary) + "\n")  # the run finished
    figures = Figures()  # after the data: a figure that cannot be written loses nothing
    if plot:
        # What was applied (each step's weights and controls, the plant's states), not
        # the last plan, whose past intervals are pinned and say nothing of the run.
        title = f"{pf.name}: closed loop, the plant and the applied weights and controls"
        unit = "s" if (time_base or pf.time) == "seconds" else None
        figures.write(
            figure_path(out, "closed_loop", fmt),
            lambda p: save_figure(_closed_loop_figure(applied, title, frame, plant, unit), p),
        )
    figures.check(f"the run's data and summary.json are in {out}/")
    return summary


TARGET_RTOL = 2e-2
"""A target counts as reached within this share of its scale (the larger of 1, the
target's norm and its distance from the initial state). A soft target's penalty always
leaves a residual of order 1 / weight (1e-2 at the weight 100 of the tests' problems):
that is the penalty at work, not a miss; a horizon that cannot reach the target leaves
one of order 1 (``target_error`` has the number either way)."""


def target_record(ocp, z) -> dict:
    """``target_error`` (the distance of the final state ``z`` from the fixed entries of
    the target) and ``target_reached``; nothing for a declaration without a fixed
    target."""
    err = target_error(ocp, np.asarray(z, dtype=float))
    if err is None:
        return {}
    fixed = [(v, z0) for v, z0 in zip(ocp.target, ocp.z0, strict=True) if v is not None]
    scale = max(1.0, math.hypot(*(v for v, _ in fixed)), math.hypot(*(v - a for v, a in fixed)))
    return {"target_error": float(err), "target_reached": bool(err <= TARGET_RTOL * scale)}


def write_switched_schedule(out: Path, m, schedule, w, pf: ProblemFile, summary: dict) -> None:
    """``schedule.csv`` of a solve's switched schedule (the switching times' if they
    were optimized, else the rounded one with its re-solved controls), and its
    continuous-time evaluation as ``summary["schedule"]``."""
    if schedule.sto is not None and schedule.sto.success:
        pieces, source = sto_pieces(schedule.sto), "switching times"
    else:
        r = schedule.resolved
        sol = r.solution if r is not None and r.success else Solution.from_model(m)
        pieces, source = grid_pieces(w, sol.t, sol.controls, list(m.K)), "rounded"
    write_schedule(out / "schedule.csv", pieces, list(m.KU))
    record = {"source": source, "pieces": len(pieces), "file": "schedule.csv"}
    try:
        record |= evaluate_schedule_continuous(pf, pieces)
    except WmrOcpError as exc:  # a plant that cannot run it: said, the file stands
        record["evaluation_error"] = str(exc)
    summary["schedule"] = record


def applied_cost(pf: ProblemFile, N: int, applied: Solution) -> float:
    """The declaration's cost of an applied closed loop: the model's objective (the
    scheme's quadrature of the running and path costs, the terminal terms, the time
    cost) at the plant's states on the step grid and each step's applied weights and
    controls; the plan's objective is the same sum at the plan's values."""
    m = pf.build(N)
    disc = discretization(m)
    nominal = list(disc.grid)
    if getattr(m.ocp, "free_time", None) is not None:
        m.tf.set_value(float(applied.t[-1]), skip_validation=True)
    for s in m.S:
        for t, v in zip(nominal, applied.states[s], strict=True):
            m.z[s, t].set_value(float(v), skip_validation=True)
    for i, p in enumerate(disc.first_points):
        for k_i, k in enumerate(m.K):
            m.alpha[k, p].set_value(float(applied.alpha[i, k_i]), skip_validation=True)
        for k, c in m.KU:
            m.u[k, c, p].set_value(float(applied.controls[(k, c)][i]), skip_validation=True)
    return float(pyo.value(m.obj))


def _closed_loop_figure(applied: Solution, title: str, frame, plant, time_unit=None):
    """The closed loop's figure, with the exact plant's regime events marked."""
    fig, axes = plot_solution(applied, title=title, closed_loop=frame, time_unit=time_unit)
    if isinstance(plant, FilippovPlant):
        mark_events(axes, plant.events_frame().to_dict(orient="records"))
    return fig
