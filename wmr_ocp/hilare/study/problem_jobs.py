"""The study methods for a problem file (``problem = "x.py"`` in a study file).

The same methods as for the robot's scenarios, on any switched problem: ``embedded`` (the
start strategy, IPOPT or another NLP solver), ``minlp`` (alpha in {0, 1}; SCIP is started
from the rounded embedded solution), ``sur`` (sum-up rounding of the embedded solution,
the rest re-solved) and ``cia`` (combinatorial integral approximation under a switch limit,
:mod:`~wmr_ocp.hilare.study.schedule_jobs`). Each returns ``(result, extra columns)`` like
the robot's methods.
"""

from __future__ import annotations

import functools
import math
import time

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.study.schedule_jobs import cia_run, free_time, sur_columns, sur_free_time
from wmr_ocp.switched.backends.registry import solver_config
from wmr_ocp.switched.files.problemfile import build_problem, load_problem
from wmr_ocp.switched.model.discretize import set_mode_domain
from wmr_ocp.switched.results.solution import solved_metrics
from wmr_ocp.switched.solving import parse_start, solve
from wmr_ocp.switched.solving.continuation import set_minlp_domain, solve_formulation
from wmr_ocp.switched.solving.phases import locate_switches
from wmr_ocp.switched.solving.resolve import round_and_resolve, unfix_modes


def _embedded(run, backend=None):
    pf = load_problem(run.scenario_file)
    m = pf.build(run.N, run.scheme)
    cfg = solver_config(run.solver, run.options, local_files=False)
    backend = backend or cfg.backend()
    strategy = parse_start(run.start or "linear", seed=run.seed)
    rebuild = functools.partial(build_problem, run.scenario_file, scheme=run.scheme)
    out = solve(m, backend, strategy, formulation=run.state_equations, rebuild=rebuild)
    out.result.metrics = solved_metrics(m)
    return m, out, backend


def embedded(run) -> tuple:
    """The embedded row; for regimes of the ``exact`` formulation (the default), its
    switches located exactly, as ``wmr-ocp solve`` does: the row is then the phase
    model's, with the fixed grid's objective in ``J_fixed_grid`` and the largest switch
    time error estimate in ``switch_error_estimate``."""
    m, out, backend = _embedded(run)
    res, cols = out.result, out.columns()
    reg = m.ocp.regimes
    if reg is None or reg.formulation != "exact" or not res.success:
        return res, cols
    try:
        exact = locate_switches(m, backend)
    except WmrOcpError as exc:  # the fixed grid's row stands, with the reason
        res.message = f"exact pass refused: {exc}. {res.message}".strip()
        return res, cols
    if not exact.success:
        res.message = f"exact pass failed ({exact.result.status}). {res.message}".strip()
        return res, cols
    located = exact.result
    located.metrics = exact.solution.metrics
    located.wall_time_s += res.wall_time_s
    estimates = [w["error_estimate"] for w in exact.switches if w["error_estimate"] is not None]
    cols |= {
        "J_fixed_grid": res.objective,
        "switch_error_estimate": max(estimates) if estimates else None,
    }
    located.message = (
        f"switches located exactly ({len(exact.switches)}; fixed grid {res.objective:.8g}). "
        f"{located.message}"
    ).strip()
    return located, cols


def sur(run) -> tuple:
    m, out, backend = _embedded(run)
    emb = out.result
    extra = {"J_E": emb.objective, "reference_time_s": emb.wall_time_s, **out.columns()}
    if not emb.success:
        return emb, extra
    extra |= sur_columns(m)
    if free_time(m):
        res, cols = sur_free_time(m, backend, emb)
        return res, extra | cols
    res, moved, switches = round_and_resolve(m, backend, run.state_equations)
    res.metrics = solved_metrics(m)
    res.wall_time_s += emb.wall_time_s
    res.message = f"sum-up rounding ({moved} weights moved, {switches} switches). {res.message}"
    return res, extra


def cia(run) -> tuple:
    m, out, backend = _embedded(run)
    emb = out.result
    extra = {"J_E": emb.objective, "reference_time_s": emb.wall_time_s, **out.columns()}
    if not emb.success:
        return emb, extra
    res, cols = cia_run(run, m, backend, emb)
    return res, extra | cols


def minlp(run) -> tuple:
    extra: dict = {}
    pf = load_problem(run.scenario_file)
    m = pf.build(run.N, run.scheme)
    warm = run.solver == "scip"
    if warm:  # SCIP gets the rounded embedded solution as its first incumbent
        t0 = time.perf_counter()
        ipopt = solver_config("ipopt", local_files=False).backend()
        strategy = parse_start(run.start or "linear", seed=run.seed)
        out = solve(m, ipopt, strategy)
        start, _, _ = round_and_resolve(m, ipopt)
        unfix_modes(m)
        extra = {
            "J_E": out.result.objective if out.result.success else None,
            "J_start": start.objective if start.success else None,
            "reference_time_s": time.perf_counter() - t0,
            **out.columns(),
        }
    set_minlp_domain(m)  # with regimes: at the sharpest width, as the command line
    cfg = solver_config(run.solver, run.options, warm_start=warm, local_files=False)
    res = cfg.backend().solve(m)
    if math.isfinite(res.objective):
        res.metrics = solved_metrics(m)
        set_mode_domain(m, "embedded")
        again, _ = solve_formulation(m, solver_config("ipopt", local_files=False).backend())
        if again.success:
            extra["J_E_restart"] = again.objective
    return res, extra


METHODS = {"embedded": embedded, "minlp": minlp, "sur": sur, "cia": cia}
