"""One SQP step of an NLP with a structure-exploiting QP, in two phases.

The step of ``min f(x, p) s.t. lbg <= g(x, p) <= ubg, lbx <= x <= ubx`` from an iterate
``x`` with multipliers ``lam`` is CasADi's ``sqpmethod`` step, split as acados' SQP_RTI
splits it:

* **preparation** (:meth:`StepFunctions.linearize`, before the new measurement is known):
  ``f``, its gradient, ``g``, the Hessian of the Lagrangian ``H`` (convexified,
  :data:`CONVEXIFY`) and the Jacobian ``J`` at ``(x, p, lam)``, and from them the QP's
  matrices in its solver's form (:mod:`~wmr_ocp.switched.backends.qp_forms`: with a stage
  layout, HPIPM's stages with the copies condensed out);
* **feedback** (:meth:`StepFunctions.step`, after it): the QP

      min 1/2 dx' H dx + grad_f' dx
      s.t. lbg - g <= J dx <= ubg - g,  lbx - x <= dx <= ubx - x

  with the bounds as they are now (a measured initial state is an equal bound, or a row
  ``z(0) = z0`` whose constant moved), then the step ``x + t dx`` (sqpmethod's
  backtracking on its L1 merit function, or ``t = 1`` with ``max_iter_ls = 0``) and the
  multipliers ``(1 - t) lam + t lam_qp``.

What the feedback may change and still use the preparation is decided from the functions'
own dependencies (:meth:`StepFunctions.stale`): a Param that moved may only shift the
constants of rows, or touch rows and variables that the bounds hold fixed at this step (a
closed loop's past interval, switched off by a Param as its variables are pinned).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from wmr_ocp.switched.backends.condensing import CondensedQp, condensable
from wmr_ocp.switched.backends.qp_forms import Buffered, SparseQp

CONVEXIFY = ("regularize", "row-shift", "project-reduced", "none")
"""How the Hessian of the Lagrangian is made convex for the QP: ``regularize`` is
CasADi's (the whole Hessian shifted by a Gershgorin bound on its smallest eigenvalue,
exactly as ``sqpmethod`` does it), ``row-shift`` shifts each row to diagonal dominance
(:func:`~wmr_ocp.switched.backends.casadi_plugins.row_shifted_hessian`),
``project-reduced`` clips the eigenvalues of each condensed stage's Hessian (the
curvature along the directions its dynamics allow, acados' ``PROJECT_REDUC_HESS``; only
with the condensed HPIPM QP, :class:`~wmr_ocp.switched.backends.condensing.CondensedQp`),
``none`` keeps it as it is (HPIPM's Riccati recursion then needs it positive definite
stage by stage)."""

QP_SOLVERS = ("hpipm", "osqp", "qrqp")
"""The QP solvers of a step: HPIPM needs a stage layout, OSQP and qrqp do not."""

HPIPM_MODES = ("speed_abs", "speed", "balance", "robust")
"""HPIPM's presets (its ``hpipm_mode``); benchmarks/README.md has what each costs."""


@dataclass(frozen=True)
class StepOptions:
    """How one step is made.

    Attributes
    ----------
    qpsol : str
        One of :data:`QP_SOLVERS`.
    hpipm_mode : str
        One of :data:`HPIPM_MODES`.
    condense : bool
        HPIPM on the QP with the copies condensed out of its stages (where each copy is
        held by as many rows of its stage as it has entries); False: on the stage-ordered
        QP as it is.
    qp_max_iter : int
        The QP solver's iteration limit.
    qp_tol : float or None
        The QP solver's tolerances (HPIPM's residual limits, OSQP's ``eps_abs`` and
        ``eps_rel``); None: the solver's (HPIPM: its mode's) own.
    hpipm_inf : float
        What HPIPM takes for an infinite bound (its CasADi interface bounds every
        variable and row). CasADi's 1e8 keeps HPIPM from meeting tolerances below about
        1e-8 on the robot's QPs and the test problems (the far bounds' complementarity
        stalls); at 1e5 it meets 1e-10 in one or two more iterations. A step is never
        that long here; a QP that needs one would be held at 1e5.
    convexify : str
        One of :data:`CONVEXIFY`.
    margin : float
        The smallest eigenvalue (or row margin) the convexification leaves.
    max_iter_ls : int
        Backtracking trials (sqpmethod's: the last one is taken whatever the merit
        says); 0: the full step.
    c1, beta : float
        Armijo's coefficient and the backtracking factor (sqpmethod's defaults).
    """

    qpsol: str = "hpipm"
    hpipm_mode: str = "robust"
    condense: bool = True
    qp_max_iter: int = 100
    qp_tol: float | None = None
    hpipm_inf: float = 1e5
    convexify: str = "regularize"
    margin: float = 1e-7
    max_iter_ls: int = 3
    c1: float = 1e-4
    beta: float = 0.8


@dataclass
class Linearization:
    """What the preparation phase made: the QP's data at one iterate.

    Attributes
    ----------
    x, p : numpy.ndarray
        The iterate and the Params it was made at.
    lam_x, lam_g : numpy.ndarray
        The multipliers it was made with.
    f : float
        The objective there.
    grad_f, g, grad_lag : numpy.ndarray
        The objective's gradient, the rows and the Lagrangian's gradient there.
    qp : object
        The QP's matrices in its solver's form.
    seconds : float
        What making it took.
    signature : object
        Whose structure it belongs to (set by the caller).
    """

    x: np.ndarray
    p: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float
    grad_f: np.ndarray
    g: np.ndarray
    grad_lag: np.ndarray
    qp: object
    seconds: float
    signature: object = None


@dataclass
class Step:
    """What the feedback phase made.

    Attributes
    ----------
    x, lam_x, lam_g : numpy.ndarray
        The new iterate and multipliers (unchanged when the QP failed).
    f : float
        The objective at the new iterate.
    g : numpy.ndarray
        The rows at the new iterate.
    t : float
        The step length taken.
    qp_success : bool
        Whether the QP solver said it solved the QP.
    qp_status : str
        Its own word for how it ended.
    qp_iterations : int or None
        Its iterations.
    qp_s : float
        The QP's part of the feedback (its bounds, the solver, the recovery).
    line_search : int
        Trial points evaluated.
    """

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float
    g: np.ndarray
    t: float
    qp_success: bool
    qp_status: str
    qp_iterations: int | None
    qp_s: float
    line_search: int


def convexified(H: ca.SX, strategy: str, margin: float) -> ca.SX:
    """``H`` (symmetric) made convex by ``strategy`` (:data:`CONVEXIFY`), symbolically.

    ``regularize`` is ``casadi_regularize``: ``reg = margin - min_c (H_cc - sum_{r != c}
    |H_rc|)``, and ``H + reg I`` where ``reg > 0``.
    """
    if strategy in ("none", "project-reduced"):  # (the latter on the condensed QP)
        return H
    d = ca.diag(H)
    off = ca.sum1(ca.fabs(H)).T - ca.fabs(d)
    if strategy == "regularize":
        return H + ca.fmax(0, margin - ca.mmin(d - off)) * ca.SX.eye(H.size1())
    if strategy == "row-shift":
        return H + ca.diag(ca.fmax(0, off - d + margin))
    raise ValueError(f"convexify must be one of {', '.join(CONVEXIFY)}, got {strategy!r}")


def qp_form(H: ca.SX, J: ca.SX, options: StepOptions, layout=None):
    """The QP's form (:mod:`~wmr_ocp.switched.backends.qp_forms`): HPIPM on the QP with
    the copies condensed out where the layout allows it (``condense``), else on the
    stage-ordered QP as it is; without a layout, OSQP in HPIPM's stead."""
    name = options.qpsol
    if name not in QP_SOLVERS:
        raise ValueError(f"qpsol must be one of {', '.join(QP_SOLVERS)}, got {name!r}")
    if name == "hpipm" and layout is None:
        name = "osqp"
    if name == "hpipm" and options.condense and condensable(J.sparsity(), layout):
        return CondensedQp(H, J, options, layout)
    if options.convexify == "project-reduced":
        raise ValueError("convexify = 'project-reduced' needs HPIPM on the condensed QP")
    sizes = (layout.N, layout.nx, layout.nu, layout.ng) if name == "hpipm" else None
    return SparseQp(H, J, name, options, sizes)


def _csc(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(sp.colind(), dtype=int), np.asarray(sp.row(), dtype=int)


def sum_violation(v: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> float:
    """sqpmethod's L1 infeasibility: the sum of the amounts outside the bounds."""
    return float(np.sum(np.maximum(lb - v, 0.0) + np.maximum(v - ub, 0.0)))


class StepFunctions:
    """The CasADi functions and the QP solver of one NLP structure (made once).

    Parameters
    ----------
    nlp
        ``{"x", "p", "f", "g"}`` as CasADi SX.
    options
        How the steps are made.
    layout
        The NLP's stage layout (:class:`~wmr_ocp.switched.backends.stages.StageLayout`,
        for HPIPM), or None.

    Attributes
    ----------
    qp : SparseQp or CondensedQp
        The QP's form; ``qp.qpsol`` is the QP solver in use (OSQP when HPIPM was asked
        for without a layout).
    """

    def __init__(self, nlp: dict, options: StepOptions, layout=None) -> None:
        x, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
        self.options = options
        lam_g = ca.SX.sym("lam_g", g.numel())
        grad_lag = ca.gradient(f + ca.dot(lam_g, g), x)
        H = convexified(ca.jacobian(grad_lag, x), options.convexify, options.margin)
        J = ca.jacobian(g, x)
        self.qp = qp_form(H, J, options, layout)
        # The QP's matrices, symbolic, and their arguments (tests build other forms of it).
        self.H, self.J, self.symbols = H, J, (x, p, lam_g)
        outs = [f, ca.gradient(f, x), g, grad_lag, *self.qp.outputs]
        self._lin = Buffered(ca.Function("linearize", [x, p, lam_g], outs))
        self._fg = Buffered(ca.Function("fg", [x, p], [f, g]))
        # Which variables' Lagrangian gradient and which rows' Jacobian each Param
        # enters (the test of a linearization made at other Params, :meth:`stale`).
        self._var_ptr, self._var_idx = _csc(ca.jacobian_sparsity(grad_lag, p))
        nz_ptr, nz_idx = _csc(ca.jacobian_sparsity(J.nz[:], p))
        self._row_ptr = nz_ptr
        self._row_idx = np.asarray(J.sparsity().get_triplet()[0], dtype=int)[nz_idx]

    @property
    def qpsol(self) -> str:
        """The QP solver in use."""
        return self.qp.qpsol

    def values(self, x: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
        """``f`` and ``g`` at ``(x, p)``."""
        f, g = self._fg(x, p)
        return float(f[0]), g

    def linearize(self, x, p, lam_x, lam_g) -> Linearization:
        """The preparation phase at ``(x, p)`` with the multipliers ``lam``."""
        t0 = time.perf_counter()
        f, grad_f, g, grad_lag, *blocks = self._lin(x, p, lam_g)
        return Linearization(
            x=np.array(x, dtype=float),
            p=np.array(p, dtype=float),
            lam_x=np.array(lam_x, dtype=float),
            lam_g=np.array(lam_g, dtype=float),
            f=float(f[0]),
            grad_f=grad_f,
            g=g,
            grad_lag=grad_lag,
            qp=self.qp.prepare(*blocks),
            seconds=time.perf_counter() - t0,
        )

    def stale(
        self, lin: Linearization, p: np.ndarray, fixed: np.ndarray, dropped: np.ndarray
    ) -> bool:
        """Whether ``lin``, made at other Params than ``p``, no longer gives this step.

        A Param that moved must enter only the constants of the rows (they are taken at
        the new Params), or the Lagrangian's gradient of ``fixed`` variables (held by
        their bounds at this step, or tied to such by a gap row) and the Jacobian of
        ``dropped`` rows (without a free variable at this step): those change no
        direction of the QP.
        """
        for q in np.flatnonzero(p != lin.p):
            touched = self._var_idx[self._var_ptr[q] : self._var_ptr[q + 1]]
            rows = self._row_idx[self._row_ptr[q] : self._row_ptr[q + 1]]
            if not (fixed[touched].all() and dropped[rows].all()):
                return True
        return False

    def step(self, lin: Linearization, point: dict, max_iter_ls: int | None = None) -> Step:
        """The feedback phase: the QP at ``lin`` with the bounds of ``point``, then the
        step (see the module's text; ``max_iter_ls``: the backtracking trials of this
        step, None: the options').

        Parameters
        ----------
        lin
            The preparation phase's linearization.
        point
            ``x0`` (the iterate with the new bounds put in: where the merit starts),
            ``g0`` (the rows there), optionally ``f0`` (the objective there), ``p``,
            ``lbx``, ``ubx``, ``lbg``, ``ubg`` (the rows without a free variable already
            open: infinite bounds).
        """
        p, lbx, ubx = point["p"], point["lbx"], point["ubx"]
        lbg, ubg = point["lbg"], point["ubg"]
        # The rows' constants at the new Params (an initial state z(0) = z0 moved).
        g_lin = lin.g if np.array_equal(p, lin.p) else self.values(lin.x, p)[1]
        t0 = time.perf_counter()
        sol = self.qp.solve(lin.qp, lin.grad_f, lbx - lin.x, ubx - lin.x, lbg - g_lin, ubg - g_lin)
        qp_s = time.perf_counter() - t0
        if not sol.ok:
            return Step(lin.x, lin.lam_x, lin.lam_g, float("nan"), point["g0"], 0.0, False,
                        sol.status, sol.iterations, qp_s, 0)  # fmt: skip
        lam_qp = np.concatenate([sol.lam_x, sol.lam_g])
        t, f, g, trials = self._line_search(lin, point, sol.dx, lam_qp, max_iter_ls)
        return Step(
            x=np.clip(lin.x + t * sol.dx, lbx, ubx),
            lam_x=(1 - t) * lin.lam_x + t * sol.lam_x,
            lam_g=(1 - t) * lin.lam_g + t * sol.lam_g,
            f=f,
            g=g,
            t=t,
            qp_success=True,
            qp_status=sol.status,
            qp_iterations=sol.iterations,
            qp_s=qp_s,
            line_search=trials,
        )

    def _line_search(
        self, lin, point, dx, lam_qp, max_iter_ls=None
    ) -> tuple[float, float, np.ndarray, int]:
        """sqpmethod's backtracking on ``f + sigma * L1 infeasibility`` from the point
        ``x0`` (its last trial is taken whatever the merit says); the trial points are
        kept inside the bounds, so that a pinned variable lands on its value."""
        p, lbx, ubx = point["p"], point["lbx"], point["ubx"]
        lbg, ubg = point["lbg"], point["ubg"]
        o = self.options
        trials = o.max_iter_ls if max_iter_ls is None else max_iter_ls
        if trials <= 0:
            f, g = self.values(np.clip(lin.x + dx, lbx, ubx), p)
            return 1.0, f, g, 1
        x0, g0 = point["x0"], point["g0"]
        f0 = point.get("f0")
        if f0 is None:
            f0 = self.values(x0, p)[0]
        sigma = 1.01 * float(np.max(np.abs(lam_qp), initial=0.0))
        infeas = sum_violation(x0, lbx, ubx) + sum_violation(g0, lbg, ubg)
        merit = f0 + sigma * infeas
        slope = float(np.dot(dx, lin.grad_f)) - sigma * infeas
        t = 1.0
        for trial in range(1, trials + 1):
            x = np.clip(lin.x + t * dx, lbx, ubx)
            f, g = self.values(x, p)
            cand = f + sigma * (sum_violation(x, lbx, ubx) + sum_violation(g, lbg, ubg))
            if (np.isfinite(cand) and cand <= merit + t * o.c1 * slope) or trial == trials:
                return t, f, g, trial
            t *= o.beta
        raise AssertionError("unreachable")  # pragma: no cover
