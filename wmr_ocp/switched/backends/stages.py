"""A translation reordered by stage, for solvers that exploit the OCP structure (fatrop).

Fatrop (with CasADi's ``structure_detection = "manual"``) solves

    min sum_k l_k(x_k, u_k)  s.t.  x_{k+1} = F_k(x_k, u_k),  path_k(x_k, u_k) in bounds

and reads it from an NLP laid out stage by stage (CasADi's ``fatrop_interface.cpp``):

* the unknowns are ``x_0, u_0, x_1, u_1, ..., x_N, u_N``;
* the rows are ``gap_0, path_0, gap_1, path_1, ..., gap_{N-1}, path_{N-1}, path_N``:
  stage k's ``nx[k+1]`` gap rows come *before* its ``ng[k]`` path rows;
* a gap row is ``x_{k+1} - F_k(x_k, u_k)`` with an identity (exactly +1) on ``x_{k+1}``
  and equal bounds; a path row holds only ``x_k`` and ``u_k``;
* the Hessian of the Lagrangian is block diagonal by stage: Fatrop keeps only the
  ``(x_k, u_k)`` blocks and silently drops every entry that couples two stages. Hence the
  objective, too, must be a sum of terms each of which lives in one stage.

A one-step scheme (midpoint, Radau, backward Euler) is not yet of that form: interval k's
state equation holds ``z(t_k)`` *and* ``z(t_{k+1})`` implicitly, and the midpoint cost
term holds both as well. The layout here lifts it generically, from the time index of
each variable alone:

* a state (a variable with a ``DerivativeVar``) at grid point ``t_k`` is ``x_k``;
* every other variable whose time lies in interval k, ``(t_k, t_{k+1}]`` (controls, mode
  weights, derivative variables, states at interior collocation points) is a control of
  stage k;
* a copy ``w_k`` of ``x_{k+1}`` is added to stage k's controls, substituted for
  ``x_{k+1}`` in the rows and objective terms of interval k, and tied to it by the gap
  ``x_{k+1} - w_k = 0``.

Rows and objective terms are put on a stage by the variables they hold: those with
controls of interval k (and states at ``t_k``, ``t_{k+1}``), or with states at ``t_k`` and
``t_{k+1}`` only, belong to stage k (lifted); those with states of one grid point ``t_j``
only belong to stage j (the initial condition to stage 0, a terminal one to stage N).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, fields
from functools import cached_property

import casadi as ca
import numpy as np
import pyomo.dae as dae
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.translate import (
    Translation,
    load_values,
    variable_bounds,
    variable_values,
)


@dataclass(frozen=True)
class StageLayout:
    """How a stage-ordered translation maps to the plain one.

    Attributes
    ----------
    N : int
        Number of stages minus one (intervals).
    nx, nu, ng : list of int
        States, controls and path rows per stage (length ``N + 1``), as Fatrop's options.
    x_from : numpy.ndarray
        For each lifted unknown, the index in the plain ``x`` of the variable it is (or,
        for a copy ``w_k``, the variable it copies).
    is_copy : numpy.ndarray of bool
        Which lifted unknowns are copies.
    g_from : numpy.ndarray
        For each lifted row, the index of the plain row, or -1 for a gap row.
    """

    N: int
    nx: list[int]
    nu: list[int]
    ng: list[int]
    x_from: np.ndarray
    is_copy: np.ndarray
    g_from: np.ndarray

    def lift(self, x: np.ndarray) -> np.ndarray:
        """A plain point in the lifted order; each copy takes its original's value."""
        return np.asarray(x, dtype=float).ravel()[self.x_from]

    def plain(self, x_lifted: np.ndarray, n: int | None = None) -> np.ndarray:
        """The plain point of a lifted one (copies dropped)."""
        keep = ~self.is_copy
        out = np.zeros(int(keep.sum()) if n is None else n)
        out[self.x_from[keep]] = np.asarray(x_lifted, dtype=float).ravel()[keep]
        return out

    def plain_rows(self, lam_g: np.ndarray, n: int | None = None) -> np.ndarray:
        """Row values (multipliers) of the plain rows, in the plain order."""
        rows = self.g_from >= 0
        out = np.zeros(int(rows.sum()) if n is None else n)
        out[self.g_from[rows]] = np.asarray(lam_g, dtype=float).ravel()[rows]
        return out


@dataclass
class StagedTranslation(Translation):
    """A :class:`Translation` in stage order (:func:`stage_translation`), with its layout.

    Attributes
    ----------
    layout : StageLayout
        Sizes per stage and the map back to the plain translation.
    objective_scale : float
        The factor a backend puts on ``f`` in its NLP (1: none).
    plain_variables : list or None
        The plain translation's variables: the values, bounds and results are read and
        written through them (a copy has its original's value and no bounds), a third
        fewer Pyomo calls than through the stand-ins (the real-time step's feedback reads
        them all).
    """

    layout: StageLayout | None = None
    objective_scale: float = 1.0
    plain_variables: list | None = None

    def variable_values(self) -> np.ndarray:
        if self.layout is None or self.plain_variables is None:
            return super().variable_values()
        return variable_values(self.plain_variables)[self.layout.x_from]

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.layout is None or self.plain_variables is None:
            return super().variable_bounds()
        lb, ub = variable_bounds(self.plain_variables)
        lb, ub = lb[self.layout.x_from], ub[self.layout.x_from]
        lb[self.layout.is_copy], ub[self.layout.is_copy] = -np.inf, np.inf
        return lb, ub

    def load(self, x: np.ndarray) -> None:
        if self.layout is None or self.plain_variables is None:
            return super().load(x)
        own, mine = self._own
        load_values(mine, np.asarray(x, dtype=float).ravel()[own])

    @cached_property
    def _own(self) -> tuple[np.ndarray, list]:
        """Which unknowns are no copies, and their plain variables (made once: every
        real-time step loads its result through them)."""
        own = ~self.layout.is_copy
        return own, [self.plain_variables[i] for i in self.layout.x_from[own]]


class _Copy:
    """The stand-in for a copy ``w_k`` in a Translation's variable list: it starts at its
    original's value, has no bounds of its own and is not written back."""

    def __init__(self, var) -> None:
        self.var = var
        self.lb = self.ub = None
        self.bounds = (None, None)
        self.name = f"copy of {var.name}"

    @property
    def value(self):
        return self.var.value

    def is_continuous(self) -> bool:
        return True

    def set_value(self, val, skip_validation: bool = False) -> None:
        pass


class _Gap:
    """The stand-in for a gap row ``x_{k+1} - w_k = 0`` in a Translation's row list."""

    lower = upper = 0.0

    def __init__(self, var) -> None:
        self.name = f"gap of {var.name}"


def _time_of(v, time) -> float | None:
    """The entry of ``v``'s index that belongs to the set ``time`` (None: not indexed by it)."""
    comp = v.parent_component()
    if not comp.is_indexed():
        return None
    idx = v.index()
    idx = idx if isinstance(idx, tuple) else (idx,)
    pos = 0
    for s in comp.index_set().subsets():
        if s is time:
            return float(idx[pos])
        pos += s.dimen if isinstance(s.dimen, int) else 1
    return None


def pyomo_stages(model: pyo.Block, variables: list, grid=None) -> tuple[np.ndarray, np.ndarray]:
    """Stage and kind of each variable of a discretized Pyomo DAE model.

    Parameters
    ----------
    model
        The model; its states are the variables that have a ``DerivativeVar``, its time
        the ``ContinuousSet`` they are differentiated by.
    variables
        The Pyomo VarData of a translation's ``x``.
    grid
        The interval boundaries ``t_0 < ... < t_N`` (by default the time set's finite
        elements).

    Returns
    -------
    stage : numpy.ndarray of int
        The grid point of a state at a grid point, else the interval of the variable's time.
    is_state : numpy.ndarray of bool
        Whether the variable is a state at a grid point (a stage's ``x``).

    Raises
    ------
    WmrOcpError
        For a variable without a time index (a free final time or another parameter to
        optimize): Fatrop's CasADi interface has no global unknowns.
    """
    # A discretization turns the DerivativeVars' type into Var: found by class instead.
    derivs = [
        c
        for c in model.component_objects(pyo.Var, descend_into=True)
        if isinstance(c, dae.DerivativeVar)
    ]
    state_comps = {id(dv.get_state_var()) for dv in derivs}
    time_sets = {id(s): s for dv in derivs for s in dv.get_continuousset_list()}
    if len(time_sets) != 1:
        names = ", ".join(s.name for s in time_sets.values()) or "none"
        raise WmrOcpError(f"a stage layout needs one time set of derivatives, found: {names}")
    (time,) = time_sets.values()
    grid = np.asarray(time.get_finite_elements() if grid is None else grid, dtype=float)
    tol = 1e-9 * max(1.0, float(np.abs(grid).max()))
    stage = np.empty(len(variables), dtype=int)
    is_state = np.zeros(len(variables), dtype=bool)
    untimed = []
    for i, v in enumerate(variables):
        t = _time_of(v, time)
        if t is None:
            untimed.append(v.name)
            continue
        j = int(np.argmin(np.abs(grid - t)))
        if abs(grid[j] - t) <= tol and id(v.parent_component()) in state_comps:
            stage[i], is_state[i] = j, True
        else:  # interval k holds (t_k, t_{k+1}]; a non-state at t_0 goes to the first
            stage[i] = min(
                max(int(np.searchsorted(grid, t - tol, side="left")) - 1, 0), len(grid) - 2
            )
    if untimed:
        raise WmrOcpError(
            f"{len(untimed)} variables have no time index ({', '.join(untimed[:5])}): a stage "
            "layout (fatrop) has no place for unknowns outside the stages"
        )
    return stage, is_state


def _terms(f: ca.SX, x: ca.SX) -> list[ca.SX]:
    """``f`` as a sum of terms: sums, differences, negations and products or quotients by
    factors free of ``x`` (a weight, a Param) are opened up."""
    out, stack = [], [(f, None)]
    while stack:
        e, c = stack.pop()
        if e.is_op(ca.OP_ADD) or e.is_op(ca.OP_SUB):
            sign = -1.0 if e.is_op(ca.OP_SUB) else 1.0
            stack += [(e.dep(0), c), (e.dep(1), sign if c is None else sign * c)]
            continue
        if e.is_op(ca.OP_NEG):
            stack.append((e.dep(0), -1.0 if c is None else -c))
            continue
        if e.is_op(ca.OP_MUL) or e.is_op(ca.OP_DIV):
            a, b = e.dep(0), e.dep(1)
            if not ca.depends_on(b, x):
                b = b if e.is_op(ca.OP_MUL) else 1 / b
                stack.append((a, b if c is None else c * b))
                continue
            if e.is_op(ca.OP_MUL) and not ca.depends_on(a, x):
                stack.append((b, a if c is None else c * a))
                continue
        out.append(e if c is None else c * e)
    return out


def _row_stages(jac: ca.Sparsity, stage: np.ndarray, is_state: np.ndarray, what: list[str]):
    """Stage of each row (or term) and whether it holds ``x_{k+1}`` (to be lifted)."""
    n = jac.size1()
    rows, cols = (np.asarray(a, dtype=int) for a in jac.get_triplet())
    big = np.iinfo(np.int64).max
    lo_u, hi_u = np.full(n, big), np.full(n, -1)
    lo_x, hi_x = np.full(n, big), np.full(n, -1)
    u = ~is_state[cols]
    np.minimum.at(lo_u, rows[u], stage[cols[u]])
    np.maximum.at(hi_u, rows[u], stage[cols[u]])
    np.minimum.at(lo_x, rows[~u], stage[cols[~u]])
    np.maximum.at(hi_x, rows[~u], stage[cols[~u]])
    has_u, has_x = hi_u >= 0, hi_x >= 0
    k = np.where(has_u, lo_u, np.where(has_x, lo_x, 0))
    ok = (~has_u | (lo_u == hi_u)) & (~has_x | ((lo_x >= k) & (hi_x <= k + 1)))
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise WmrOcpError(
            f"{what[i]} couples more than one interval (controls of intervals "
            f"{lo_u[i] if has_u[i] else '-'}..{hi_u[i] if has_u[i] else '-'}, states of grid "
            f"points {lo_x[i] if has_x[i] else '-'}..{hi_x[i] if has_x[i] else '-'}): it has "
            "no place in a stage layout"
        )
    return k, has_x & (hi_x == k + 1)


def stage_translation(
    tr: Translation, stage: np.ndarray, is_state: np.ndarray
) -> StagedTranslation:
    """The stage-ordered, lifted form of a plain translation (see the module's text).

    Parameters
    ----------
    tr
        A plain translation.
    stage, is_state
        Per entry of ``tr.x``: its grid point (a state) or interval (any other unknown), as
        from :func:`pyomo_stages`.

    Returns
    -------
    StagedTranslation
        Same parameters, fixed rows and sense; ``x``, ``f`` and ``g`` in stage order, with
        stand-ins for the copies in ``variables`` and for the gaps in ``constraints``, so
        that its bounds, start point and :meth:`~Translation.load` work as usual; its
        ``layout`` has the sizes per stage and the map back to the plain translation.

    Raises
    ------
    WmrOcpError
        For a row or objective term that couples more than one interval.
    """
    t0 = _time.perf_counter()
    stage, is_state = np.asarray(stage, dtype=int), np.asarray(is_state, dtype=bool)
    N = int(stage[is_state].max(initial=0))
    if (~is_state).any():
        N = max(N, int(stage[~is_state].max()) + 1)
    nplain = tr.x.numel()
    xs = [tr.x[i] for i in range(nplain)]
    states = [np.flatnonzero(is_state & (stage == k)) for k in range(N + 1)]
    controls = [np.flatnonzero(~is_state & (stage == k)) for k in range(N + 1)]
    copies = [ca.SX.sym(f"w{k}_", len(states[k + 1])) for k in range(N)]
    # Interval-k rows and terms get w_k for x_{k+1}. Each holds x_k and x_{k+1} only, so
    # one substitution of every odd (or every even) grid point serves all even (odd) k.
    subst = [([], []), ([], [])]
    for k in range(N):
        for j, i in enumerate(states[k + 1]):
            subst[k % 2][0].append(xs[i])
            subst[k % 2][1].append(copies[k][j])

    terms = _terms(tr.f, tr.x)
    rows = [tr.g[i] for i in range(tr.g.numel())]
    both = ca.vertcat(*rows, *terms)
    what = [f"constraint {c.name}" for c in tr.constraints] + [
        f"objective term {i}" for i in range(len(terms))
    ]
    k_of, lifted = _row_stages(ca.jacobian_sparsity(both, tr.x), stage, is_state, what)
    out = [both[i] for i in range(both.numel())]
    for parity in (0, 1):
        sel = np.flatnonzero(lifted & (k_of % 2 == parity))
        old, new = subst[parity]
        if sel.size and old:
            done = ca.substitute(
                ca.vertcat(*[out[i] for i in sel]), ca.vertcat(*old), ca.vertcat(*new)
            )
            for j, i in enumerate(sel):
                out[i] = done[j]
    nrow = len(rows)
    f = ca.sum1(ca.vertcat(*out[nrow:])) if terms else ca.SX(0)

    x_parts, x_from, is_copy, variables = [], [], [], []
    g_parts, g_from, constraints = [], [], []
    nx, nu, ng = [], [], []
    row_k = k_of[:nrow]
    for k in range(N + 1):
        xk = states[k]
        own = [*xk, *controls[k]]
        x_parts += [xs[i] for i in own]
        x_from += own
        is_copy += [False] * len(own)
        variables += [tr.variables[i] for i in own]
        nxt = states[k + 1] if k < N else np.array([], dtype=int)
        if k < N:
            x_parts.append(copies[k])
            x_from += list(nxt)
            is_copy += [True] * len(nxt)
            variables += [_Copy(tr.variables[i]) for i in nxt]
            # Gap rows first: x_{k+1} - w_k, +1 on x_{k+1} as Fatrop checks.
            g_parts += [xs[i] - copies[k][j] for j, i in enumerate(nxt)]
            g_from += [-1] * len(nxt)
            constraints += [_Gap(tr.variables[i]) for i in nxt]
        path = np.flatnonzero(row_k == k)
        g_parts += [out[i] for i in path]
        g_from += list(path)
        constraints += [tr.constraints[i] for i in path]
        nx.append(len(xk))
        nu.append(len(controls[k]) + len(nxt))
        ng.append(len(path))
    x = ca.vertcat(*x_parts)
    g = ca.vertcat(*g_parts) if g_parts else ca.SX(0, 1)
    merged = ca.cse(ca.vertcat(f, g))
    layout = StageLayout(
        N=N,
        nx=nx,
        nu=nu,
        ng=ng,
        x_from=np.asarray(x_from, dtype=int),
        is_copy=np.asarray(is_copy, dtype=bool),
        g_from=np.asarray(g_from, dtype=int),
    )
    same = {f.name: getattr(tr, f.name) for f in fields(Translation) if f.init}
    return StagedTranslation(
        **same
        | dict(
            x=x,
            f=merged[0],
            g=merged[1:],
            variables=variables,
            constraints=constraints,
            discrete=[not v.is_continuous() for v in variables],
            seconds=tr.seconds + _time.perf_counter() - t0,
        ),
        layout=layout,
        plain_variables=list(tr.variables),
    )
