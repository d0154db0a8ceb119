"""The stage-ordered translation (fatrop's layout) and the fatrop backend."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pyomo.environ as pyo
import pytest

from wmr_ocp import load_scenario
from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.controller import build_wmr_model
from wmr_ocp.switched.backends import solver_config, translate
from wmr_ocp.switched.backends.options import FATROP_OPTIONS
from wmr_ocp.switched.backends.stages import pyomo_stages, stage_translation
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.solving.continuation import solve_formulation

from .conftest import ROOT
from .conftest import one_third as _one_third


def _case1(scheme: str, formulation: str) -> pyo.ConcreteModel:
    from wmr_ocp.switched.model.discretize import set_formulation

    m = build_wmr_model(load_scenario(ROOT / "models" / "case1.toml"), N=4, scheme=scheme)
    set_formulation(m, formulation)
    return m


MODELS = {
    "one_third-midpoint": lambda: _one_third(5),
    "one_third-radau3": lambda: _one_third(3, "radau3"),
    "one_third-legendre1": lambda: _one_third(3, "legendre1"),
    "one_third-backward_euler": lambda: _one_third(4, "backward_euler"),
    "case1-midpoint-hard": lambda: _case1("midpoint", "hard"),
    "case1-midpoint-penalty": lambda: _case1("midpoint", "penalty"),
    "case1-radau2-hard": lambda: _case1("radau2", "hard"),
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_staged_translation_has_the_plain_values_and_derivatives(name):
    m = MODELS[name]()
    tr = translate(m)
    st = stage_translation(tr, *pyomo_stages(m, tr.variables))
    lay = st.layout
    assert st.x.numel() == tr.x.numel() + int(lay.is_copy.sum())
    assert sum(lay.nx) + sum(lay.nu) == st.x.numel()
    assert sum(lay.nx[1:]) + sum(lay.ng) == st.g.numel()
    assert lay.N == discretization(m).N

    rng = np.random.default_rng(0)
    x = rng.uniform(0.1, 0.9, tr.x.numel())
    p = tr.parameter_values()
    plain = ca.Function(
        "plain", [tr.x, tr.p], [tr.f, tr.g, ca.gradient(tr.f, tr.x), ca.jacobian(tr.g, tr.x)]
    )
    lifted = ca.Function(
        "lifted", [st.x, st.p], [st.f, st.g, ca.gradient(st.f, st.x), ca.jacobian(st.g, st.x)]
    )
    f0, g0, df0, J0 = (np.array(v) for v in plain(x, p))
    f1, g1, df1, J1 = (np.array(v) for v in lifted(lay.lift(x), p))
    rows = lay.g_from >= 0
    assert f1 == pytest.approx(f0, rel=1e-12)
    np.testing.assert_allclose(
        g1[rows].ravel(), g0[lay.g_from[rows]].ravel(), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(g1[~rows], 0.0, atol=1e-14)  # the gaps, at w_k = z(t_{k+1})
    # With w_k = z(t_{k+1}), d/dz of the plain function = d/dz + d/dw of the lifted one.
    n = tr.x.numel()
    df_back = np.zeros(n)
    np.add.at(df_back, lay.x_from, df1.ravel())
    np.testing.assert_allclose(df_back, df0.ravel(), rtol=1e-10, atol=1e-10)
    J_back = np.zeros((int(rows.sum()), n))
    np.add.at(J_back.T, lay.x_from, J1[rows].T)
    np.testing.assert_allclose(J_back, J0[lay.g_from[rows]], rtol=1e-10, atol=1e-10)
    assert np.array_equal(lay.plain(lay.lift(x)), x)

    # Fatrop keeps only the Hessian's (x_k, u_k) blocks: nothing may couple two stages.
    block = np.repeat(np.arange(lay.N + 1), np.add(lay.nx, lay.nu))
    lam = ca.SX.sym("lam", st.g.numel())
    i, j = ca.hessian(st.f + ca.dot(lam, st.g), st.x)[0].sparsity().get_triplet()
    assert np.array_equal(block[i], block[j])
    # Gap rows: +1 on x_{k+1} and -1 on w_k, nothing else.
    gap_rows = np.flatnonzero(~rows)
    assert np.all(np.abs(J1[gap_rows]).sum(axis=1) == 2.0)


def test_variable_without_time_is_refused():
    m = _one_third(3)
    m.extra = pyo.Var(initialize=0.0)
    m.extra_con = pyo.Constraint(expr=m.extra == m.z["z", m.t.last()])
    tr = translate(m)
    with pytest.raises(WmrOcpError, match=r"no time index.*extra"):
        pyomo_stages(m, tr.variables)


@pytest.mark.parametrize("name", ["fatrop", "sqp"])
def test_fatrop_and_sqp_solve_the_known_optimum(name):
    m = _one_third(20)
    res, _ = solve_formulation(m, solver_config(name, local_files=False).backend())
    assert res.normalized == "optimal", (res.status, res.message)
    h = 1.0 / 20
    assert res.objective == pytest.approx(1 / 3 - h**2 / 12, rel=1e-6)
    assert min(pyo.value(m.alpha["a", t]) for t in discretization(m).colloc) > 1 - 1e-3
    assert max(pyo.value(m.u["a", "u", t]) for t in discretization(m).colloc) < -1 + 1e-3


def test_sqp_row_shift_beats_the_whole_hessian_shift():
    """The registry's sqp convexifies row by row; CasADi's whole-Hessian shift damps every
    step (705 iterations here)."""
    its = {}
    for strategy in ("row-shift", "regularize"):
        cfg = solver_config("sqp", {"convexify_strategy": strategy}, local_files=False)
        res, _ = solve_formulation(_one_third(20), cfg.backend())
        assert res.normalized == "optimal" and res.objective == pytest.approx(1 / 3 - 1 / 4800)
        its[strategy] = res.iterations
    assert its["row-shift"] < 200 < its["regularize"]


def test_fatrop_matches_ipopt_iterates_and_duals():
    """On this problem Fatrop's algorithm is IPOPT's: same iterations, same multipliers."""
    out = {}
    for name in ("ipopt", "fatrop"):
        m = _one_third(10)
        m.dual = pyo.Suffix(direction=pyo.Suffix.IMPORT)
        res, _ = solve_formulation(m, solver_config(name, local_files=False).backend())
        assert res.normalized == "optimal"
        x = [v.value for v in m.component_data_objects(pyo.Var) if v.value is not None]
        duals = {c.name: m.dual[c] for c in m.component_data_objects(pyo.Constraint, active=True)}
        out[name] = (res.iterations, np.array(x), duals)
    assert out["fatrop"][0] == out["ipopt"][0]
    np.testing.assert_allclose(out["fatrop"][1], out["ipopt"][1], atol=1e-8)
    assert out["fatrop"][2].keys() == out["ipopt"][2].keys()
    for c, lam in out["ipopt"][2].items():
        assert out["fatrop"][2][c] == pytest.approx(lam, abs=1e-7), c


def test_every_fatrop_option_is_accepted_by_the_bundled_fatrop():
    values = {"number": 1e-6, "integer": 100, "bool": False}
    opts = {k: values[s.kind] for k, s in FATROP_OPTIONS.items()}
    opts |= {"print_level": 0, "bound_frac": 0.01, "nlp_scaling_max_gradient": 100.0}
    opts |= {"tol": 1e-8, "max_iter": 500, "lam_max": 1e3, "constr_viol_tol": 1e-8}
    cfg = solver_config("fatrop", overrides=opts, local_files=False)
    res, _ = solve_formulation(_one_third(4), cfg.backend())
    assert res.normalized == "optimal", (res.status, res.message)


def test_multipliers_of_another_form_of_the_nlp_are_dropped():
    """IPOPT's multipliers (plain NLP) do not fit Fatrop's stage-ordered NLP (copies and
    gap rows): handed over, they are dropped, and the next start is primal."""
    m = _one_third(6)
    ipopt = solver_config("ipopt", warm_start=True, local_files=False).backend()
    fatrop = solver_config("fatrop", warm_start=True, local_files=False).backend()
    assert solve_formulation(m, ipopt)[0].success
    fatrop.prepare(m)
    fatrop.set_multipliers(m, ipopt.multipliers(m))
    assert fatrop.multipliers(m) is None
    ipopt.set_multipliers(m, ipopt.multipliers(m))
    assert ipopt.multipliers(m) is not None
