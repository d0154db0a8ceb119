"""Translation of a Pyomo model into a CasADi NLP, once per model structure.

The NLP is ``min f(x, p)  s.t.  lbg <= g(x, p) <= ubg,  lbx <= x <= ubx`` where

* ``x`` are the model's free (unfixed) variables that appear in an active constraint or the
  active objective;
* ``p`` are the mutable Params and the fixed variables, so that changing a Param or a fixed
  value needs no new translation: only ``p``'s numbers change;
* bounds (of variables and constraints) are read as numbers at every solve.

The expressions are read by :mod:`~wmr_ocp.switched.backends.exprdag`: a walk in pure Python
into one graph with equal subexpressions merged, then built in CasADi with one call per
level and operation of that graph, not one per node (benchmarks/README.md has the times).

A :class:`Translation` remembers the model *structure* it was made for (which constraints
are active, which variables are fixed, which are discrete); the solver layer translates
again only when that signature changes.

A constraint whose body holds no free variable (every variable in it is fixed, or it
holds only Params and numbers) is not a row of the NLP: it goes to ``g_fixed``, a
function of ``p`` alone, which the solver layer evaluates and checks at every solve
(a row without a free variable is an empty Jacobian row; IPOPT would count it against
the degrees of freedom and fail with ``Not_Enough_Degrees_Of_Freedom``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pyomo.environ as pyo
from pyomo.common.gc_manager import PauseGC
from pyomo.common.numeric_types import native_numeric_types

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.exprdag import ExprGraph
from wmr_ocp.switched.model.points import stored_data


def structure_signature(model: pyo.Block) -> tuple:
    """What a translation depends on besides numbers: active components, fixed and
    discrete variables. Cheap enough to compute before every solve (about 0.5 ms for the
    robot at N = 80: it is on the real-time step's critical path)."""
    cons = tuple(
        id(c)
        for comp in model.component_objects(pyo.Constraint, active=True, descend_into=True)
        for c in stored_data(comp)
        if c.active
    )
    objs = tuple(
        id(o)
        for comp in model.component_objects(pyo.Objective, active=True, descend_into=True)
        for o in stored_data(comp)
        if o.active
    )
    fixed, discrete = [], []
    continuous: dict[int, bool] = {}  # per domain (a handful of them)
    for comp in model.component_objects(pyo.Var, descend_into=True):
        for v in stored_data(comp):
            if v.fixed:
                fixed.append(id(v))
                continue
            domain = v.domain
            cont = continuous.get(id(domain))
            if cont is None:
                cont = continuous[id(domain)] = v.is_continuous()
            if not cont:
                discrete.append(id(v))
    return cons, objs, tuple(fixed), tuple(discrete)


@dataclass
class Translation:
    """A Pyomo model as CasADi symbols.

    Attributes
    ----------
    x, p : casadi.SX
        Decision variables and parameters (mutable Params and fixed variables).
    f : casadi.SX
        Objective (minimized; a maximized objective is negated).
    g : casadi.SX
        Constraint bodies.
    variables, parameters : list
        The Pyomo VarData of ``x`` and the Param/Var data of ``p``, in order.
    constraints : list
        The Pyomo ConstraintData of ``g``, in order.
    g_fixed : casadi.SX
        Bodies of the constraints without a free variable, functions of ``p`` only.
    fixed_constraints : list
        The Pyomo ConstraintData of ``g_fixed``, in order.
    discrete : list of bool
        Whether each entry of ``x`` is integer or binary.
    sense : int
        +1 to minimize, -1 if the objective is maximized.
    signature : tuple
        :func:`structure_signature` of the model when it was translated.
    seconds : float
        Time the translation took.
    """

    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    variables: list
    parameters: list
    constraints: list
    discrete: list[bool]
    sense: int
    signature: tuple
    seconds: float = 0.0
    g_fixed: ca.SX | None = None
    fixed_constraints: list | None = None
    # Per list of constraints: the bounds that are numbers, and those that hold Params.
    _bounds_read: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # -- numbers read at every solve ---------------------------------------------------
    def parameter_values(self) -> np.ndarray:
        return np.array([pyo.value(q) for q in self.parameters], dtype=float)

    def variable_values(self) -> np.ndarray:
        return variable_values(self.variables)

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return variable_bounds(self.variables)

    def constraint_bounds(self, constraints: list | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the rows of ``g`` (or of ``constraints``) as numbers.

        Bounds that are numbers are read once per list of constraints and kept while each
        constraint keeps its expression (``set_value`` gives it a new one); those that
        hold Params are evaluated at every call. Reading every bound through Pyomo cost
        a real-time step about 1 ms of its feedback.
        """
        cons = self.constraints if constraints is None else constraints
        kept = self._bounds_read.get(id(cons))
        if kept is None or kept[0] is not cons or not _same_expressions(cons, kept[1]):
            kept = self._bounds_read[id(cons)] = (cons, *_read_bounds(cons))
        _, _, lb, ub, moving = kept
        lb, ub = lb.copy(), ub.copy()
        for i, lo, up in moving:
            if lo is not None:
                lb[i] = pyo.value(lo)
            if up is not None:
                ub[i] = pyo.value(up)
        return lb, ub

    def load(self, x: np.ndarray) -> None:
        """Write a primal solution back into the Pyomo variables."""
        load_values(self.variables, x)


def variable_values(variables: list) -> np.ndarray:
    """The values of ``variables`` (an unset one: 0 or its nearest bound)."""
    out = np.zeros(len(variables))
    for i, v in enumerate(variables):
        val = v.value
        if val is None:
            lb, ub = v.lb, v.ub
            val = 0.0 if lb is None or lb <= 0 <= (ub if ub is not None else 1) else lb
            if ub is not None and val > ub:
                val = ub
        out[i] = val
    return out


def variable_bounds(variables: list) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of ``variables`` as numbers (none: an infinite one)."""
    bounds = [v.bounds for v in variables]  # (one domain lookup per variable)
    lb = np.array([-np.inf if b[0] is None else b[0] for b in bounds], dtype=float)
    ub = np.array([np.inf if b[1] is None else b[1] for b in bounds], dtype=float)
    return lb, ub


def load_values(variables: list, x: np.ndarray) -> None:
    """Write ``x`` into ``variables`` (rounded for the discrete ones)."""
    for v, val in zip(variables, np.asarray(x).ravel().tolist(), strict=True):
        if not v.is_continuous():
            val = round(val)
        v.set_value(val, skip_validation=True)


def _expression(c):
    """A row's expression (None for a stand-in row of a stage-ordered translation)."""
    return getattr(c, "expr", None)


def _same_expressions(cons: list, exprs: list) -> bool:
    return len(cons) == len(exprs) and all(
        _expression(c) is e for c, e in zip(cons, exprs, strict=True)
    )


def _constant(bound) -> bool:
    """Whether a bound is None or a number that no Param or Var moves."""
    if bound is None or bound.__class__ in native_numeric_types:
        return True
    return not bound.is_potentially_variable() and bound.is_constant()


def _read_bounds(cons: list) -> tuple[list, np.ndarray, np.ndarray, list]:
    """The expressions of ``cons``, their bounds that are numbers, and the rows whose
    bounds hold Params, as ``(row, lower, upper)`` (a None: that bound is a number)."""
    lb = np.full(len(cons), -np.inf)
    ub = np.full(len(cons), np.inf)
    moving = []
    for i, c in enumerate(cons):
        lo, up = c.lower, c.upper
        lo_fixed, up_fixed = _constant(lo), _constant(up)
        if lo is not None and lo_fixed:
            lb[i] = pyo.value(lo)
        if up is not None and up_fixed:
            ub[i] = pyo.value(up)
        if not (lo_fixed and up_fixed):
            moving.append((i, None if lo_fixed else lo, None if up_fixed else up))
    return [_expression(c) for c in cons], lb, ub, moving


def translate(model: pyo.Block) -> Translation:
    """Translate the active objective and constraints of ``model`` into CasADi.

    Raises
    ------
    WmrOcpError
        If the model has no or several active objectives, or an expression type that has
        no CasADi counterpart (external functions, logical expressions).
    """
    import time

    t0 = time.perf_counter()
    sig = structure_signature(model)
    objs = list(model.component_data_objects(pyo.Objective, active=True))
    if len(objs) != 1:
        hint = ""
        if not objs and hasattr(model, "ocp"):
            hint = " (a model of build_model gets its objectives from discretize(m, N))"
        raise WmrOcpError(
            f"the model must have exactly one active objective, it has {len(objs)}{hint}"
        )
    obj = objs[0]
    sense = 1 if obj.sense == pyo.minimize else -1
    graph = ExprGraph()
    all_cons = list(model.component_data_objects(pyo.Constraint, active=True))
    # The bodies stay referenced until the end: some are temporaries (see ExprGraph).
    # The walk allocates a node's worth of small objects per expression node, which
    # would set off full garbage collections over the whole Pyomo model (Pyomo's own
    # writers pause the collector likewise).
    with PauseGC():
        f_id = graph.add(obj.expr)
        bodies = [c.body for c in all_cons]
        ids = [graph.add(b) for b in bodies]
    x = ca.SX.sym("x", len(graph.variables))
    p = ca.SX.sym("p", len(graph.parameters))
    # Equal subexpressions are one node already (the graph is hash-consed): Pyomo builds
    # each vector-field entry of each mode as its own expression tree, so sin(theta), the
    # friction laws' square roots and the like appear many times over; merged, the NLP
    # costs what a hand-written one does.
    values = graph.build(x, p, [f_id, *ids])
    f_sx, rows = sense * values[0], values[1:]
    # Rows with an empty Jacobian row hold no free variable: Params and numbers only.
    free = np.zeros(len(ids), dtype=bool)
    if ids and x.numel():
        hit, _ = ca.jacobian_sparsity(rows, x).get_triplet()
        free[np.asarray(hit, dtype=int)] = True
    keep, drop = np.flatnonzero(free).tolist(), np.flatnonzero(~free).tolist()
    return Translation(
        x=x,
        p=p,
        f=f_sx,
        g=rows[keep] if keep else ca.SX(0, 1),
        variables=graph.variables,
        parameters=graph.parameters,
        constraints=[all_cons[i] for i in keep],
        discrete=[not v.is_continuous() for v in graph.variables],
        sense=sense,
        signature=sig,
        seconds=time.perf_counter() - t0,
        g_fixed=rows[drop] if drop else ca.SX(0, 1),
        fixed_constraints=[all_cons[i] for i in drop],
    )
