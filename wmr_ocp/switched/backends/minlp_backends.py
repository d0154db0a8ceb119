"""MINLP backends reached through Pyomo: SCIP (``scip_persistent``) and MindtPy.

* **SCIP** (``pyscipopt``) is a global solver: its dual bound is a valid lower bound of
  the mixed-integer problem, even a nonconvex one, and its node count is real.
* **MindtPy** runs outer approximation with HiGHS (``appsi_highs``) as the MIP solver.
  Its NLP subsolver must be one of the names MindtPy accepts; no IPOPT executable comes
  from the package registries, so ``nlp_solver = "ipopt"`` goes through Pyomo's IPOPT
  (AMPL .nl/.sol) interface, and when no ``ipopt`` executable is found that interface is
  pointed at POUNCE's executable, which speaks the same protocol. On a nonconvex problem
  (the WMR's is) outer approximation is a heuristic: its "lower bound" is not a valid
  bound, and the default ``heuristic_nonconvex = true`` turns on MindtPy's own safeguards
  (slack variables and equality relaxation) for that case.

Both capture what the solver prints (see :mod:`wmr_ocp.switched.backends.output`) into
``SolveResult.log``.
"""

from __future__ import annotations

import logging
import math
import time
from typing import TYPE_CHECKING

import pyomo.environ as pyo
from pyomo.common import Executable

from wmr_ocp import interrupts
from wmr_ocp.switched.backends.nl_backend import TERMINATION_STATUS, solver_factory
from wmr_ocp.switched.backends.output import captured_output
from wmr_ocp.switched.backends.protocol import Stateless
from wmr_ocp.switched.backends.result import SolveResult, finite_number
from wmr_ocp.switched.model import mark_loaded

if TYPE_CHECKING:
    from wmr_ocp.switched.backends.registry import SolverConfig

_SCIP_STATUS = {
    "optimal": "optimal",
    "timelimit": "time_limit",
    "nodelimit": "iteration_limit",
    "totalnodelimit": "iteration_limit",
    "stallnodelimit": "iteration_limit",
    "gaplimit": "acceptable",
    "sollimit": "acceptable",
    "bestsollimit": "acceptable",
    "infeasible": "infeasible",
}


def _objective_value(model) -> float:
    obj = next(model.component_data_objects(pyo.Objective, active=True))
    return float(pyo.value(obj))


class ScipBackend(Stateless):
    """SCIP through Pyomo's ``scip_persistent`` interface.

    Parameters
    ----------
    config
        Its options are SCIP parameters by their own names (``"limits/time"``, ...); with
        ``warm_start`` SCIP is given the model's current values of every variable as a
        start solution (for example a switched point rounded from the embedded solution):
        SCIP checks it and keeps it as its first incumbent if it is feasible.
    """

    def __init__(self, config: SolverConfig) -> None:
        super().__init__(config)
        self.warm_start = config.warm_start

    def solve(self, model: pyo.Block) -> SolveResult:
        from pyomo.contrib.solver.solvers.scip.scip_persistent import ScipPersistent

        class _FullStart(ScipPersistent):
            # Pyomo's own MIP start passes the integer variables only; a switched point
            # of this problem is the whole trajectory, so every value is passed.
            # A complete solution, not a partial one: completing a partial solution of a
            # nonlinear problem is a sub-MINLP, and it used up the time limit here.
            def _mipstart(self):
                scip = self._solver_model
                sol = scip.createSol()
                for var, scip_var in self._pyomo_var_to_solver_var_map.items():
                    if var.value is not None:
                        scip.setSolVal(sol, scip_var, float(var.value))
                # Pyomo's persistent SCIP interface makes each mutable Param a SCIP
                # variable with equal bounds: the solution needs their values too.
                for par, scip_var in self._pyomo_param_to_solver_param_map.items():
                    scip.setSolVal(sol, scip_var, float(pyo.value(par)))
                # ... and the objective, an epigraph variable (obj_var >= f(x)).
                if self._obj_var is not None and self._objective is not None:
                    scip.setSolVal(sol, self._obj_var, float(pyo.value(self._objective)))
                self.start_accepted = bool(scip.addSol(sol, free=True))

        t0 = time.perf_counter()
        # The class behind SolverFactory("scip_persistent"), used through Pyomo's newer
        # solver API: it loads the best solution after a time limit too, and reports the
        # dual bound and the node count.
        solver = _FullStart()
        with interrupts.solver_call() as call:
            try:
                res = solver.solve(
                    model,
                    load_solutions=False,
                    raise_exception_on_nonoptimal_result=False,
                    warmstart_discrete_vars=self.warm_start,
                    solver_options=dict(self.options),
                )
            except Exception as exc:  # a model SCIP's interface cannot take, for example
                call.check()
                return SolveResult.failed(self.name, exc, time.perf_counter() - t0)
        self.translations += 1
        scip = solver._solver_model  # the pyscipopt Model behind the interface
        start = getattr(solver, "start_accepted", None)
        status = str(scip.getStatus())
        # SCIP catches SIGINT itself and ends with "userinterrupt": an interrupt.
        call.check(status)
        objective = math.nan
        if res.incumbent_objective is not None:
            res.solution_loader.load_vars()
            mark_loaded(model, self.name)
            objective = _objective_value(model)
        scip_time = float(res.timing_info.scip_time)
        return SolveResult(
            solver=self.name,
            status=status,
            normalized=_SCIP_STATUS.get(status, "error"),
            objective=objective,
            wall_time_s=time.perf_counter() - t0,
            translate_s=max(0.0, time.perf_counter() - t0 - scip_time),
            solve_s=scip_time,
            iterations=int(scip.getNLPIterations()),
            bound=finite_number(res.objective_bound),
            nodes=int(scip.getNTotalNodes()),
            log=str(res.solver_log or ""),
            message="; ".join(
                m
                for m in (
                    "" if objective == objective else "no feasible point found",
                    ""
                    if start is None
                    else f"start solution {'accepted' if start else 'rejected'}",
                )
                if m
            ),
        )


def mindtpy_nlp_executable() -> str:
    """The executable behind MindtPy's ``nlp_solver = "ipopt"``.

    A real ``ipopt`` when one is on the path; otherwise POUNCE's, which reads the same
    .nl files and takes the same ``key=value`` options. The choice is made through
    Pyomo's executable registry (``pyomo.common.Executable``) and holds for this process.
    """
    exe = Executable("ipopt")
    if exe.available():
        return str(exe.path())
    path = solver_factory("pounce").executable()
    exe.set_path(path)
    return str(path)


class MindtPyBackend(Stateless):
    """Pyomo's MindtPy (outer approximation by default) with HiGHS and an NLP solver.

    Parameters
    ----------
    config
        Its options are MindtPy's own (``strategy``, ``time_limit``, ``iteration_limit``,
        ``heuristic_nonconvex``, ...) plus ``nlp_tol`` and ``nlp_max_iter`` for the NLP
        subsolver.
    """

    def solve(self, model: pyo.Block) -> SolveResult:
        t0 = time.perf_counter()
        opts = dict(self.options)
        nlp_opts = {
            "tol": opts.pop("nlp_tol", 1e-8),
            "max_iter": opts.pop("nlp_max_iter", 3000),
        }
        kwargs = {
            "strategy": "OA",
            "mip_solver": "appsi_highs",
            "nlp_solver": "ipopt",
            "heuristic_nonconvex": True,
        } | opts
        kwargs["nlp_solver_args"] = {"options": nlp_opts}
        nlp_exe = mindtpy_nlp_executable() if kwargs["nlp_solver"] == "ipopt" else ""
        quiet = logging.getLogger("pyomo")
        level = quiet.level
        with interrupts.solver_call() as call:
            try:
                with captured_output() as cap:
                    quiet.setLevel(logging.ERROR)  # MindtPy's and Pyomo's chatter
                    try:
                        res = pyo.SolverFactory("mindtpy").solve(model, **kwargs)
                    finally:
                        quiet.setLevel(level)
            except Exception as exc:
                call.check()
                return SolveResult.failed(self.name, exc, time.perf_counter() - t0)
        self.translations += 1
        tc = res.solver.termination_condition
        call.check(str(tc))
        upper = finite_number(res.problem.upper_bound)
        objective = math.nan
        if upper is not None:  # MindtPy loads its best point into the model
            mark_loaded(model, self.name)
            objective = _objective_value(model)
        iters = finite_number(getattr(res.solver, "iterations", None))
        return SolveResult(
            solver=self.name,
            status=str(tc),
            normalized=TERMINATION_STATUS.get(tc, "error"),
            objective=objective,
            wall_time_s=time.perf_counter() - t0,
            solve_s=time.perf_counter() - t0,
            iterations=int(iters) if iters is not None else None,
            bound=finite_number(res.problem.lower_bound),
            log=cap.text,
            message=(
                f"{kwargs['strategy']} with MIP {kwargs['mip_solver']} and NLP "
                f"{kwargs['nlp_solver']} ({nlp_exe or 'own executable'})"
            ),
        )
