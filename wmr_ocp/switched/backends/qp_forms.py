"""The QP of an SQP step in the form its solver takes: as it is, or with the copies
condensed out of HPIPM's stages.

Each form gives the symbolic outputs the preparation phase evaluates (:attr:`outputs`),
turns their numbers into the QP's matrices (:meth:`prepare`, still in the preparation
phase) and solves the QP for given bounds (:meth:`solve`, the feedback phase). Numbers go
in and out of CasADi through :class:`Buffered` functions (numpy arrays shared with
CasADi's own buffers): converting a 20,000-entry vector to or from a ``DM`` costs
milliseconds through CasADi's Python typemaps, about 100 times what the copy costs.

* :class:`SparseQp`: the QP in the NLP's own variables and rows (HPIPM on the
  stage-ordered NLP, OSQP or qrqp on any).
* :class:`CondensedQp`: the stage-ordered NLP's copies ``w_k`` eliminated. The midpoint
  rule's rows of interval k hold ``z_{k+1}`` implicitly, through the copy ``w_k``; their
  linearization ``E_y dy_k + E_w dw_k = r_k`` (``y_k = (x_k, u_k)``) gives
  ``dw_k = T_k dy_k + c_k`` with ``T_k = -E_w^{-1} E_y``, ``c_k = E_w^{-1} r_k``, and the
  gap row ``x_{k+1} = w_k`` becomes HPIPM's explicit dynamics ``dx_{k+1} = T_k dy_k + b_k``.
  The stage's Hessian block becomes ``P' H_k P`` with ``P = [I; T_k]``. The stages shrink
  from ``nx + nu + nx`` unknowns to ``nx + nu`` and lose their ``nx`` implicit rows, which
  makes HPIPM's Riccati recursion about twice as fast on the robot (benchmarks/README.md).
  The QP's solution and multipliers are those of :class:`SparseQp`'s QP: the copies and
  the implicit rows' multipliers are recovered from the stage's stationarity in ``w_k``.
  A stage whose implicit rows have no free variable at this step (a closed loop's past
  interval) keeps dynamics that its fixed values satisfy.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from wmr_ocp import interrupts


class Buffered:
    """A CasADi function evaluated in place on numpy arrays (``Function.buffer``).

    Parameters
    ----------
    f
        The function; its inputs and outputs are read and written as their nonzeros.
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self._buf, self._eval = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self, *args) -> list[np.ndarray]:
        """Evaluate at ``args`` (numbers, or arrays of the inputs' nonzeros); returns
        copies of the outputs' nonzeros (the buffers are the next call's)."""
        for a, v in zip(self.args, args, strict=True):
            a[...] = v
        self._eval()
        return [r.copy() for r in self.res]

    def stats(self) -> dict:
        """The last evaluation's statistics (a QP solver's status)."""
        return self._buf.stats()


HPIPM_STATUS = {0: "Solved", 1: "Maximum iterations", 2: "Minimum step length", 3: "NaN"}
"""HPIPM's return flags."""


@dataclass
class QpSolution:
    """A QP's solution in the NLP's variables and rows.

    Attributes
    ----------
    ok : bool
        Whether the QP solver said it solved it.
    status : str
        Its word for how it ended.
    iterations : int or None
        Its iterations.
    dx, lam_x, lam_g : numpy.ndarray
        The step and the QP's multipliers (CasADi's signs).
    """

    ok: bool
    status: str
    iterations: int | None
    dx: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


class _Conic:
    """A ``casadi.conic`` object called in place, with its status.

    Each call takes a new buffer: the HPIPM interface of casadi 3.8.2 returns the first
    call's solution again from every later evaluation of the same buffer (qrqp does not),
    and a buffer costs about 0.3 ms. Every input and output is set: HPIPM writes every
    output.
    """

    def __init__(self, name: str, H: ca.Sparsity, A: ca.Sparsity, opts: dict) -> None:
        self.name = name
        self.fun = ca.conic("qp", name, {"h": H, "a": A}, {**opts, "error_on_fail": False})
        f = self.fun
        self._in = {k: f.index_in(k) for k in f.name_in()}
        self._args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]

    def __call__(self, **kw) -> tuple[bool, str, int | None, np.ndarray, np.ndarray, np.ndarray]:
        f = self.fun
        for a in self._args:
            a[...] = 0.0
        for k, v in kw.items():
            self._args[self._in[k]][...] = v
        buf, run = f.buffer()
        for i, a in enumerate(self._args):
            buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            buf.set_res(i, memoryview(r))
        with interrupts.solver_call() as call:
            run()
        call.check()
        stats = buf.stats()
        iters = stats.get("iter_count")
        iters = int(iters) if isinstance(iters, int | float) and 0 <= iters < 1e6 else None
        ok = bool(stats.get("success"))
        if self.name == "hpipm":
            flag = stats.get("return_status")
            status = HPIPM_STATUS.get(flag, f"return flag {flag}")
            ok = ok and flag == 0
        else:
            status = str(stats.get("return_status", ""))
        x, la, lx = (self._res[f.index_out(k)].copy() for k in ("x", "lam_a", "lam_x"))
        ok = ok and bool(np.all(np.isfinite(x)))
        return ok, status, iters, x, lx, la


def conic_options(name: str, options, layout=None) -> dict:
    """The options of the QP solver ``name`` from a step's options (HPIPM's need the
    stage sizes ``layout``: ``(N, nx, nu, ng)``)."""
    tol = options.qp_tol
    if name == "hpipm":
        N, nx, nu, ng = layout
        hp = {"mode": options.hpipm_mode, "iter_max": int(options.qp_max_iter)}
        if tol is not None:
            hp |= {k: float(tol) for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")}
        return {"N": N, "nx": nx, "nu": nu, "ng": ng, "hpipm": hp, "inf": options.hpipm_inf}
    if name == "osqp":
        eps = 1e-6 if tol is None else float(tol)
        osqp = {"verbose": False, "max_iter": int(options.qp_max_iter), "polish": False}
        return {"osqp": osqp | {"eps_abs": eps, "eps_rel": eps}}
    if name == "qrqp":
        opts = {"print_iter": False, "print_header": False, "max_iter": int(options.qp_max_iter)}
        if tol is not None:
            opts |= {"constr_viol_tol": float(tol), "dual_inf_tol": float(tol)}
        return opts
    raise ValueError(f"no QP solver {name!r}")


class SparseQp:
    """The QP in the NLP's own variables and rows.

    Parameters
    ----------
    H, J
        The convexified Hessian and the Jacobian (SX).
    name
        The QP solver.
    options
        The step's options.
    layout
        ``(N, nx, nu, ng)`` for HPIPM.
    """

    def __init__(self, H: ca.SX, J: ca.SX, name: str, options, layout=None) -> None:
        self.qpsol = name
        self.outputs = [H.nz[:], J.nz[:]]
        self.conic = _Conic(name, H.sparsity(), J.sparsity(), conic_options(name, options, layout))

    def prepare(self, h_nz: np.ndarray, j_nz: np.ndarray) -> tuple:
        """The QP's matrices: the nonzeros as they are."""
        return h_nz, j_nz

    def solve(self, prep, grad_f, lbx, ubx, lba, uba) -> QpSolution:
        """The QP ``min 1/2 d'Hd + grad_f'd, lba <= J d <= uba, lbx <= d <= ubx``."""
        h, a = prep
        ok, status, iters, x, lx, la = self.conic(
            h=h, g=grad_f, a=a, lbx=lbx, ubx=ubx, lba=lba, uba=uba
        )
        return QpSolution(ok, status, iters, x, lx, la)
