"""Backends that solve a Pyomo model with a solver bundled in the ``casadi`` wheel.

IPOPT (with MUMPS) and Bonmin. The model is translated to CasADi once per structure
(:mod:`wmr_ocp.solvers.translate`) and the compiled solver object is cached with it, so a
re-solve after changing mutable Params, fixed values or bounds costs only the solve.
"""

from __future__ import annotations

import time
import weakref

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from ..errors import WmrOcpError
from .output import bonmin_log_numbers, captured_output
from .result import SolveResult
from .translate import Translation, structure_signature, translate

IPOPT_STATUS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "acceptable",
    "Maximum_Iterations_Exceeded": "iteration_limit",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Maximum_WallTime_Exceeded": "time_limit",
    "Infeasible_Problem_Detected": "infeasible",
}
BONMIN_STATUS = {
    "SUCCESS": "optimal",
    "INFEASIBLE": "infeasible",
    "LIMIT_EXCEEDED": "time_limit",
    "MINLP_ERROR": "error",
    "CONTINUOUS_UNBOUNDED": "error",
}


class CasadiBackend:
    """A CasADi ``nlpsol`` plugin as a wmr_ocp solver.

    Parameters
    ----------
    name
        Registry name.
    plugin
        ``"ipopt"`` or ``"bonmin"``.
    options
        Options of the plugin (IPOPT's or Bonmin's own names).
    warm_start
        Pass the previous solve's multipliers and use IPOPT's warm-start point.
    """

    def __init__(self, name: str, plugin: str, options: dict, warm_start: bool = False) -> None:
        self.name = name
        self.plugin = plugin
        self.options = dict(options)
        self.warm_start = warm_start
        # One cache entry per model: the translation, the solver and the last multipliers.
        self._cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self.translations = 0  # how many translations this backend made (for tests)

    def _plugin_options(self, tr: Translation, warm: bool | None = None) -> dict:
        opts = dict(self.options)
        warm = self.warm_start if warm is None else warm
        if self.plugin == "ipopt":
            opts.setdefault("print_level", 0)
            opts.setdefault("sb", "yes")
            if warm:
                opts.setdefault("warm_start_init_point", "yes")
                opts.setdefault("warm_start_bound_push", 1e-6)
                opts.setdefault("warm_start_mult_bound_push", 1e-6)
                opts.setdefault("mu_init", 1e-4)
        else:
            opts.setdefault("print_level", 0)
        # inputs_check off: CasADi's own check counts variables with equal bounds as
        # equality constraints and warns "NLP is overconstrained" at every solve of a
        # shrinking MPC horizon (whose past intervals are pinned that way), which IPOPT
        # handles fine. The one check that matters, lbx <= ubx, is made in solve().
        out = {self.plugin: opts, "print_time": False, "inputs_check": False}
        if self.plugin == "bonmin":
            out["discrete"] = tr.discrete
        return out

    def _prepare(self, model) -> tuple[dict, float, float]:
        entry = self._cache.get(model)
        sig = structure_signature(model)
        if entry is not None and entry["tr"].signature == sig:
            return entry, 0.0, 0.0
        tr = translate(model)
        self.translations += 1
        t0 = time.perf_counter()
        nlp = {"x": tr.x, "p": tr.p, "f": tr.f, "g": tr.g}
        solver = ca.nlpsol(f"{self.name}_nlp", self.plugin, nlp, self._plugin_options(tr))
        compile_s = time.perf_counter() - t0
        entry = {"tr": tr, "solver": solver, "lam_x": None, "lam_g": None, "cold": None}
        self._cache[model] = entry
        return entry, tr.seconds, compile_s

    def solve(self, model: pyo.Block) -> SolveResult:
        """Solve ``model`` from its current variable values and load the result into it."""
        t_start = time.perf_counter()
        entry, translate_s, compile_s = self._prepare(model)
        tr: Translation = entry["tr"]
        if self.plugin != "bonmin" and any(tr.discrete):
            raise WmrOcpError(
                f"{self.name} is an NLP solver and the model has {sum(tr.discrete)} discrete "
                "variables (alpha in {0, 1}); use bonmin, bonmin_oa, scip or mindtpy"
            )
        solver = entry["solver"]
        lbx, ubx = tr.variable_bounds()
        lbg, ubg = tr.constraint_bounds()
        crossed = np.flatnonzero(lbx > ubx)
        if crossed.size:
            names = ", ".join(tr.variables[i].name for i in crossed[:5])
            raise WmrOcpError(
                f"{crossed.size} variables have a lower bound above their upper bound: {names}"
            )
        args = {
            "x0": np.clip(tr.variable_values(), lbx, ubx),
            "p": tr.parameter_values(),
            "lbx": lbx,
            "ubx": ubx,
            "lbg": lbg,
            "ubg": ubg,
        }
        if self.warm_start and entry["lam_x"] is not None:
            args["lam_x0"] = entry["lam_x"]
            args["lam_g0"] = entry["lam_g"]
        elif self.warm_start:
            # No multipliers yet: IPOPT's warm-start settings would hurt a cold start, so
            # the first solve uses a cold solver object on the same translation.
            if entry["cold"] is None:
                nlp = {"x": tr.x, "p": tr.p, "f": tr.f, "g": tr.g}
                entry["cold"] = ca.nlpsol(
                    f"{self.name}_cold", self.plugin, nlp, self._plugin_options(tr, warm=False)
                )
            solver = entry["cold"]
        t0 = time.perf_counter()
        log = ""
        try:
            if self.plugin == "bonmin":
                # Bonmin and Cbc print to the process's stdout whatever the print level;
                # the log is kept (it holds the node count and the bound) instead.
                with captured_output() as cap:
                    sol = solver(**args)
                log = cap.text
            else:
                sol = solver(**args)
            error = ""
        except RuntimeError as exc:  # an evaluation error inside the solver
            sol, error = None, str(exc)
        solve_s = time.perf_counter() - t0
        if self.plugin == "bonmin" and self.options.get("print_level", 0) > 0:
            print(log, end="")
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        table = IPOPT_STATUS if self.plugin == "ipopt" else BONMIN_STATUS
        normalized = table.get(status, "error")
        objective = float("nan")
        if sol is not None:
            x = np.array(sol["x"]).ravel()
            if np.all(np.isfinite(x)):
                tr.load(x)
                objective = tr.sense * float(sol["f"])
                entry["lam_x"] = np.array(sol["lam_x"]).ravel()
                entry["lam_g"] = np.array(sol["lam_g"]).ravel()
                self._load_duals(model, tr, entry["lam_g"])
            else:
                normalized, error = "error", "non-finite solution"
        iterations = stats.get("iter_count")
        found = bonmin_log_numbers(log) if log else {}
        return SolveResult(
            solver=self.name,
            status=status,
            normalized=normalized,
            objective=objective,
            wall_time_s=time.perf_counter() - t_start,
            translate_s=translate_s,
            compile_s=compile_s,
            solve_s=solve_s,
            iterations=int(iterations) if iterations is not None else None,
            message=error,
            bound=found.get("bound"),
            nodes=found.get("nodes"),
            log=log,
        )

    @staticmethod
    def _load_duals(model, tr: Translation, lam_g: np.ndarray) -> None:
        dual = getattr(model, "dual", None)
        if isinstance(dual, pyo.Suffix) and dual.import_enabled():
            for c, lam in zip(tr.constraints, lam_g.tolist(), strict=True):
                # CasADi's sign convention is the negative of Pyomo/IPOPT's .sol files.
                dual[c] = -lam

    def translation(self, model) -> Translation | None:
        """The cached translation of ``model``, if any."""
        entry = self._cache.get(model)
        return entry["tr"] if entry else None
