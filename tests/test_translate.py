"""Pyomo -> CasADi translation: values and gradients against Pyomo's own evaluation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pyomo.core.expr as EXPR
import pyomo.environ as pyo
import pytest
from pyomo.core.expr.calculus.derivatives import Modes, differentiate
from pyomo.core.expr.calculus.diff_with_pyomo import DifferentiationException

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends import structure_signature, translate


def _model():
    m = pyo.ConcreteModel()
    m.I = pyo.RangeSet(0, 3)
    m.x = pyo.Var(m.I, bounds=(0.2, 3.0), initialize=1.0)
    m.y = pyo.Var(initialize=0.5)
    m.k = pyo.Var(initialize=2.0)
    m.k.fix()
    m.p = pyo.Param(initialize=1.5, mutable=True)
    m.q = pyo.Param(m.I, initialize={i: 0.1 * i for i in range(4)}, mutable=True)
    m.e = pyo.Expression(expr=pyo.sin(m.x[0]) * m.x[1] + m.q[2])
    x, y = m.x, m.y
    shapes = [
        sum(m.q[i] * x[i] for i in m.I) + 3.0,
        x[0] * x[1] / (1 + x[2] ** 2) - x[3] ** 3,
        pyo.cos(x[0]) + pyo.tan(0.3 * x[1]) + pyo.exp(-x[2]) + pyo.log(x[3]),
        pyo.sqrt(x[0] + x[1]) * pyo.tanh(y) + abs(y - 0.1),
        x[0] ** m.p + m.k * x[1] ** 0.5 - (x[2] / m.p) ** 2,
        -m.e * pyo.atan(y) + pyo.sinh(0.5 * x[3]) - pyo.cosh(0.2 * y),
        pyo.asin(0.2 * y) + pyo.acos(0.1 * y) + pyo.log10(x[2]) + 2 ** x[0],
        (x[0] - x[1]) ** 2 + m.k**2 * y,
    ]
    m.c = pyo.ConstraintList()
    for s in shapes[1:]:
        m.c.add(s <= 10.0)
    m.c.add(pyo.inequality(-1.0, x[0] - y, 2.0))
    m.c.add(x[1] * y == m.p)
    # a constraint a user adds after the fact
    m.user = pyo.Constraint(expr=pyo.sqrt(x[2] ** 2 + y**2) >= m.q[1])
    m.obj = pyo.Objective(expr=shapes[0] + shapes[-1])
    return m


def _pyomo_values(m, tr, xval):
    for v, val in zip(tr.variables, xval, strict=True):
        v.set_value(val)
    exprs = [m.obj.expr] + [c.body for c in tr.constraints]
    vals = np.array([pyo.value(e) for e in exprs])
    grads, exact = [], []
    for e in exprs:
        try:
            grads.append(differentiate(e, wrt_list=tr.variables, mode=Modes.reverse_numeric))
            exact.append(True)
        except DifferentiationException:
            # Pyomo cannot differentiate tanh/sinh/cosh: Richardson-extrapolated central
            # differences of Pyomo's own values stand in (accurate to ~1e-9).
            grads.append(_richardson(e, tr.variables, xval))
            exact.append(False)
    return vals, np.array(grads), np.array(exact)


def _richardson(e, variables, xval, h=1e-3):
    g = []
    for i, v in enumerate(variables):

        def d(step, i=i, v=v):
            v.set_value(xval[i] + step)
            up = pyo.value(e)
            v.set_value(xval[i] - step)
            down = pyo.value(e)
            v.set_value(xval[i])
            return (up - down) / (2 * step)

        g.append((4 * d(h / 2) - d(h)) / 3)
    return g


def test_values_and_gradients_match_pyomo():
    m = _model()
    tr = translate(m)
    assert len(tr.variables) == 5 and len(tr.constraints) == len(list(m.c.values())) + 1
    F = ca.Function(
        "F", [tr.x, tr.p], [ca.vertcat(tr.f, tr.g), ca.jacobian(ca.vertcat(tr.f, tr.g), tr.x)]
    )
    rng = np.random.default_rng(3)
    for _ in range(60):
        xval = np.array(
            [rng.uniform(-0.9, 0.9) if v is m.y else rng.uniform(0.3, 2.5) for v in tr.variables]
        )
        m.p.set_value(rng.uniform(0.5, 2.5))
        m.q[2].set_value(rng.uniform(-1, 1))
        m.k.set_value(rng.uniform(0.5, 3))
        vals, grads, exact = _pyomo_values(m, tr, xval)
        cv, cj = F(xval, tr.parameter_values())
        cv, cj = np.array(cv).ravel(), np.array(cj)
        assert cv == pytest.approx(vals, rel=1e-10, abs=1e-12)
        assert cj[exact] == pytest.approx(grads[exact], rel=1e-10, abs=1e-10)
        assert cj[~exact] == pytest.approx(grads[~exact], rel=1e-7, abs=1e-7)


def test_bounds_params_and_structure_signature():
    m = _model()
    tr = translate(m)
    lb, ub = tr.variable_bounds()
    for v, lo, up in zip(tr.variables, lb, ub, strict=True):
        assert (lo, up) == ((-np.inf, np.inf) if v is m.y else (0.2, 3.0))
    m.p.set_value(2.0)
    assert tr.constraint_bounds()[0][-2] == 2.0  # x1 * y == p: the bound follows the Param
    assert structure_signature(m) == tr.signature
    m.y.fix(0.3)
    assert structure_signature(m) != tr.signature
    m.y.unfix()
    m.user.deactivate()
    assert structure_signature(m) != tr.signature


def test_unsupported_and_degenerate_models():
    m = pyo.ConcreteModel()
    m.x = pyo.Var()
    with pytest.raises(WmrOcpError, match="exactly one active objective"):
        translate(m)
    m.o1 = pyo.Objective(expr=m.x**2)
    m.o2 = pyo.Objective(expr=m.x)
    with pytest.raises(WmrOcpError, match="exactly one active objective"):
        translate(m)


@pytest.mark.parametrize(
    "scheme", ["midpoint", "legendre1", "radau1", "radau2", "radau3", "backward_euler"]
)
def test_translation_matches_pyomo_on_every_scheme(case1, scheme):
    """Every row of the translated NLP equals Pyomo's own value of that constraint's body
    at a random point (a shared-node cache once gave rows of one constraint to another:
    Pyomo builds some bodies anew on every access)."""
    from wmr_ocp.hilare.controller import build_wmr_model

    m = build_wmr_model(case1, N=3, scheme=scheme)
    tr = translate(m)
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, size=len(tr.variables))
    for v, val in zip(tr.variables, x, strict=True):
        v.set_value(float(val), skip_validation=True)
    g = np.array(ca.Function("g", [tr.x, tr.p], [tr.g])(x, tr.parameter_values())).ravel()
    want = np.array([pyo.value(c.body) for c in tr.constraints])
    assert np.allclose(g, want, rtol=1e-12, atol=1e-12)
    f = float(ca.Function("f", [tr.x, tr.p], [tr.f])(x, tr.parameter_values()))
    obj = next(m.component_data_objects(pyo.Objective, active=True))
    assert f == pytest.approx(pyo.value(obj), rel=1e-12)


def _odd_model():
    """Every kind of node the translation reads, and rows of Params only."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var(range(3), initialize=1.0)
    m.k = pyo.Var(initialize=0.7)
    m.k.fix()
    m.p = pyo.Param(initialize=1.5, mutable=True)
    m.c = pyo.Param(initialize=2.0)  # immutable: a number
    m.e = pyo.Expression(expr=m.x[0] * m.x[0] + m.c)
    m.e2 = pyo.Expression(expr=m.e**2 - m.x[1] ** 2)  # a named Expression of one
    x = m.x
    m.rows = pyo.ConstraintList()
    for body in [
        pyo.Expr_if(IF=x[0] <= x[1], THEN=x[0] ** 3, ELSE=-x[1]),
        pyo.Expr_if(IF=x[0] < 0.5, THEN=1.0, ELSE=x[2] ** 2),
        pyo.Expr_if(IF=x[1] == m.p, THEN=x[0], ELSE=2 * x[1]),
        EXPR.MaxExpression((x[0], x[1] * m.k, 1.0)) + EXPR.MinExpression((x[2], -x[0])),
        1.0 + 2.0 + x[0] - (3.0 - m.c) * x[1] + abs(x[2]) + pyo.floor(x[0]) + pyo.ceil(x[1]),
        x[0] ** m.p + 2 ** x[1] + x[2] ** 0.5 + x[0] ** -1 + m.c**m.c * x[1],
        m.e2 + m.e * m.k - pyo.exp(m.c) * pyo.log(m.p),
    ]:
        m.rows.add(body <= 5.0)
    m.only_params = pyo.Constraint(expr=m.p * m.k + m.c <= 10.0)  # no free variable
    m.only_fixed = pyo.Constraint(expr=pyo.inequality(0.0, m.k * m.c, 9.0))
    m.obj = pyo.Objective(expr=-m.e2 + pyo.sin(x[0]) * x[1], sense=pyo.maximize)
    return m


def _case1_models(case1):
    from wmr_ocp.hilare.controller import build_wmr_model
    from wmr_ocp.switched.model.discretize import set_formulation

    out = [build_wmr_model(case1, N=3, scheme=s) for s in ("midpoint", "radau2", "legendre1")]
    penalty = build_wmr_model(case1, N=4, scheme="backward_euler")
    set_formulation(penalty, "penalty")
    penalty.alpha["pp", penalty.t.last()].fix(0.5)  # a fixed variable: a parameter
    return [*out, penalty]


def test_graph_translation_equals_the_node_by_node_one(case1):
    """The graph walk gives the node-by-node translation's NLP: the same entries in the
    same order, f, g and g_fixed and their Jacobian equal at random points, and no more
    operations (both merge common subexpressions)."""
    from .node_by_node import translate as node_by_node

    names = lambda items: [q.name for q in items]  # noqa: E731
    rng = np.random.default_rng(7)
    for m in [_model(), _odd_model(), *_case1_models(case1)]:
        new, old = translate(m), node_by_node(m)
        for field in ("variables", "parameters", "constraints", "fixed_constraints"):
            assert names(getattr(new, field)) == names(getattr(old, field)), field
        assert (new.sense, new.discrete) == (old.sense, old.discrete)
        fns = []
        for tr in (new, old):
            fg = ca.vertcat(tr.f, tr.g)
            fns.append(ca.Function("F", [tr.x, tr.p], [fg, tr.g_fixed, ca.jacobian(fg, tr.x)]))
        for _ in range(5):
            x = rng.uniform(0.2, 1.8, new.x.numel())
            p = new.parameter_values() * rng.uniform(0.5, 1.5, new.p.numel())
            for a, b in zip(fns[0](x, p), fns[1](x, p), strict=True):
                a, b = np.array(a), np.array(b)
                assert np.all(np.abs(a - b) <= 1e-12 * np.maximum(1.0, np.abs(b)))
        ops = [ca.Function("f", [tr.x, tr.p], [tr.f, tr.g]).n_instructions() for tr in (new, old)]
        assert ops[0] <= ops[1]
