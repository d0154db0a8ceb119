"""HPIPM's QP with the stage-ordered NLP's copies condensed out (:class:`CondensedQp`).

See :mod:`~wmr_ocp.switched.backends.qp_forms` for what it is and why. The work is done
per group of stages of the same shape (the first, the middle ones, the last), on stacked
numpy arrays, so its cost does not grow with the Python loop over stages.

Notation per stage ``k < N`` of the lifted NLP: the unknowns ``(y_k, w_k)`` with ``y_k =
(x_k, u_k)`` (``own`` of them) and the copy ``w_k`` (``nw``); the rows: ``nw`` gap rows
``x_{k+1} - w_k``, then the path rows, of which the ``E`` rows (those holding ``w_k``,
``nw`` of them) are condensed and the ``O`` rows kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from wmr_ocp.switched.backends.qp_forms import QpSolution, _Conic, conic_options


@dataclass
class _Group:
    """Stages of one shape and their index arrays (lifted and condensed)."""

    ks: np.ndarray  # the stages
    own: int
    nw: int
    E: np.ndarray  # path-local rows holding the copy
    O: np.ndarray  # path-local rows kept
    hidx: np.ndarray = None  # (G, n, n) into the Hessian blocks output
    jidx: np.ndarray = None  # (G, ng, n) into the path-row blocks output
    cols: np.ndarray = None  # (G, n) lifted unknowns of each stage
    rows_gap: np.ndarray = None  # (G, nw) lifted gap rows
    rows_E: np.ndarray = None  # (G, nw) lifted E rows
    rows_O: np.ndarray = None  # (G, nO) lifted O rows
    cvar: np.ndarray = None  # (G, own) condensed unknowns
    cgap: np.ndarray = None  # (G, nw) condensed gap rows
    cO: np.ndarray = None  # (G, nO) condensed kept rows
    nxt: np.ndarray = None  # (G, nw) lifted unknowns x_{k+1}
    extra: dict = field(default_factory=dict)


def condensable(J: ca.Sparsity, layout) -> bool:
    """Whether each stage's copy ``w_k`` is held by exactly ``nx[k+1]`` path rows of its
    stage (the implicit rows of a one-step scheme), so that they can be solved for it."""
    try:
        _stage_rows(J, layout)
    except ValueError:
        return False
    return True


def _offsets(layout):
    N, nx, nu, ng = layout.N, layout.nx, layout.nu, layout.ng
    n = [nx[k] + nu[k] for k in range(N + 1)]
    nw = [nx[k + 1] if k < N else 0 for k in range(N + 1)]
    col0 = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(int)
    row0 = np.concatenate([[0], np.cumsum([nw[k] + ng[k] for k in range(N + 1)])[:-1]])
    return n, nw, col0, row0.astype(int)


def _stage_rows(J: ca.Sparsity, layout) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per stage, the path-local indices of its ``E`` and ``O`` rows."""
    N, ng = layout.N, layout.ng
    n, nw, col0, row0 = _offsets(layout)
    r, c = (np.asarray(a, dtype=int) for a in J.get_triplet())
    is_w = np.zeros(J.size2(), dtype=bool)
    for k in range(N):
        is_w[col0[k] + n[k] - nw[k] : col0[k] + n[k]] = True
    holds_w = np.zeros(J.size1(), dtype=bool)
    holds_w[r[is_w[c]]] = True
    out = []
    for k in range(N + 1):
        path = row0[k] + nw[k] + np.arange(ng[k])
        E = np.flatnonzero(holds_w[path])
        if k < N and E.size != nw[k]:
            raise ValueError(f"stage {k}: {E.size} rows hold its copy, not {nw[k]}")
        out.append((E, np.flatnonzero(~holds_w[path])))
    return out


class CondensedQp:
    """HPIPM on the QP with the copies condensed out (see the module's text).

    Parameters
    ----------
    H, J
        The lifted NLP's convexified Hessian and Jacobian (SX).
    options
        The step's options (HPIPM's).
    layout
        The lifted NLP's stage layout.
    """

    qpsol = "hpipm"

    def __init__(self, H: ca.SX, J: ca.SX, options, layout) -> None:
        N, nx, ng = layout.N, layout.nx, layout.ng
        n, nw, col0, row0 = _offsets(layout)
        rows = _stage_rows(J.sparsity(), layout)
        self.n_x, self.n_g = J.size2(), J.size1()
        own = [n[k] - nw[k] for k in range(N + 1)]
        nO = [rows[k][1].size for k in range(N + 1)]
        cc0 = np.concatenate([[0], np.cumsum(own)[:-1]]).astype(int)
        cr0 = np.concatenate([[0], np.cumsum([nw[k] + nO[k] for k in range(N + 1)])[:-1]])
        self.nv, self.nr = int(sum(own)), int(sum(nw) + sum(nO))
        # What the preparation evaluates: each stage's dense Hessian block and path rows.
        hblocks, jblocks, hoff, joff = [], [], [0], [0]
        for k in range(N + 1):
            sl = slice(int(col0[k]), int(col0[k] + n[k]))
            hblocks.append(ca.vec(ca.densify(H[sl, sl])))
            path = slice(int(row0[k] + nw[k]), int(row0[k] + nw[k] + ng[k]))
            jblocks.append(ca.vec(ca.densify(J[path, sl])))
            hoff.append(hoff[-1] + n[k] ** 2)
            joff.append(joff[-1] + ng[k] * n[k])
        self.outputs = [ca.vertcat(*hblocks), ca.vertcat(*jblocks)]
        # Stages grouped by shape; the terminal stage is a group with nw = 0.
        keys: dict[tuple, list[int]] = {}
        for k in range(N + 1):
            E, O = rows[k]
            keys.setdefault((n[k], nw[k], ng[k], tuple(E), tuple(O)), []).append(k)
        self.groups = []
        h_rc, a_rc = [], []  # condensed triplets, in the order the values are made
        for (nk, w, g, E, O), ks in keys.items():
            ks = np.array(ks)
            gr = _Group(ks=ks, own=nk - w, nw=w, E=np.array(E, dtype=int), O=np.array(O, dtype=int))
            a_n = np.arange(nk)
            gr.cols = col0[ks][:, None] + a_n
            # Column-major blocks: entry (i, j) of a stage's block at offset + i + rows * j.
            i, j = a_n[None, :, None], a_n[None, None, :]
            gr.hidx = np.asarray(hoff)[ks][:, None, None] + i + nk * j
            gr.jidx = np.asarray(joff)[ks][:, None, None] + np.arange(g)[None, :, None] + g * j
            path0 = (row0[ks] + w)[:, None]
            gr.rows_gap = row0[ks][:, None] + np.arange(w)
            gr.rows_E, gr.rows_O = path0 + gr.E, path0 + gr.O
            gr.cvar = cc0[ks][:, None] + np.arange(gr.own)
            gr.cgap = cr0[ks][:, None] + np.arange(w)
            gr.cO = (cr0[ks] + w)[:, None] + np.arange(gr.O.size)
            if w:
                gr.nxt = col0[ks + 1][:, None] + np.arange(w)
            self.groups.append(gr)
            # H': the dense (own x own) block of each stage, values in (G, i, j) order.
            i, j = np.meshgrid(np.arange(gr.own), np.arange(gr.own), indexing="ij")
            h_rc.append((gr.cvar[:, i].reshape(-1), gr.cvar[:, j].reshape(-1)))
            if w:  # A' gap rows: -T over the stage, +I on x_{k+1}
                i, j = np.meshgrid(np.arange(w), np.arange(gr.own), indexing="ij")
                a_rc.append((gr.cgap[:, i].reshape(-1), gr.cvar[:, j].reshape(-1)))
                nxt_c = cc0[ks + 1][:, None] + np.arange(w)
                a_rc.append((gr.cgap.reshape(-1), nxt_c.reshape(-1)))
            i, j = np.meshgrid(np.arange(gr.O.size), np.arange(gr.own), indexing="ij")
            a_rc.append((gr.cO[:, i].reshape(-1), gr.cvar[:, j].reshape(-1)))
        self._h_sp, self._h_map = _triplets(self.nv, self.nv, h_rc)
        self._a_sp, self._a_map = _triplets(self.nr, self.nv, a_rc)
        lay = (N, list(nx), [own[k] - nx[k] for k in range(N + 1)], nO)
        self.layout = lay
        self.conic = _Conic("hpipm", self._h_sp, self._a_sp, conic_options("hpipm", options, lay))
        # Eigenvalues of each condensed stage's Hessian clipped at this (None: as is).
        self.project = options.margin if options.convexify == "project-reduced" else None

    def prepare(self, hb: np.ndarray, jb: np.ndarray):
        """The condensed QP's matrices from the stage blocks (the preparation phase), or
        None where an ``E_w`` block is singular (the step then fails)."""
        h_vals, a_vals, per = [], [], []
        try:
            for gr in self.groups:
                Hk, Jk = hb[gr.hidx], jb[gr.jidx]
                own, w = gr.own, gr.nw
                P = np.zeros((len(gr.ks), own + w, own))
                P[:, :own, :] = np.eye(own)
                d = {"Hk": Hk}
                if w:
                    JE = Jk[:, gr.E, :]
                    Einv = np.linalg.inv(JE[:, :, own:])
                    T = -Einv @ JE[:, :, :own]
                    P[:, own:, :] = T
                    d |= {"Einv": Einv, "T": T}
                CO = Jk[:, gr.O, :]
                d["COw"] = CO[:, :, own:]
                Hc = P.transpose(0, 2, 1) @ Hk @ P
                if self.project is not None:
                    lam, V = np.linalg.eigh(Hc)
                    Hc = (V * np.maximum(lam, self.project)[:, None, :]) @ V.transpose(0, 2, 1)
                h_vals.append(Hc.reshape(-1))
                if w:
                    a_vals += [-d["T"].reshape(-1), np.ones(len(gr.ks) * w)]
                a_vals.append((CO @ P).reshape(-1))
                per.append(d)
        except np.linalg.LinAlgError:
            return None
        h = np.empty(self._h_sp.nnz())
        h[self._h_map] = np.concatenate(h_vals)
        a = np.empty(self._a_sp.nnz())
        a[self._a_map] = np.concatenate(a_vals)
        return h, a, per

    def solve(self, prep, grad_f, lbx, ubx, lba, uba) -> QpSolution:
        """The lifted QP (same arguments as :meth:`SparseQp.solve`), solved condensed."""
        if prep is None:
            return _failed(self, "the implicit rows are singular in the copies")
        h, a, per = prep
        g_c, lbx_c, ubx_c = np.empty(self.nv), np.empty(self.nv), np.empty(self.nv)
        lba_c, uba_c = np.empty(self.nr), np.empty(self.nr)
        cs = []
        for gr, d in zip(self.groups, per, strict=True):
            own, w = gr.own, gr.nw
            ycols = gr.cols[:, :own]
            q = grad_f[gr.cols]
            lbx_c[gr.cvar], ubx_c[gr.cvar] = lbx[ycols], ubx[ycols]
            c = np.zeros((len(gr.ks), w))
            if w:
                lo, hi = lba[gr.rows_E], uba[gr.rows_E]
                beta = lba[gr.rows_gap]
                open_ = np.isinf(lo).all(1) & np.isinf(hi).all(1)
                held = ~open_ & (lo == hi).all(1)
                if not (open_ | held).all():
                    k = int(gr.ks[np.flatnonzero(~(open_ | held))[0]])
                    return _failed(self, f"the implicit rows of stage {k} are neither "
                                         "equalities nor all open")  # fmt: skip
                c[held] = np.einsum("gij,gj->gi", d["Einv"][held], lo[held])
                if open_.any():  # a stage held fixed: dynamics its fixed values satisfy
                    fx = open_[:, None]
                    yl, yu = lbx[ycols], ubx[ycols]
                    nl, nu_ = lbx[gr.nxt], ubx[gr.nxt]
                    if not ((yl == yu) | ~fx).all() or not ((nl == nu_) | ~fx).all():
                        return _failed(self, "a stage with open implicit rows is not fixed")
                    ty = np.einsum("gij,gj->gi", d["T"][open_], yl[open_])
                    c[open_] = nl[open_] - beta[open_] - ty
                v = q + np.einsum("gij,gj->gi", d["Hk"][:, :, own:], c)
                g_c[gr.cvar] = v[:, :own] + np.einsum("gji,gj->gi", d["T"], v[:, own:])
                lba_c[gr.cgap] = uba_c[gr.cgap] = c + beta
            else:
                g_c[gr.cvar] = q
            shift = np.einsum("gij,gj->gi", d["COw"], c) if w else 0.0
            lba_c[gr.cO] = lba[gr.rows_O] - shift
            uba_c[gr.cO] = uba[gr.rows_O] - shift
            cs.append(c)
        ok, status, iters, y, lx, la = self.conic(
            h=h, g=g_c, a=a, lbx=lbx_c, ubx=ubx_c, lba=lba_c, uba=uba_c
        )
        dx, lam_x, lam_g = np.zeros(self.n_x), np.zeros(self.n_x), np.zeros(self.n_g)
        for gr, d, c in zip(self.groups, per, cs, strict=True):
            own, w = gr.own, gr.nw
            yk = y[gr.cvar]
            z = np.concatenate([yk, np.einsum("gij,gj->gi", d["T"], yk) + c], 1) if w else yk
            dx[gr.cols] = z
            lam_x[gr.cols[:, :own]] = lx[gr.cvar]
            lam_O = la[gr.cO]
            lam_g[gr.rows_O] = lam_O
            if w:
                pi = la[gr.cgap]
                lam_g[gr.rows_gap] = pi
                # The implicit rows' multipliers from the stationarity in w_k (0 where
                # they are open: a held stage).
                r = (pi - np.einsum("gij,gj->gi", d["Hk"][:, own:, :], z) - grad_f[gr.cols][:, own:]
                     - np.einsum("gji,gj->gi", d["COw"], lam_O))  # fmt: skip
                lam_E = np.einsum("gji,gj->gi", d["Einv"], r)
                lam_E[np.isinf(lba[gr.rows_E]).all(1)] = 0.0
                lam_g[gr.rows_E] = lam_E
        return QpSolution(ok, status, iters, dx, lam_x, lam_g)


def _failed(qp: CondensedQp, why: str) -> QpSolution:
    z = np.zeros(qp.n_x)
    return QpSolution(False, why, None, z, z.copy(), np.zeros(qp.n_g))


def _triplets(nrow: int, ncol: int, parts) -> tuple[ca.Sparsity, np.ndarray]:
    """The sparsity of the triplets ``parts`` and, for each, its nonzero's index."""
    r = np.concatenate([p[0] for p in parts]).astype(int)
    c = np.concatenate([p[1] for p in parts]).astype(int)
    sp, mapping = ca.Sparsity.triplet(nrow, ncol, r.tolist(), c.tolist(), True)
    if sp.nnz() != r.size:
        raise ValueError("condensed QP: repeated entries")
    return sp, np.asarray(mapping, dtype=int)
