"""Per-plugin details of the CasADi backend: status words, sqpmethod's options, and the
check of a budgeted (real-time) SQP step."""

from __future__ import annotations

import shutil
import warnings

import casadi as ca
import numpy as np

IPOPT_STATUS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "acceptable",
    "Maximum_Iterations_Exceeded": "iteration_limit",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Maximum_WallTime_Exceeded": "time_limit",
    "Infeasible_Problem_Detected": "infeasible",
}
UNO_STATUS = {
    "Converged with feasible KKT point": "optimal",
    "Converged with feasible FJ point": "acceptable",
    "Converged with infeasible stationary point": "infeasible",
    "Iteration limit": "iteration_limit",
    "Time limit": "time_limit",
}
BLOCKSQP_STATUS = {"Solve_Succeeded": "optimal", "Maximum_Iterations_Exceeded": "iteration_limit"}
SQP_STATUS = {"Solve_Succeeded": "optimal", "Maximum_Iterations_Exceeded": "iteration_limit"}
FATROP_FLAGS = (
    "Success",
    "MaxIterExceeded",
    "StopAtAcceptablePoint",
    "LocalInfeasibility",
    "LineSearchFailed",
    "ErrorInStepComputation",
    "Unknown",
)
"""Fatrop's IpSolverReturnFlag by number (CasADi's stats()["fatrop"]["return_flag"];
its own "return_status" is only 0 for success, 1 for anything else, -1 for an exception)."""
FATROP_STATUS = {
    "Success": "optimal",
    "StopAtAcceptablePoint": "acceptable",
    "MaxIterExceeded": "iteration_limit",
    "LocalInfeasibility": "infeasible",
}
BONMIN_STATUS = {
    "SUCCESS": "optimal",
    "INFEASIBLE": "infeasible",
    "LIMIT_EXCEEDED": "time_limit",
    "MINLP_ERROR": "error",
    "CONTINUOUS_UNBOUNDED": "error",
}

STATUS_TABLES = {
    "ipopt": IPOPT_STATUS,
    "bonmin": BONMIN_STATUS,
    "uno": UNO_STATUS,
    "blocksqp": BLOCKSQP_STATUS,
    "sqpmethod": SQP_STATUS,
    "fatrop": FATROP_STATUS,
}
"""Each plugin's status words mapped to the normalized statuses (anything else is an
``error``)."""


def status_table(plugin: str) -> dict[str, str]:
    """The status table of a CasADi ``nlpsol`` plugin."""
    return STATUS_TABLES[plugin]


ROW_SHIFT = "row-shift"
"""Our convexification for sqpmethod (besides CasADi's ``none`` and ``regularize``)."""


def row_shifted_hessian(nlp: dict, margin: float = 1e-6) -> ca.Function:
    """The Hessian of the Lagrangian made diagonally dominant row by row: row ``i`` gets
    ``max(0, sum_j!=i |H_ij| - H_ii + margin)`` on its diagonal, so the QP is convex.

    CasADi's ``regularize`` shifts the whole Hessian by one Gershgorin bound on its most
    negative eigenvalue; the bilinear ``alpha * u`` terms of an embedded problem make
    that bound large, and every step is damped. Shifting only the rows that need it keeps
    the exact curvature of the rest, and converges in far fewer iterations
    (benchmarks/README.md). CasADi's ``eigen-clip`` and ``eigen-reflect`` abort on these
    problems.
    """
    x, p = nlp["x"], nlp["p"]
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", nlp["g"].numel())
    H = ca.hessian(lam_f * nlp["f"] + ca.dot(lam_g, nlp["g"]), x)[0]
    d = ca.diag(H)
    shift = ca.fmax(0, ca.sum2(ca.fabs(H)) - ca.fabs(d) - d + margin)
    return ca.Function(
        "hess_l",
        [x, p, lam_f, lam_g],
        [H + ca.diag(shift)],
        ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )


def sqp_options(opts: dict, nlp: dict | None = None) -> dict:
    """sqpmethod's options, with its QP solver's own (quiet, and never raising: a
    failed QP is a failed step, reported by the status). ``convexify_strategy =
    "row-shift"`` passes :func:`row_shifted_hessian` of ``nlp`` as the Hessian."""
    if opts.get("convexify_strategy") == ROW_SHIFT:
        opts["convexify_strategy"] = "none"
        opts["hess_lag"] = row_shifted_hessian(nlp, opts.pop("convexify_margin", 1e-6))
    qp = opts.pop("qpsol", "osqp")
    for hpipm_only in ("hpipm_mode", "hpipm_inf", "hpipm_condense"):  # see sqp_backend.py
        opts.pop(hpipm_only, None)
    qp_iter, qp_tol = opts.pop("qp_max_iter", 4000), opts.pop("qp_tol", 1e-6)
    polish = bool(opts.pop("qp_polish", False))
    qp_opts = {
        "osqp": {
            "osqp": {
                "verbose": False,
                "max_iter": qp_iter,
                "eps_abs": qp_tol,
                "eps_rel": qp_tol,
                "polish": polish,
            },
        },
        "qrqp": {"print_iter": False, "print_header": False, "max_iter": qp_iter},
        "qpoases": {"printLevel": "none", "sparse": True},
    }[qp]
    return {
        "qpsol": qp,
        "qpsol_options": {**qp_opts, "error_on_fail": False},
        "print_iteration": False,
        "print_header": False,
        "print_status": False,
        "print_time": False,
        "error_on_fail": False,
        **opts,
    }


DEFAULT_STEP_VIOLATION = float("inf")
"""The largest constraint violation a real-time step may leave (``step_violation``):
no limit by default, since a limit rescues more steps at the price of the slowest ones
(benchmarks/README.md)."""


MAX_VIOLATION = 1e-2
"""The largest constraint violation a successful solve's point may have: IPOPT's own
``acceptable_constr_viol_tol`` (its converged points have at most ``constr_viol_tol``,
1e-4)."""


def constraint_violation(entry, args, sol) -> float:
    """The largest violation of the rows (outside their bounds) at a solution's point."""
    g = np.array(entry.rows(np.array(sol["x"]).ravel(), args["p"])[0]).ravel()
    lbg, ubg = args["lbg"], args["ubg"]
    return float(np.max(np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0), initial=0.0))


def budgeted_step(
    entry,
    args,
    sol,
    lbg,
    ubg,
    g_before,
    limit: float = DEFAULT_STEP_VIOLATION,
    g_after: np.ndarray | None = None,
) -> tuple[str, str]:
    """An SQP that used the iterations it was given (a real-time iteration): the step
    is good if it took the constraint violation down (by a tenth at least, or below
    1e-4), as a solved QP step does even far from the solution, and left it below
    ``limit``; a failed QP leaves it where it was.

    The limit tells a step that tracks the solution from one that does not. On the
    robot a tracking step leaves 1e-4 to 4e-3 (the new measurement puts about 0.1 into
    the rows first); a step that leaves 0.06-0.44 started from a linearization too far
    from the new solution (the robot entering an unknown patch), and its plan carries
    those defects into the plant. ``g_after``: the rows at ``sol["x"]``, where the caller
    has them already (else they are evaluated).
    """

    def violation(g):
        return float(np.max(np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0), initial=0.0))

    if g_after is None:
        g_after = np.array(entry.rows(np.array(sol["x"]).ravel(), args["p"])[0]).ravel()
    before, after = violation(g_before), violation(g_after)
    if after <= min(max(0.9 * before, 1e-4), limit):
        return "acceptable", (
            f"real-time iteration: the planned SQP iterations; constraint violation "
            f"{before:.2e} -> {after:.2e}"
        )
    if after <= max(0.9 * before, 1e-4):
        return "error", (
            f"the SQP step left the constraints violated above {limit:.1e} "
            f"({before:.2e} -> {after:.2e}): the linearization is too far from the solution"
        )
    return "error", (
        f"the SQP step did not take the constraint violation down by a tenth ({before:.2e} -> "
        f"{after:.2e})"
    )


def jit_options() -> tuple[dict, str]:
    """CasADi's options to compile an NLP's functions with the system's C compiler
    (``-O1``: -O2 and -O3 take minutes on a large NLP for no measurable gain), and an
    empty reason; or no options and why not.

    The compile takes long and an iteration gets only a little faster, since most of it
    is IPOPT's and MUMPS's own linear algebra (benchmarks/README.md): worth it for a
    structure that is solved many times (a long closed loop, a study), not for one solve.
    """
    cc = next((c for c in ("gcc", "clang", "cc") if shutil.which(c)), None)
    if cc is None:
        return {}, "no C compiler (gcc, clang or cc) on PATH"
    return {
        "jit": True,
        "compiler": "shell",
        "jit_options": {"compiler": cc, "flags": ["-O1"], "verbose": False},
    }, ""


def nlpsol(name: str, plugin: str, nlp: dict, opts: dict, jit: bool = False, who: str = ""):
    """``ca.nlpsol``, with the NLP's functions compiled to C when ``jit`` is set and a C
    compiler is found (:func:`jit_options`); without one, or when the compile fails, the
    NLP is evaluated by CasADi's virtual machine as usual, with a warning."""
    if jit:
        extra, why = jit_options()
        if extra:
            try:
                return ca.nlpsol(name, plugin, nlp, {**opts, **extra})
            except RuntimeError as exc:
                why = f"the compile failed ({str(exc).strip().splitlines()[-1]})"
        warnings.warn(f"{who or plugin}: jit ignored: {why}", RuntimeWarning, stacklevel=4)
    return ca.nlpsol(name, plugin, nlp, opts)
