"""The registry's ``sqp`` with ``qpsol = "hpipm"``: our own SQP loop on the stage-ordered
NLP, whose QPs HPIPM solves, with a preparation and a feedback phase.

CasADi's ``sqpmethod`` takes a QP solver by name, but it has no phases: each call
linearizes and solves at once. A real-time iteration (acados' SQP_RTI) linearizes at the
current iterate *before* the next measurement arrives (the preparation phase,
:meth:`StructuredSqpBackend.prepare_step`), and after it only puts the measurement into
the QP's bounds and solves (the feedback phase, :meth:`StructuredSqpBackend.solve`, also
:meth:`~StructuredSqpBackend.feedback`). The steps are ``sqpmethod``'s
(:mod:`~wmr_ocp.switched.backends.qp_step`); the stage layout is Fatrop's
(:mod:`~wmr_ocp.switched.backends.stages`), which HPIPM's CasADi interface reads with the
same ``N``, ``nx``, ``nu`` (``N + 1`` entries) and ``ng``. A model without a stage layout
(an unknown without a time index) is solved on its plain NLP with OSQP instead.

A solve from a prepared point uses the preparation when the structure is the same, the
free variables are where the preparation left them and the Params that moved touch only
what the bounds hold fixed (:meth:`~wmr_ocp.switched.backends.qp_step.StepFunctions.stale`);
otherwise it linearizes again, inside the solve. Its result's ``metrics`` say which
(``prepared``), what each part took (``prepare_s``, the preparation it used, not part
of ``wall_time_s``; ``qp_s``, ``qp_iterations``, ``step_length``) and the largest row
violation before and after (``violation_before``, ``violation_after``).

Multipliers are kept in the stage-ordered form and handed in and out in the plain one
(:meth:`~StructuredSqpBackend.multipliers`), so that the closed loop's policies pass them
between this backend and IPOPT.
"""

from __future__ import annotations

import time
import weakref
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.casadi_backend import CasadiBackend, Structure
from wmr_ocp.switched.backends.casadi_plugins import (
    MAX_VIOLATION,
    budgeted_step,
    constraint_violation,
)
from wmr_ocp.switched.backends.protocol import Multipliers
from wmr_ocp.switched.backends.qp_step import Linearization, Step, StepFunctions, StepOptions
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.backends.stages import StagedTranslation, pyomo_stages, stage_translation
from wmr_ocp.switched.backends.translate import Translation, structure_signature
from wmr_ocp.switched.model import mark_loaded

if TYPE_CHECKING:
    from wmr_ocp.switched.backends.registry import SolverConfig


FURTHER_BACKTRACKING = 3
"""Backtracking trials of :meth:`StructuredSqpBackend.iterate` (sqpmethod's default): the
further iterations of a hard real-time step. With full steps those of case 2's step
where the plant slid off the plan took the violation up (0.33 -> 0.58) until a converged
rescue made the step late; backtracking, they bring it down within the step's budget.
The first iteration of every step stays a full step (the real-time iteration): with
backtracking there too, the steps of the fishing problem stopped at 0.64 of the step and
left 1e-4 times more violation than they found (3.9e-7 -> 3.6e-3)."""


def max_violation(g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> float:
    """The largest amount by which the rows ``g`` lie outside their bounds."""
    return float(np.max(np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0), initial=0.0))


def step_options(options: dict) -> StepOptions:
    """The registry's ``sqp`` options (those this backend reads popped from ``options``)
    as :class:`~wmr_ocp.switched.backends.qp_step.StepOptions`."""
    strategy = options.pop("convexify_strategy", "regularize")
    return StepOptions(
        qpsol=options.pop("qpsol", "hpipm"),
        hpipm_mode=options.pop("hpipm_mode", StepOptions.hpipm_mode),
        condense=bool(options.pop("hpipm_condense", StepOptions.condense)),
        qp_max_iter=int(options.pop("qp_max_iter", StepOptions.qp_max_iter)),
        qp_tol=options.pop("qp_tol", None),
        hpipm_inf=float(options.pop("hpipm_inf", StepOptions.hpipm_inf)),
        convexify=strategy,
        margin=float(options.pop("convexify_margin", 1e-6 if strategy == "row-shift" else 1e-7)),
        max_iter_ls=int(options.pop("max_iter_ls", StepOptions.max_iter_ls)),
    )


class StructuredSqpBackend(CasadiBackend):
    """SQP steps with a structured QP (see the module's text), as a backend.

    Parameters
    ----------
    config
        The ``sqp`` configuration with ``qpsol = "hpipm"``: ``max_iter`` and
        ``min_iter`` (the closed loop's real-time iteration: one each), ``tol_pr`` and
        ``tol_du`` (sqpmethod's convergence test), the QP's options (``hpipm_mode``,
        ``qp_max_iter``, ``qp_tol``), ``convexify_strategy`` and ``convexify_margin``,
        ``max_iter_ls`` (0: full steps), ``step_violation``.
    disk_cache
        As for :class:`~wmr_ocp.switched.backends.casadi_backend.CasadiBackend`.

    Notes
    -----
    ``config.capped_step``: a solve that ends at ``max_iter`` is judged by its step, as
    a capped ``sqpmethod`` solve is (:func:`~.casadi_plugins.budgeted_step`): it must
    bring the constraint violation down.
    """

    def __init__(self, config: SolverConfig, disk_cache: bool = True) -> None:
        super().__init__(config, "sqpmethod", disk_cache)
        opts = self.options
        self.step_options = step_options(opts)
        self.max_iter = int(opts.pop("max_iter", 1000))
        self.min_iter = int(opts.pop("min_iter", 0))
        self.tol_pr = float(opts.pop("tol_pr", 1e-6))
        self.tol_du = float(opts.pop("tol_du", 1e-6))
        unused = set(opts) - {"hessian_approximation", "qp_polish"}
        if unused or opts.get("hessian_approximation", "exact") != "exact":
            raise WmrOcpError(
                f"sqp with qpsol = 'hpipm' takes the exact Hessian and none of: "
                f"{', '.join(sorted(unused) or ['hessian_approximation'])}"
            )
        # Per model: the preparation of its next step.
        self._pending: weakref.WeakKeyDictionary[pyo.Block, Linearization] = (
            weakref.WeakKeyDictionary()
        )

    # -- the translation: stage-ordered, with its step functions ----------------------
    def _lift(self, model, tr: Translation) -> Translation:
        try:
            return stage_translation(tr, *pyomo_stages(model, tr.variables))
        except WmrOcpError:  # no stage layout: the plain NLP, with OSQP
            return tr

    def _nlp(self, tr: Translation) -> dict:
        # As for sqpmethod: a structurally full diagonal (a 1e-12 weight on |x|^2), so
        # that the whole-Hessian shift reaches every variable.
        f = tr.f + 1e-12 * ca.sumsqr(tr.x) if tr.x.numel() else tr.f
        return {"x": tr.x, "p": tr.p, "f": f, "g": tr.g}

    def _plugin_options(self, tr: Translation, warm: bool | None = None) -> dict:
        return {"layout": getattr(tr, "layout", None)}

    def _nlpsol(self, name: str, nlp: dict, opts: dict) -> StepFunctions:
        return StepFunctions(nlp, self.step_options, opts["layout"])

    @staticmethod
    def _originals(tr: Translation) -> np.ndarray:
        """For each unknown, the unknown whose bounds hold it: itself, or for a copy
        ``w_k`` of a stage-ordered translation the state it copies."""
        lay = getattr(tr, "layout", None)
        if lay is None:
            return np.arange(tr.x.numel())
        own = np.flatnonzero(~lay.is_copy)
        pos = np.empty(own.size, dtype=int)
        pos[lay.x_from[own]] = own
        return pos[lay.x_from]

    def _fixed(self, tr: Translation, lbx: np.ndarray, ubx: np.ndarray) -> np.ndarray:
        """The unknowns this step holds fixed: pinned by equal bounds, or a copy of such a
        state (the gap row ties it)."""
        return (lbx == ubx)[self._originals(tr)]

    def _rows_without_freedom(self, entry: Structure, lbx, ubx) -> np.ndarray:
        """As for the plain NLP, with copies of pinned states pinned too; never a gap row
        (HPIPM reads its bounds as the dynamics' constant)."""
        fixed = self._fixed(entry.tr, lbx, ubx)
        free = (~fixed)[entry.row_cols].astype(float)
        sizes = np.diff(entry.row_ptr)
        n_free = np.bincount(np.repeat(np.arange(sizes.size), sizes), weights=free,
                             minlength=sizes.size)  # fmt: skip
        rows = n_free == 0
        lay = getattr(entry.tr, "layout", None)
        if lay is not None:
            rows &= lay.g_from >= 0
        return np.flatnonzero(rows)

    # -- the two phases ---------------------------------------------------------------
    def _multipliers_of(self, entry: Structure) -> tuple[np.ndarray, np.ndarray]:
        n, m = entry.tr.x.numel(), entry.tr.g.numel()
        if entry.lam_x is None:
            return np.zeros(n), np.zeros(m)
        return entry.lam_x, entry.lam_g

    def prepare_step(self, model: pyo.Block, iterations: int = 0) -> float:
        """The preparation phase of the next solve: the QP's matrices at the model's
        current point (with its Params and multipliers), kept for the next
        :meth:`solve`. Returns the seconds it took.

        ``iterations`` SQP iterations on the model as it is (its Params, bounds and
        measured state) come first, their result loaded into the model (a replan after
        the model changed, finished before the next measurement); one whose QP fails
        leaves the model where it was.
        """
        t0 = time.perf_counter()
        if iterations > 0:
            self._iterate(model, iterations, iterations)
        entry, _, _ = self._prepare(model)
        args = self._arguments(entry.tr)
        lin = entry.solver.linearize(args["x0"], args["p"], *self._multipliers_of(entry))
        lin.signature = entry.tr.signature
        lin.seconds = time.perf_counter() - t0
        self._pending[model] = lin
        return lin.seconds

    def forget_preparation(self, model: pyo.Block) -> None:
        """Drop the preparation of ``model``'s next solve (it linearizes again)."""
        self._pending.pop(model, None)

    def feedback(self, model: pyo.Block) -> SolveResult:
        """The feedback phase: :meth:`solve` (from the preparation, when it holds)."""
        return self.solve(model)

    def _prepared(self, entry: Structure, model, args: dict, fixed, dropped) -> Linearization:
        """The pending preparation if it still gives this step, else None."""
        lin = self._pending.pop(model, None)
        if lin is None or lin.signature != entry.tr.signature:
            return None
        moved = lin.x != args["x0"]
        if np.any(moved & ~fixed):  # a free variable is not where it was linearized
            return None
        if entry.solver.stale(lin, args["p"], fixed, dropped):
            return None
        return lin

    def solve(self, model: pyo.Block) -> SolveResult:
        """SQP iterations from the model's current point (the first from the prepared
        linearization where it holds), the result loaded into the model.

        Rows without a free variable are checked first, as by every CasADi backend (a
        violated one makes the result ``infeasible`` without a solve).
        """
        return self._iterate(model, self.max_iter, self.min_iter)

    def iterate(self, model: pyo.Block) -> SolveResult:
        """As :meth:`solve`, its steps backtracking on sqpmethod's merit function
        (:data:`FURTHER_BACKTRACKING` trials) whatever the options say: the further
        iterations of a real-time step whose first, a full step, did not bring the
        violation down."""
        return self._iterate(model, self.max_iter, self.min_iter, FURTHER_BACKTRACKING)

    def _iterate(
        self, model: pyo.Block, max_iter: int, min_iter: int, max_iter_ls: int | None = None
    ) -> SolveResult:
        t_start = time.perf_counter()
        entry, translate_s, compile_s = self._prepare(model)
        tr = entry.tr
        times = {"translate_s": translate_s, "compile_s": compile_s}
        args = self._arguments(tr)
        bad, g0 = self._rows_without_a_free_variable(entry, args)
        if bad:
            self._pending.pop(model, None)
            return self._fixed_rows_violated(bad, t_start, times)
        fixed = self._fixed(tr, args["lbx"], args["ubx"])
        if tr.x.numel() == 0 or fixed.all():
            self._pending.pop(model, None)
            return self._evaluated(tr, entry, args, t_start, **times)
        dropped = np.isinf(args["lbg"]) & np.isinf(args["ubg"])
        fun: StepFunctions = entry.solver
        lin = self._prepared(entry, model, args, fixed, dropped)
        prepared = lin is not None
        prepare_s = lin.seconds if prepared else 0.0
        point = {**args, "g0": g0}
        steps: list[Step] = []
        status = "Maximum_Iterations_Exceeded"
        for it in range(max_iter + 1):
            if lin is None:
                lin = fun.linearize(point["x0"], point["p"], *self._multipliers_of(entry))
            if it >= min_iter and self._converged(lin, point):
                status = "Solve_Succeeded"
                break
            if it == max_iter:
                break
            same = np.array_equal(lin.x, point["x0"]) and np.array_equal(lin.p, point["p"])
            if it == 0 and same:
                point["f0"] = lin.f  # else the line search evaluates it
            step = fun.step(lin, point, max_iter_ls)
            steps.append(step)
            if not step.qp_success:
                status = "QP_Failed"
                break
            entry.lam_x, entry.lam_g = step.lam_x, step.lam_g
            point = {**point, "x0": step.x, "g0": step.g, "f0": step.f}
            lin = None
            if it + 1 == max_iter:  # the last step: no linearization after it
                break
        return self._result(model, entry, args, g0, steps, status, t_start, times, prepared,
                            prepare_s)  # fmt: skip

    def _converged(self, lin: Linearization, point: dict) -> bool:
        """sqpmethod's test: primal infeasibility below ``tol_pr`` and the Lagrangian's
        gradient below ``tol_du`` (both in the infinity norm)."""
        lbx, ubx, lbg, ubg = point["lbx"], point["ubx"], point["lbg"], point["ubg"]
        pr = max(
            float(np.max(np.maximum(lbx - lin.x, 0) + np.maximum(lin.x - ubx, 0), initial=0)),
            float(np.max(np.maximum(lbg - lin.g, 0) + np.maximum(lin.g - ubg, 0), initial=0)),
        )
        grad = lin.grad_lag + lin.lam_x
        return pr < self.tol_pr and float(np.max(np.abs(grad), initial=0)) < self.tol_du

    def _result(self, model, entry, args, g0, steps, status, t_start, times, prepared, prep_s):
        tr = entry.tr
        metrics = {
            "prepared": prepared,
            "prepare_s": prep_s,
            "qp_s": sum(s.qp_s for s in steps),
            "qp_iterations": sum(s.qp_iterations or 0 for s in steps),
            "step_length": steps[-1].t if steps else 0.0,
        }
        last = steps[-1] if steps else None
        if status == "QP_Failed":
            qp = entry.solver.qpsol
            return SolveResult(
                solver=self.name,
                status=status,
                normalized="error",
                wall_time_s=time.perf_counter() - t_start,
                iterations=len(steps),
                message=f"the QP failed ({qp}: {last.qp_status})",
                metrics=metrics,
                **times,
            )
        x = last.x if last is not None else args["x0"]
        f = last.f if last is not None else entry.solver.values(x, args["p"])[0]
        lbg, ubg = args["lbg"], args["ubg"]
        metrics["violation_before"] = max_violation(g0, lbg, ubg)
        metrics["violation_after"] = max_violation(last.g, lbg, ubg) if last else None
        tr.load(x)
        mark_loaded(model, self.name)
        self._load_duals(model, tr, entry.lam_g if entry.lam_g is not None else None)
        normalized = {"Solve_Succeeded": "optimal"}.get(status, "iteration_limit")
        message = ""
        if self.budgeted and status == "Maximum_Iterations_Exceeded" and steps:
            normalized, message = budgeted_step(
                entry, args, {"x": x}, lbg, ubg, g0, self.step_violation, g_after=last.g
            )
        elif normalized == "optimal":  # checked against its point, as every backend's
            viol = constraint_violation(entry, args, {"x": x})
            if viol > MAX_VIOLATION:
                normalized = "infeasible"
                message = (
                    f"the SQP converged by its tolerances, but its point violates the "
                    f"constraints by {viol:.3g} (more than {MAX_VIOLATION:g}); check tol_pr"
                )
        return SolveResult(
            solver=self.name,
            status=status,
            normalized=normalized,
            objective=tr.sense * f,
            wall_time_s=time.perf_counter() - t_start,
            solve_s=metrics["qp_s"],
            iterations=len(steps),
            message=message,
            metrics=metrics,
            **times,
        )

    @staticmethod
    def _load_duals(model, tr: Translation, lam_g: np.ndarray | None) -> None:
        dual = getattr(model, "dual", None)
        if lam_g is None or not (isinstance(dual, pyo.Suffix) and dual.import_enabled()):
            return
        lay = getattr(tr, "layout", None)
        rows = range(len(tr.constraints)) if lay is None else np.flatnonzero(lay.g_from >= 0)
        for i in rows:  # the gap rows are not Pyomo's
            dual[tr.constraints[i]] = -float(lam_g[i])

    # -- multipliers in the plain form -------------------------------------------------
    def multipliers(self, model) -> Multipliers | None:
        """The last multipliers in the plain NLP's order (those of the copies and of the
        gap rows dropped), so that another backend of the model can take them."""
        entry = self._entry(model)
        if entry is None or entry.lam_x is None:
            return None
        lay = getattr(entry.tr, "layout", None)
        if lay is None:
            return entry.lam_x.copy(), entry.lam_g.copy()
        return lay.plain(entry.lam_x), lay.plain_rows(entry.lam_g)

    def set_multipliers(self, model, lam: Multipliers | None) -> None:
        """Take multipliers in the plain NLP's order (the copies' and the gap rows' are
        0: the gap rows are linear, so they do not enter the Hessian); those that fit
        neither form are dropped (the next step starts from zero multipliers)."""
        entry = self._entry(model)
        if entry is None or lam is None:
            return
        tr: StagedTranslation = entry.tr
        lay = getattr(tr, "layout", None)
        n, m = tr.x.numel(), tr.g.numel()
        if lay is None:
            ok = lam[0].size == n and lam[1].size == m
            entry.lam_x, entry.lam_g = (lam[0].copy(), lam[1].copy()) if ok else (None, None)
            return
        own, rows = ~lay.is_copy, lay.g_from >= 0
        if lam[0].size != int(own.sum()) or lam[1].size != int(rows.sum()):
            entry.lam_x = entry.lam_g = None
            return
        lam_x, lam_g = np.zeros(n), np.zeros(m)
        lam_x[own] = np.asarray(lam[0], dtype=float)[lay.x_from[own]]
        lam_g[rows] = np.asarray(lam[1], dtype=float)[lay.g_from[rows]]
        entry.lam_x, entry.lam_g = lam_x, lam_g

    def _entry(self, model) -> Structure | None:
        return (self._cache.get(model) or {}).get(structure_signature(model))
