"""The node-by-node translation (one CasADi call per Pyomo node, then ``ca.cse``) that
:mod:`wmr_ocp.switched.backends.translate` made before its graph walk
(:mod:`wmr_ocp.switched.backends.exprdag`): the reference the faster one is checked
against, entry by entry."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pyomo.core.expr as EXPR
import pyomo.environ as pyo
from pyomo.core.expr.numvalue import native_numeric_types

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.exprdag import _UNARY
from wmr_ocp.switched.backends.translate import Translation, structure_signature


class _Translator:
    def __init__(self) -> None:
        self.var_sym: dict[int, ca.SX] = {}
        self.par_sym: dict[int, ca.SX] = {}
        self.variables: list = []
        self.parameters: list = []
        self.named: dict[int, ca.SX] = {}
        self.nodes: dict[int, tuple] = {}

    def parameter(self, q) -> ca.SX:
        """The CasADi parameter of a mutable Param or a fixed variable (made once)."""
        sym = self.par_sym.get(id(q))
        if sym is None:
            sym = self.par_sym[id(q)] = ca.SX.sym(f"p{len(self.parameters)}")
            self.parameters.append(q)
        return sym

    def leaf_var(self, v) -> ca.SX:
        if v.fixed:
            return self.parameter(v)
        key = id(v)
        sym = self.var_sym.get(key)
        if sym is None:
            sym = self.var_sym[key] = ca.SX.sym(f"x{len(self.variables)}")
            self.variables.append(v)
        return sym

    def leaf_param(self, q):
        if q.is_constant():  # an immutable Param: a number
            return float(pyo.value(q))
        return self.parameter(q)

    def __call__(self, e):
        if type(e) in native_numeric_types:
            return float(e)
        if not hasattr(e, "is_expression_type"):
            raise WmrOcpError(f"cannot translate object of type {type(e).__name__}: {e!r}")
        if e.is_variable_type():
            return self.leaf_var(e)
        if e.is_parameter_type():
            return self.leaf_param(e)
        if not e.is_expression_type():
            return float(pyo.value(e))  # NumericConstant and the like
        if e.is_named_expression_type():
            key = id(e)
            if key not in self.named:
                self.named[key] = self(e.expr)
            return self.named[key]
        # A node shared by several expressions (the builder calls a vector field once per
        # mode and time, so its entries share subexpressions) is translated once.
        # The node is kept with its translation: ``c.body`` builds a new, temporary
        # expression for some constraints, and a temporary's id is reused once it is
        # freed, which would hand one constraint another's translation.
        key = id(e)
        hit = self.nodes.get(key)
        if hit is None:
            hit = self.nodes[key] = (e, self.node(e))
        return hit[1]

    def node(self, e):
        args = [self(a) for a in e.args]
        if isinstance(e, EXPR.SumExpression):
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if isinstance(e, EXPR.ProductExpression):
            return args[0] * args[1]
        if isinstance(e, EXPR.DivisionExpression):
            return args[0] / args[1]
        if isinstance(e, EXPR.PowExpression):
            base, expo = args
            if isinstance(expo, float) and expo == 2.0:
                return base * base
            if isinstance(expo, float) and expo == int(expo) and isinstance(base, ca.SX):
                return ca.constpow(base, expo)
            return base**expo
        if isinstance(e, EXPR.NegationExpression):
            return -args[0]
        if isinstance(e, EXPR.UnaryFunctionExpression):
            name = e.getname()
            fn = _UNARY.get(name)
            if fn is None:
                raise WmrOcpError(f"unsupported function {name!r} in expression {e}")
            if isinstance(args[0], float):
                return float(getattr(math, name if name != "abs" else "fabs")(args[0]))
            return fn(args[0])
        if isinstance(e, EXPR.Expr_ifExpression):
            return ca.if_else(args[0], args[1], args[2])
        if isinstance(e, EXPR.InequalityExpression):
            return args[0] <= args[1] if not e.strict else args[0] < args[1]
        if isinstance(e, EXPR.EqualityExpression):
            return args[0] == args[1]
        if isinstance(e, EXPR.MaxExpression):
            out = args[0]
            for a in args[1:]:
                out = ca.fmax(out, a)
            return out
        if isinstance(e, EXPR.MinExpression):
            out = args[0]
            for a in args[1:]:
                out = ca.fmin(out, a)
            return out
        raise WmrOcpError(f"unsupported expression type {type(e).__name__}: {e}")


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
    tr = _Translator()
    objs = list(model.component_data_objects(pyo.Objective, active=True))
    if len(objs) != 1:
        raise WmrOcpError(f"the model must have exactly one active objective, it has {len(objs)}")
    obj = objs[0]
    sense = 1 if obj.sense == pyo.minimize else -1
    f = tr(obj.expr)
    bodies, all_cons = [], []
    for c in model.component_data_objects(pyo.Constraint, active=True):
        body = tr(c.body)
        bodies.append(ca.SX(body) if isinstance(body, float) else body)
        all_cons.append(c)
    x = ca.vertcat(*tr.var_sym.values()) if tr.var_sym else ca.SX(0, 1)
    p = ca.vertcat(*tr.par_sym.values()) if tr.par_sym else ca.SX(0, 1)
    # Rows with an empty Jacobian row hold no free variable: Params and numbers only.
    free_rows = np.zeros(len(bodies), dtype=bool)
    if bodies and tr.var_sym:
        rows, _ = ca.jacobian_sparsity(ca.vertcat(*bodies), x).get_triplet()
        free_rows[np.asarray(rows, dtype=int)] = True
    g = [b for b, k in zip(bodies, free_rows, strict=True) if k]
    cons = [c for c, k in zip(all_cons, free_rows, strict=True) if k]
    g_fixed = [b for b, k in zip(bodies, free_rows, strict=True) if not k]
    fixed_cons = [c for c, k in zip(all_cons, free_rows, strict=True) if not k]
    # Common subexpressions become one node: Pyomo builds each vector-field entry of each
    # mode as its own expression tree, so sin(theta), the friction law's square roots and
    # the like appear many times over; merged, the NLP costs what a hand-written one does.
    f_sx = sense * (f if not isinstance(f, float) else ca.SX(f))
    g_sx = ca.vertcat(*g) if g else ca.SX(0, 1)
    merged = ca.cse(ca.vertcat(f_sx, g_sx))
    f_sx, g_sx = merged[0], merged[1:]
    return Translation(
        x=x,
        p=p,
        f=f_sx,
        g=g_sx,
        variables=tr.variables,
        parameters=tr.parameters,
        constraints=cons,
        discrete=[not v.is_continuous() for v in tr.variables],
        sense=sense,
        signature=sig,
        seconds=time.perf_counter() - t0,
        g_fixed=ca.vertcat(*g_fixed) if g_fixed else ca.SX(0, 1),
        fixed_constraints=fixed_cons,
    )
