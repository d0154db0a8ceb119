"""Backends that solve a Pyomo model with a solver bundled in the ``casadi`` wheel.

IPOPT (with MUMPS) and Bonmin. The model is translated to CasADi once per structure
(:mod:`wmr_ocp.switched.backends.translate`) and the compiled solver object is cached with it, so a
re-solve after changing mutable Params, fixed values or bounds costs only the solve. A few
structures are kept per model (hard state equations and the penalty objective, say), so
switching back and forth does not translate again.

Rows without a free variable never reach the solver. Rows of Params and fixed variables
only are left out of the NLP by the translation; rows whose variables are all pinned by
equal bounds at this solve (the past intervals of a shrinking MPC horizon) stay in the
NLP with infinite bounds. Both are evaluated at the given point and checked first: a
violated one makes the result ``infeasible`` with the constraint's name, without a solve.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from wmr_ocp import interrupts
from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.cache import cache_key
from wmr_ocp.switched.backends.cache import load as load_cached
from wmr_ocp.switched.backends.cache import save as save_cached
from wmr_ocp.switched.backends.casadi_plugins import (
    DEFAULT_STEP_VIOLATION,
    MAX_VIOLATION,
    budgeted_step,
    constraint_violation,
    nlpsol,
    sqp_options,
    status_table,
)
from wmr_ocp.switched.backends.output import (
    bonmin_log_numbers,
    captured_output,
    held_stderr_lines,
)
from wmr_ocp.switched.backends.protocol import Multipliers
from wmr_ocp.switched.backends.result import SUCCESS, SolveResult, finite_objective
from wmr_ocp.switched.backends.translate import Translation, structure_signature, translate
from wmr_ocp.switched.model import mark_loaded

if TYPE_CHECKING:
    from wmr_ocp.switched.backends.registry import SolverConfig

SMALL_OBJECTIVE = 1e-2
"""A converged IPOPT objective below this in size is solved again with the objective
scaled to about 1 (:meth:`CasadiBackend._rescale`)."""

MAX_OBJECTIVE_EXPONENT = 6
"""The largest such factor is ``10**6``: larger ones made the Hessian of a problem with a
heavy terminal penalty too ill-conditioned for IPOPT's step (Error_In_Step_Computation)."""

INTERRUPTED = "KeyboardInterruptException"
"""CasADi's warning when a Ctrl-C stops IPOPT: the interrupt itself is what is said."""

OVERCONSTRAINED = "NLP is overconstrained"
"""CasADi's warning when equality rows outnumber the variables; shown only when the solve
fails (see :meth:`CasadiBackend._call`)."""


class CasadiBackend:
    """A CasADi ``nlpsol`` plugin (IPOPT, Bonmin, Uno, blockSQP, sqpmethod) as a backend.

    Parameters
    ----------
    config
        The solver configuration: its options are the plugin's own names, and
        ``warm_start`` passes the previous solve's multipliers (and IPOPT's warm-start
        point options).
    plugin
        The ``nlpsol`` plugin (``"ipopt"``, ``"bonmin"``, ``"uno"``, ``"blocksqp"``,
        ``"sqpmethod"``).
    disk_cache
        Read and write translations in the disk cache (:mod:`~.cache`), for models whose
        declaration has a key.

    Notes
    -----
    ``config.capped_step``: a solve that ends at ``max_iter`` is a real-time step the
    caller asked for (the closed loop's budget and real-time policies); it is judged by
    its step (:func:`~.casadi_plugins.budgeted_step`) and may be ``acceptable``.
    Otherwise a capped solve is an ``iteration_limit``, a failure, whatever the solver.
    """

    def __init__(self, config: SolverConfig, plugin: str, disk_cache: bool = True) -> None:
        self.config = config
        self.name = config.name
        self.plugin = plugin
        self.options = dict(config.options)
        # Ours, not the plugin's: compile the NLP's functions to C (see _nlpsol); the
        # largest constraint violation a capped step may leave.
        self.jit = bool(self.options.pop("jit", False))
        self.step_violation = float(self.options.pop("step_violation", DEFAULT_STEP_VIOLATION))
        self.budgeted = bool(config.capped_step)
        self.warm_start = bool(config.warm_start)
        self.disk_cache = disk_cache
        # Per model, a few entries by structure (least recently used dropped first).
        self._cache: weakref.WeakKeyDictionary[pyo.Block, OrderedDict[tuple, Structure]] = (
            weakref.WeakKeyDictionary()
        )
        self.translations = 0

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
                # A small barrier start suits a warm start next to the solution (the
                # closed loop's steps set 1e-6: loop.policies.WARM_STEP_OPTIONS), but it
                # slows the penalty continuation's warm solves (benchmarks/README.md).
                opts.setdefault("mu_init", 1e-4)
        elif self.plugin == "bonmin":
            opts.setdefault("print_level", 0)
        if self.plugin == "sqpmethod":
            return sqp_options(opts, self._nlp(tr))
        if self.plugin == "blocksqp":  # its options sit at the top level
            quiet = {"print_header": False, "print_iteration": False, "print_maxit_reached": False}
            return {**quiet, **opts, "print_time": False}
        out = {self.plugin: opts, "print_time": False}
        if self.plugin == "bonmin":
            out["discrete"] = tr.discrete
        return out

    def _nlp(self, tr: Translation) -> dict:
        """The NLP for ``nlpsol``. For sqpmethod the Hessian gets a structurally full
        diagonal (a 1e-12 weight on |x|^2, far below the solver's tolerances): CasADi's
        OSQP interface with a regularized Hessian crashed (a double free) on a model
        whose Hessian lacked diagonal entries."""
        f = tr.f
        if self.plugin == "sqpmethod" and tr.x.numel():
            f = f + 1e-12 * ca.sumsqr(tr.x)
        return {"x": tr.x, "p": tr.p, "f": f, "g": tr.g}

    # Hooks for a backend that solves another form of the same translation (fatrop).
    def _lift(self, model, tr: Translation) -> Translation:
        """The translation the solver sees (here the plain one)."""
        return tr

    def _objective_scale(self, tr: Translation) -> float:
        """The factor on the objective in the NLP (results are divided by it)."""
        return 1.0

    @staticmethod
    def _status(stats: dict) -> str:
        return str(stats.get("return_status", "unknown"))

    def _nlpsol(self, name: str, nlp: dict, opts: dict):
        return nlpsol(name, self.plugin, nlp, opts, jit=self.jit, who=self.name)

    KEEP = 4
    """Structures kept per model (least recently used dropped first)."""

    def _prepare(self, model) -> tuple[Structure, float, float]:
        entries = self._cache.get(model)
        if entries is None:
            entries = self._cache[model] = OrderedDict()
        sig = structure_signature(model)
        entry = entries.get(sig)
        if entry is not None:
            entries.move_to_end(sig)
            return entry, 0.0, 0.0
        # Another process may have translated the same model already (the disk cache).
        key = cache_key(model) if self.disk_cache else None
        tr = load_cached(key, model, sig) if key else None
        if tr is None:
            tr = translate(model)
            if key:
                save_cached(key, tr)
        tr = self._lift(model, tr)
        self.translations += 1
        t0 = time.perf_counter()
        solver = self._nlpsol(f"{self.name}_nlp", self._nlp(tr), self._plugin_options(tr))
        csr = ca.jacobian_sparsity(tr.g, tr.x).T  # column j of the transpose: row j's vars
        entry = Structure(
            tr=tr,
            solver=solver,
            rows=ca.Function("rows", [tr.x, tr.p], [tr.g, tr.g_fixed]),
            row_ptr=np.asarray(csr.colind(), dtype=int),
            row_cols=np.asarray(csr.row(), dtype=int),
        )
        compile_s = time.perf_counter() - t0
        entries[sig] = entry
        while len(entries) > self.KEEP:
            entries.popitem(last=False)
        return entry, tr.seconds, compile_s

    @staticmethod
    def _rows_without_freedom(entry: Structure, lbx: np.ndarray, ubx: np.ndarray) -> np.ndarray:
        """Indices of the rows of ``g`` whose variables all have equal bounds."""
        free = (lbx != ubx)[entry.row_cols].astype(float)
        sizes = np.diff(entry.row_ptr)
        rows = np.repeat(np.arange(sizes.size), sizes)
        n_free = np.bincount(rows, weights=free, minlength=sizes.size)
        return np.flatnonzero(n_free == 0)

    @staticmethod
    def _violated(values, lb, ub, constraints) -> list[str]:
        """Names (with value and bounds) of the rows outside their bounds."""
        scale = np.maximum.reduce(
            [
                np.ones_like(values),
                np.abs(np.nan_to_num(lb, posinf=0, neginf=0)),
                np.abs(np.nan_to_num(ub, posinf=0, neginf=0)),
            ]
        )
        tol = 1e-8 * scale
        ok = (values >= lb - tol) & (values <= ub + tol)
        return [
            f"{constraints[i].name} (value {values[i]:.6g}, bounds [{lb[i]:.6g}, {ub[i]:.6g}])"
            for i in np.flatnonzero(~ok)
        ]

    def _arguments(self, tr: Translation) -> dict:
        """``nlpsol``'s inputs at the model's current point, Params and bounds."""
        lbx, ubx = tr.variable_bounds()
        crossed = np.flatnonzero(lbx > ubx)
        if crossed.size:
            names = ", ".join(tr.variables[i].name for i in crossed[:5])
            raise WmrOcpError(
                f"{crossed.size} variables have a lower bound above their upper bound: {names}"
            )
        lbg, ubg = tr.constraint_bounds()
        return {
            "x0": np.clip(tr.variable_values(), lbx, ubx),
            "p": tr.parameter_values(),
            "lbx": lbx,
            "ubx": ubx,
            "lbg": lbg,
            "ubg": ubg,
        }

    def _rows_without_a_free_variable(self, entry: Structure, args: dict) -> tuple:
        """Rows of Params and fixed variables (left out of the NLP by the translation),
        and rows whose variables are all pinned by equal bounds at this solve (kept as
        rows with infinite bounds, so that the NLP keeps its structure), evaluated at the
        given point: the names of those violated, and the values of ``g`` there."""
        tr = entry.tr
        g_val, g_fixed = (np.array(v).ravel() for v in entry.rows(args["x0"], args["p"]))
        pinned = self._rows_without_freedom(entry, args["lbx"], args["ubx"])
        lbf, ubf = tr.constraint_bounds(tr.fixed_constraints)
        bad = self._violated(g_fixed, lbf, ubf, tr.fixed_constraints)
        lbg, ubg = args["lbg"], args["ubg"]
        bad += self._violated(
            g_val[pinned], lbg[pinned], ubg[pinned], [tr.constraints[i] for i in pinned]
        )
        lbg[pinned], ubg[pinned] = -np.inf, np.inf
        return bad, g_val

    def _fixed_rows_violated(self, bad: list[str], t_start: float, times: dict) -> SolveResult:
        """The result of a solve that cannot start: rows no variable can move are
        violated (the measured state outside a bound, say), so no solver could meet them."""
        return SolveResult(
            solver=self.name,
            status="Fixed_Constraint_Violated",
            normalized="infeasible",
            wall_time_s=time.perf_counter() - t_start,
            iterations=0,
            message=f"{len(bad)} constraints without a free variable are violated: "
            + "; ".join(bad[:5])
            + (" ..." if len(bad) > 5 else ""),
            **times,
        )

    def _solver_for(self, entry: Structure, args: dict):
        """The solver object, warm-started with the kept multipliers; without any yet, a
        cold solver object on the same translation (IPOPT's warm-start settings would
        hurt a cold start)."""
        if not self.warm_start:
            return entry.solver
        if entry.lam_x is not None:
            args["lam_x0"], args["lam_g0"] = entry.lam_x, entry.lam_g
            return entry.solver
        if entry.cold is None:
            opts = self._plugin_options(entry.tr, warm=False)
            entry.cold = self._nlpsol(f"{self.name}_cold", self._nlp(entry.tr), opts)
        return entry.cold

    def _call(self, solver, args: dict) -> tuple:
        """Run the solver; returns ``(solution or None, error text, log, seconds)``."""
        t0 = time.perf_counter()
        log = ""
        held: list[str] = []
        with interrupts.solver_call() as call:
            try:
                if self.plugin == "bonmin":
                    # Bonmin and Cbc print to the process's stdout whatever the print
                    # level; the log is kept (it holds the node count and the bound).
                    with captured_output() as cap:
                        sol = solver(**args)
                    log = cap.text
                else:
                    with held_stderr_lines(OVERCONSTRAINED, INTERRUPTED) as held:
                        sol = solver(**args)
                error = ""
            except RuntimeError as exc:  # an evaluation error inside the solver
                sol, error = None, _solver_error(str(exc))
        # An interrupted solve is an interrupt, not a result: nothing is loaded.
        call.check(self._status(solver.stats()))
        held = [line for line in held if INTERRUPTED not in line]  # said by call.check
        if held and not solver.stats().get("success", False):
            # CasADi counts the rows with lbg == ubg against the variables. Where the
            # solve converged the equalities hold together (a redundant row, such as a
            # fixed final state that the dynamics already imply): the warning is noise.
            # Where it failed, the warning may be why: it becomes the result's message.
            said = held[0].split('WARNING("', 1)[-1].split('")', 1)[0]
            error = error or f"CasADi: {said}"
        if self.plugin == "bonmin" and self.options.get("print_level", 0) > 0:
            print(log, end="")
        return sol, error, log, time.perf_counter() - t0

    def solve(self, model: pyo.Block) -> SolveResult:
        """Solve ``model`` from its current variable values and load the result into it.

        Rows without a free variable are checked first (a violated one makes the result
        ``infeasible``, naming it, without a solve); a model with every variable fixed
        or pinned is evaluated instead of solved.
        """
        t_start = time.perf_counter()
        entry, translate_s, compile_s = self._prepare(model)
        tr = entry.tr
        if self.plugin != "bonmin" and any(tr.discrete):
            raise WmrOcpError(
                f"{self.name} is an NLP solver and the model has {sum(tr.discrete)} discrete "
                "variables (alpha in {0, 1}); use bonmin, bonmin_oa, scip or mindtpy"
            )
        args = self._arguments(tr)
        times = {"translate_s": translate_s, "compile_s": compile_s}
        bad, g_val = self._rows_without_a_free_variable(entry, args)
        if bad:
            return self._fixed_rows_violated(bad, t_start, times)
        if tr.x.numel() == 0 or np.all(args["lbx"] == args["ubx"]):
            mark_loaded(model, self.name)
            return self._evaluated(tr, entry, args, t_start, **times)
        solver = self._solver_for(entry, args)
        sol, error, log, solve_s = self._call(solver, args)
        stats = solver.stats()
        status = self._status(stats)
        normalized = status_table(self.plugin).get(status, "error")
        objective = float("nan")
        if sol is not None:
            x = np.array(sol["x"]).ravel()
            scale = self._objective_scale(tr)  # the NLP's objective is scale * f
            f = tr.sense * float(sol["f"]) / scale
            if not (np.all(np.isfinite(x)) and finite_objective(f)):
                # Bonmin reports "no solution" as f = 1.797693e+308 with its start point.
                normalized = "error" if normalized in SUCCESS else normalized
                error = error or f"no solution (objective {f:.6g}, non-finite or a sentinel)"
            else:
                tr.load(x)
                mark_loaded(model, self.name)
                objective = f
                entry.lam_x = np.array(sol["lam_x"]).ravel() / scale
                entry.lam_g = np.array(sol["lam_g"]).ravel() / scale
                self._load_duals(model, tr, entry.lam_g)
        iterations = stats.get("iter_count")
        if (
            self.budgeted
            and status == "Maximum_Iterations_Exceeded"
            and sol is not None
            and iterations == self.options.get("max_iter")
        ):
            normalized, error = budgeted_step(
                entry, args, sol, args["lbg"], args["ubg"], g_val, self.step_violation
            )
        elif normalized in SUCCESS and sol is not None:
            # The solver's word is checked against the point it returned: options that
            # ask for nothing (a tolerance of 1e10) would otherwise make any point a
            # success, with the state equations far from holding.
            viol = constraint_violation(entry, args, sol)
            if viol > MAX_VIOLATION:
                normalized = "infeasible"
                error = (
                    f"the solver said {status}, but its point violates the constraints by "
                    f"{viol:.3g} (more than {MAX_VIOLATION:g}); check its tolerance options"
                )
        found = bonmin_log_numbers(log) if log else {}
        res = SolveResult(
            solver=self.name,
            status=status,
            normalized=normalized,
            objective=objective,
            wall_time_s=time.perf_counter() - t_start,
            solve_s=solve_s,
            iterations=int(iterations) if iterations is not None else None,
            message=error,
            bound=found.get("bound"),
            nodes=found.get("nodes"),
            log=log,
            **times,
        )
        if self._rescale(res):
            res = self._scaled_resolve(model, entry, args, res, t_start)
        return res

    def _rescale(self, res: SolveResult) -> bool:
        """Whether a converged IPOPT solve is solved again with its objective scaled:
        IPOPT's tolerances are absolute in the objective's units, so an objective far
        below 1 (a cost of order 1e-5) stops where its last digits still depend on the
        start. Not for a capped step (the closed loop's budget), nor where the user set
        ``obj_scaling_factor``."""
        return (
            self.plugin == "ipopt"
            and not self.budgeted
            and res.success
            and 0.0 < abs(res.objective) < SMALL_OBJECTIVE
            and "obj_scaling_factor" not in self.options
        )

    def _scaled_resolve(self, model, entry, args, first: SolveResult, t_start) -> SolveResult:
        """Solve again from the first solve's point with the objective scaled to about 1
        (a power of ten, one solver object per factor); the better-converged point is
        kept, and the first one if this solve fails."""
        factor = 10.0 ** min(MAX_OBJECTIVE_EXPONENT, math.ceil(-math.log10(abs(first.objective))))
        solver = entry.scaled.get(factor)
        if solver is None:
            opts = self._plugin_options(entry.tr, warm=False)
            opts["ipopt"] = {**opts["ipopt"], "obj_scaling_factor": factor}
            solver = entry.scaled[factor] = self._nlpsol(
                f"{self.name}_scaled", self._nlp(entry.tr), opts
            )
        again = {k: v for k, v in args.items() if k not in ("lam_x0", "lam_g0")}
        again["x0"] = np.clip(entry.tr.variable_values(), args["lbx"], args["ubx"])
        sol, error, _, solve_s = self._call(solver, again)
        stats = solver.stats()
        status = self._status(stats)
        iterations = (first.iterations or 0) + int(stats.get("iter_count") or 0)
        said = f"objective scaled by {factor:g} (|J| = {abs(first.objective):.3g}) and re-solved"
        if not stats.get("success", False) or sol is None:
            first.message = f"{said}: {status} {error}; the first solve's point is kept".strip()
            first.iterations = iterations
            first.wall_time_s = time.perf_counter() - t_start
            return first
        x = np.array(sol["x"]).ravel()
        entry.tr.load(x)
        entry.lam_x = np.array(sol["lam_x"]).ravel()
        entry.lam_g = np.array(sol["lam_g"]).ravel()
        self._load_duals(model, entry.tr, entry.lam_g)
        return dataclasses.replace(
            first,
            status=status,
            objective=entry.tr.sense * float(sol["f"]),
            wall_time_s=time.perf_counter() - t_start,
            solve_s=first.solve_s + solve_s,
            iterations=iterations,
            message=said,
        )

    def _evaluated(self, tr, entry, args, t_start, translate_s, compile_s) -> SolveResult:
        """Every variable is fixed or pinned, and every row holds: the point is the only
        candidate, so it is evaluated instead of solved."""
        f = ca.Function("f", [tr.x, tr.p], [tr.f])
        x = np.asarray(args["x0"], dtype=float)
        tr.load(x)
        entry.lam_x = np.zeros(x.size)
        entry.lam_g = np.zeros(tr.g.numel())
        return SolveResult(
            solver=self.name,
            status="Evaluated",
            normalized="optimal",
            objective=tr.sense * float(f(x, args["p"])),
            wall_time_s=time.perf_counter() - t_start,
            translate_s=translate_s,
            compile_s=compile_s,
            iterations=0,
            message="no free variable: the fixed point was evaluated and its constraints hold",
        )

    @staticmethod
    def _load_duals(model, tr: Translation, lam_g: np.ndarray) -> None:
        dual = getattr(model, "dual", None)
        if isinstance(dual, pyo.Suffix) and dual.import_enabled():
            for c, lam in zip(tr.constraints, lam_g.tolist(), strict=True):
                # CasADi's sign convention is the negative of Pyomo/IPOPT's .sol files.
                dual[c] = -lam

    def translation(self, model) -> Translation | None:
        """The most recently used translation of ``model``, if any."""
        entries = self._cache.get(model)
        return next(reversed(entries.values())).tr if entries else None

    def prepare(self, model) -> None:
        """Translate and compile for ``model``'s current structure now (before the first
        solve; for example to hand it multipliers with :meth:`set_multipliers`)."""
        self._prepare(model)

    def _entry(self, model) -> Structure | None:
        return (self._cache.get(model) or {}).get(structure_signature(model))

    def multipliers(self, model) -> Multipliers | None:
        """The last multipliers of ``model``'s current structure (to restore them with
        :meth:`set_multipliers` after the model's values were changed and put back)."""
        entry = self._entry(model)
        if entry is None or entry.lam_x is None:
            return None
        return entry.lam_x.copy(), entry.lam_g.copy()

    def forget_multipliers(self, model) -> None:
        """Drop the multipliers of every structure of ``model``: its next solve is cold
        even on a warm-starting backend (a new start of a multistart)."""
        for entry in (self._cache.get(model) or {}).values():
            entry.lam_x = entry.lam_g = None

    def set_multipliers(self, model, lam: Multipliers | None) -> None:
        """Put back multipliers from :meth:`multipliers` (a warm start uses them next)."""
        entry = self._entry(model)
        if entry is None or lam is None:
            return
        tr = entry.tr
        if lam[0].size != tr.x.numel() or lam[1].size != tr.g.numel():
            # Another form of the model's NLP (fatrop's stage-ordered one has the copies
            # and gap rows): those multipliers do not fit, so the next start is primal.
            entry.lam_x = entry.lam_g = None
            return
        entry.lam_x, entry.lam_g = lam[0].copy(), lam[1].copy()


@dataclass
class Structure:
    """What a CasADi backend keeps for one structure of one model.

    Attributes
    ----------
    tr : Translation
        The translation (the form the solver sees: fatrop's is stage-ordered).
    solver : casadi.Function
        The compiled ``nlpsol`` (warm-starting if the backend is).
    rows : casadi.Function
        ``(x, p) -> (g, g_fixed)``: the rows, to check those without a free variable.
    row_ptr, row_cols : ndarray
        The variables of each row of ``g`` (compressed rows).
    lam_x, lam_g : ndarray or None
        The last multipliers.
    cold : casadi.Function or None
        A cold solver object on the same translation, for a warm backend's first solve.
    scaled : dict of float to casadi.Function
        Cold IPOPT objects with the objective scaled, by factor (small objectives).
    """

    tr: Translation
    solver: object
    rows: object
    row_ptr: np.ndarray
    row_cols: np.ndarray
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    cold: object | None = None
    scaled: dict = field(default_factory=dict)


def _solver_error(text: str) -> str:
    """A solver's exception text, in one sentence where CasADi's is a page: a plugin
    whose shared library is missing (the casadi wheel's blockSQP needs HSL's MA27)."""
    import re

    found = re.search(r"Cannot load shared library '([^']+)'", text)
    if found:
        missing = re.findall(r"Error code: ([\w.+-]+\.so[.\d]*)", text)
        lib = missing[0] if missing else found.group(1)
        return (
            f"the solver cannot run in this install: CasADi could not load {found.group(1)} "
            f"({lib} is missing; the casadi wheel does not ship HSL's linear solvers)"
        )
    return text
