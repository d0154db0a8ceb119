"""The options each registered solver accepts: their types, ranges and choices.

One :class:`OptionSpec` per option of every backend, from the solvers' own option
documentation, narrowed where the installed build lacks a choice. The registry
(:mod:`~wmr_ocp.switched.backends.registry`) checks every option value against them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

INT_MAX = 2**31 - 1
"""Largest value of a C ``int`` option (IPOPT's ``Index``, Bonmin's and SCIP's ints): the
solvers document "+inf" but a larger value does not fit and wraps around."""


@dataclass(frozen=True)
class OptionSpec:
    """The values one solver option accepts.

    Attributes
    ----------
    kind : {"number", "integer", "string", "bool"}
        The TOML type: a number (an integer is fine), an integer, a string or true/false.
    low, high : float or None
        Bounds of a number or an integer (None: unbounded). Numbers must also be finite.
    low_open, high_open : bool
        Whether a bound is excluded (``(0, inf)``) or included (``[0, 12]``).
    choices : tuple of str
        The strings a string option accepts.
    why : str
        Why the choices or the range are narrower than the solver's own documentation
        (for example: not built into the installed solver).
    """

    kind: str
    low: float | int | None = None
    high: float | int | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    why: str = ""

    def allowed(self) -> str:
        """What the option accepts, in words (for error messages)."""
        if self.kind == "bool":
            return "true or false"
        if self.kind == "string":
            return "one of " + ", ".join(map(repr, self.choices))
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        if self.kind == "integer":  # all digits: 2147483647, not 2.14748e+09
            lo = lo if self.low is None else str(self.low)
            hi = hi if self.high is None else str(self.high)
        interval = f"{'(' if self.low_open or self.low is None else '['}{lo}, {hi}" + (
            ")" if self.high_open or self.high is None else "]"
        )
        what = "an integer" if self.kind == "integer" else "a finite number"
        return f"{what} in {interval}"

    def problem(self, value) -> str | None:
        """What is wrong with ``value`` (None when it is accepted)."""
        if self.kind == "bool":
            ok = isinstance(value, bool)
        elif self.kind == "string":
            ok = isinstance(value, str) and value in self.choices
        else:
            ok = not isinstance(value, bool) and isinstance(
                value, int if self.kind == "integer" else int | float
            )
            # (an int is finite; math.isfinite would overflow on a huge one)
            ok = ok and (isinstance(value, int) or math.isfinite(value))
            if ok and self.low is not None:
                ok = value > self.low if self.low_open else value >= self.low
            if ok and self.high is not None:
                ok = value < self.high if self.high_open else value <= self.high
        if ok:
            return None
        return f"must be {self.allowed()}, got {value!r}" + (f" ({self.why})" if self.why else "")


def _interval(kind: str, text: str) -> OptionSpec:
    """An option spec from the interval notation of the solvers' documentation,
    ``"(0, inf)"`` or ``"[0, 12]"``."""
    lo, hi = (v.strip() for v in text[1:-1].split(","))
    cast = int if kind == "integer" else float  # exact bounds of 64-bit integers
    return OptionSpec(
        kind,
        low=None if lo == "-inf" else cast(lo),
        high=None if hi in ("inf", "+inf") else cast(hi),
        low_open=text[0] == "(",
        high_open=text[-1] == ")",
    )


def _num(text: str) -> OptionSpec:
    return _interval("number", text)


def _int(text: str) -> OptionSpec:
    return _interval("integer", text)


def _str(*choices: str, why: str = "") -> OptionSpec:
    return OptionSpec("string", choices=choices, why=why)


_BOOL = OptionSpec("bool")
_YES_NO = _str("yes", "no")
_INT32 = f"[0, {INT_MAX}]"

# IPOPT 3.14 of the casadi wheel: the ranges and choices are the solver's own, printed by
# its option `print_options_documentation yes` (integers capped at INT_MAX). Where the
# wheel lacks a documented choice, only what it has is allowed: each was tried, and a
# missing one ends the solve with Invalid_Option and a garbage iteration count.
IPOPT_OPTIONS = {
    "tol": _num("(0, inf)"),
    "acceptable_tol": _num("(0, inf)"),
    "acceptable_iter": _int(_INT32),
    "max_iter": _int(_INT32),
    "max_cpu_time": _num("(0, inf)"),
    "max_wall_time": _num("(0, inf)"),
    "print_level": _int("[0, 12]"),
    "mu_strategy": _str("monotone", "adaptive"),
    "mu_init": _num("(0, inf)"),
    "linear_solver": _str(
        "mumps",
        "spral",
        why="the IPOPT of the casadi wheel has MUMPS and SPRAL only; the HSL solvers "
        "(ma27, ma57, ma77, ma86, ma97), pardiso and custom are not built in",
    ),
    "hessian_approximation": _str("exact", "limited-memory"),
    "nlp_scaling_method": _str(
        "gradient-based",
        "none",
        why="user-scaling needs scaling factors that the CasADi interface does not give, "
        "and equilibration-based needs HSL's MC19, which the casadi wheel does not have",
    ),
    "bound_push": _num("(0, inf)"),
    "bound_frac": _num("(0, 0.5]"),
    "constr_viol_tol": _num("(0, inf)"),
    "dual_inf_tol": _num("(0, inf)"),
    "compl_inf_tol": _num("(0, inf)"),
    "warm_start_init_point": _YES_NO,
    "warm_start_bound_push": _num("(0, inf)"),
    "warm_start_mult_bound_push": _num("(0, inf)"),
    "warm_start_bound_frac": _num("(0, 0.5]"),
    "warm_start_slack_bound_push": _num("(0, inf)"),
    "warm_start_slack_bound_frac": _num("(0, 0.5]"),
    "mumps_mem_percent": _int(_INT32),
    "fixed_variable_treatment": _str(
        "make_parameter", "make_parameter_nodual", "make_constraint", "relax_bounds"
    ),
    "sb": _YES_NO,  # "skip banner": undocumented; IPOPT reads it as yes/no
    "expect_infeasible_problem": _YES_NO,
    "obj_scaling_factor": _num("(-inf, inf)"),
}
# Bonmin 1.8 of the casadi wheel: ranges and choices from its `print_options_documentation
# yes`. Of the MILP solvers of B-OA, Cbc_Par and Cplex abort the whole process (tried).
BONMIN_OPTIONS = {
    "algorithm": _str("B-BB", "B-OA", "B-QG", "B-Hyb", "B-Ecp", "B-iFP"),
    "time_limit": _num("[0, inf)"),
    "node_limit": _int(_INT32),
    "iteration_limit": _int(_INT32),
    "allowable_gap": _num("[-1e20, 1e20]"),
    "allowable_fraction_gap": _num("[-1e20, 1e20]"),
    "integer_tolerance": _num("(0, inf)"),
    "print_level": _int("[0, 12]"),
    "nlp_log_level": _int("[0, 2]"),
    "bb_log_level": _int("[0, 5]"),
    "oa_log_level": _int("[0, 2]"),
    "milp_solver": _str(
        "Cbc_D",
        why="Cbc_Par and Cplex abort the process in the casadi wheel's Bonmin "
        "(Ipopt::OPTION_INVALID); Cplex would also need a licensed CPLEX",
    ),
    "node_comparison": _str("best-bound", "depth-first", "breadth-first", "dynamic", "best-guess"),
    "variable_selection": _str(
        "most-fractional",
        "strong-branching",
        "reliability-branching",
        "qp-strong-branching",
        "lp-strong-branching",
        "nlp-strong-branching",
        "osi-simple",
        "osi-strong",
        "random",
    ),
    "num_resolve_at_root": _int(_INT32),
    "num_resolve_at_node": _int(_INT32),
    "solution_limit": _int(_INT32),
}
# POUNCE 0.13 (an IPOPT port): from `pounce --problem quadratic print_options_documentation=yes`.
POUNCE_OPTIONS = {
    "tol": _num("(0, inf)"),
    "max_iter": _int(_INT32),
    "print_level": _int("[0, 12]"),
    "max_cpu_time": _num("(0, inf)"),
    "max_wall_time": _num("(0, inf)"),
    "mu_strategy": _str("monotone", "adaptive"),
    "acceptable_tol": _num("(0, inf)"),
}
# ripopt (pyomo-ripopt, .nl): IPOPT's option names for the ones it shares.
RIPOPT_OPTIONS = {
    "tol": _num("(0, inf)"),
    "max_iter": _int(_INT32),
    "print_level": _int("[0, 12]"),
    "max_wall_time": _num("(0, inf)"),
}
# Uno (casadi wheel): it ignores a name it does not know, so only these are let through.
UNO_OPTIONS = {
    "preset": _str("ipopt", "filtersqp"),
    "max_iterations": _int(_INT32),
    "primal_tolerance": _num("(0, inf)"),
    "dual_tolerance": _num("(0, inf)"),
    "time_limit": _num("(0, inf)"),
    "logger": _str("SILENT", "DISCRETE", "WARNING", "INFO", "DEBUG"),
}
# blockSQP (casadi wheel): its linear solver is HSL's MA27 (libhsl.so), which the wheel
# does not ship, and MUMPS lacks the inertia it needs: it is listed so that a comparison
# can show it, and it fails with that reason.
BLOCKSQP_OPTIONS = {
    "max_iter": _int(_INT32),
    "opttol": _num("(0, inf)"),
    "nlinfeastol": _num("(0, inf)"),
    "linsol": _str("ma27", "ma57", "mumps"),
}
# SCIP (pyscipopt): the ranges that `Model().writeParams(comments=True)` lists.
SCIP_OPTIONS = {
    "limits/time": _num("[0, 1e20]"),
    "limits/gap": _num("[0, inf)"),
    "limits/absgap": _num("[0, inf)"),
    "limits/nodes": _int(f"[-1, {2**63 - 1}]"),  # -1: no limit (a C long long)
    "limits/solutions": _int(f"[-1, {INT_MAX}]"),  # -1: no limit
    "limits/memory": _num("[0, 8796093022207]"),  # MB
    "numerics/feastol": _num("[1e-17, 1e-3]"),
    "display/verblevel": _int("[0, 5]"),
    "randomization/randomseedshift": _int(_INT32),
}
# Pyomo's MindtPy: the domains of its CONFIG (pyomo.contrib.mindtpy.config_options);
# nlp_tol and nlp_max_iter go to the NLP subsolver as IPOPT's tol and max_iter.
MINDTPY_OPTIONS = {
    "strategy": _str("OA", "ECP", "GOA", "FP"),
    "mip_solver": _str(
        "appsi_highs",
        "gurobi",
        "cplex",
        "cbc",
        "glpk",
        "gams",
        "gurobi_persistent",
        "cplex_persistent",
        "appsi_cplex",
        "appsi_gurobi",
    ),
    "nlp_solver": _str("ipopt", "appsi_ipopt", "gams", "baron", "cyipopt"),
    "time_limit": _num("[0, inf)"),
    "iteration_limit": _int("[0, inf)"),
    "heuristic_nonconvex": _BOOL,
    "add_slack": _BOOL,
    "equality_relaxation": _BOOL,
    "init_strategy": _str("rNLP", "initial_binary", "max_binary", "FP"),
    "absolute_bound_tolerance": _num("(0, inf)"),
    "relative_bound_tolerance": _num("(0, inf)"),
    "nlp_tol": IPOPT_OPTIONS["tol"],
    "nlp_max_iter": IPOPT_OPTIONS["max_iter"],
}

# CasADi's sqpmethod (casadi wheel): an SQP whose QPs go to OSQP (sparse, and fast enough
# for a real-time iteration) or to qrqp / qpOASES. The Lagrangian's
# Hessian of a nonconvex problem is made convex by regularization: OSQP needs a convex QP.
# qpsol = "hpipm" is our own SQP loop on the stage-ordered NLP (backends/sqp_backend.py:
# the same steps, in a preparation and a feedback phase), with HPIPM's preset hpipm_mode.
SQP_OPTIONS = {
    "max_iter": _int(_INT32),
    "min_iter": _int(_INT32),
    "tol_pr": _num("(0, inf)"),
    "tol_du": _num("(0, inf)"),
    "qpsol": _str("osqp", "qrqp", "qpoases", "hpipm"),
    "hpipm_mode": _str("speed_abs", "speed", "balance", "robust"),
    "hpipm_inf": _num("(0, inf)"),
    "hpipm_condense": _BOOL,
    "convexify_strategy": _str("none", "regularize", "row-shift", "project-reduced"),
    "max_iter_ls": _int(_INT32),
    "convexify_margin": _num("(0, inf)"),
    "hessian_approximation": _str("exact", "limited-memory"),
    "qp_max_iter": _int(_INT32),
    "qp_tol": _num("(0, inf)"),
    "qp_polish": _BOOL,  # OSQP's solution polishing (an active-set refinement)
}
# Fatrop 1.x of the casadi wheel: every name here is one that its C interface
# (fatrop_ocp_c_option_type in OCPCInterface.cpp) accepts, each was tried on a solve
# (tests/test_stages.py); ranges as IPOPT documents the same options (Fatrop's algorithm
# follows IPOPT's and documents none). Fatrop's print level is 0 (none) or 5 (the
# iterations), its tol is the name of its "tolerance". nlp_scaling_max_gradient is not
# Fatrop's: the backend scales the objective with it as IPOPT's gradient-based scaling
# does (Fatrop has no scaling of its own); 0 leaves the objective unscaled.
FATROP_OPTIONS = {
    "tol": _num("(0, inf)"),
    "tol_acceptable": _num("(0, inf)"),
    "acceptable_iter": _int(_INT32),
    "constr_viol_tol": _num("(0, inf)"),
    "max_iter": _int(_INT32),
    "mu_init": _num("(0, inf)"),
    "bound_push": _num("(0, inf)"),
    "bound_frac": _num("(0, 0.5]"),
    "lam_max": _num("[0, inf)"),
    "print_level": _int("[0, 7]"),
    "nlp_scaling_max_gradient": _num("[0, inf)"),
}

# Ours, for every solver in the casadi wheel: compile the NLP's functions to C; and the
# largest constraint violation a capped real-time step of the closed loop may leave (a
# capped step is accepted only where the loop asks for one: SolverConfig.capped_step).
CASADI_OPTIONS = {"jit": _BOOL, "step_violation": _num("(0, inf)")}
