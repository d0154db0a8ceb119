"""The structured QP of a real-time step (HPIPM on the stage-ordered NLP, condensed or
not) against the unstructured one (qrqp, an active-set solver, on the same NLP), and the
backend's preparation and feedback phases."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pyomo.environ as pyo
import pytest

from wmr_ocp import load_scenario
from wmr_ocp.hilare.controller import build_wmr_model
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.backends.condensing import CondensedQp
from wmr_ocp.switched.backends.qp_forms import SparseQp
from wmr_ocp.switched.backends.qp_step import StepFunctions
from wmr_ocp.switched.model.discretize import set_formulation
from wmr_ocp.switched.solving.continuation import solve_formulation

from .conftest import ROOT
from .conftest import one_third as _one_third

# Tight QP tolerances, so that the steps can be compared to 1e-8.
RTI = {"qpsol": "hpipm", "max_iter": 1, "min_iter": 1, "max_iter_ls": 0, "qp_tol": 1e-11}


def _case1(N: int = 4):
    m = build_wmr_model(load_scenario(ROOT / "models" / "case1.toml"), N=N)
    set_formulation(m, "hard")
    return m


MODELS = {"case1-N4": _case1, "one_third-N6": lambda: _one_third(6)}


def _linearized(m):
    """IPOPT's solution of ``m``, then the measured state moved (a real-time step's
    situation): the structured backend's entry, the point's arguments and the
    linearization at the solution with IPOPT's multipliers."""
    ipopt = solver_config("ipopt", warm_start=True, local_files=False).backend()
    res, _ = solve_formulation(m, ipopt)
    assert res.success, res.message
    cfg = solver_config("sqp", RTI, warm_start=True, local_files=False)
    be = replace(cfg, capped_step=True).backend()  # a real-time step, as the loop makes
    be.prepare(m)
    be.set_multipliers(m, ipopt.multipliers(m))
    for s in m.S:  # the measurement: the initial state moved by 1 %
        m.z0[s].set_value(1.01 * pyo.value(m.z0[s]) + 0.01)
    entry = be._entry(m)
    args = be._arguments(entry.tr)
    _, g0 = be._rows_without_a_free_variable(entry, args)
    return be, entry, {**args, "g0": g0}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_structured_qp_step_equals_the_unstructured_one(name):
    """HPIPM on the condensed stages (the default form). On the stages as they are
    (``hpipm_condense = false``) HPIPM stalls short of 1e-10 on case 1's QP here."""
    m = MODELS[name]()
    be, entry, point = _linearized(m)
    tr, fun = entry.tr, entry.solver
    lam = be._multipliers_of(entry)
    assert np.any(lam[1] != 0)  # the Hessian of the Lagrangian, not of f alone
    nlp = be._nlp(tr)
    opts = fun.options
    steps = {}
    for key, o, layout in (
        ("hpipm", opts, tr.layout),
        ("qrqp", replace(opts, qpsol="qrqp"), None),
    ):
        sf = StepFunctions(nlp, o, layout)
        assert isinstance(sf.qp, CondensedQp if key == "hpipm" else SparseQp)
        lin = sf.linearize(point["x0"], point["p"], *lam)
        steps[key] = sf.step(lin, point)
        assert steps[key].qp_success, steps[key].qp_status
    a, b = steps["hpipm"], steps["qrqp"]
    assert np.max(np.abs(a.x - point["x0"])) > 1e-4  # a step, not a standstill
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-8)
    assert a.f == pytest.approx(b.f, rel=1e-8)
    # The multipliers are not unique where the mode weights sit on a vertex of their
    # simplex (four bounds and the row sum(alpha) = 1 active on four variables), so what
    # is compared is what they do: J' lam_g + lam_x, the QP's stationarity.
    J = ca.Function("J", [tr.x, tr.p], [ca.jacobian(tr.g, tr.x)])(point["x0"], point["p"])
    J = np.array(J)
    act = {k: J.T @ s.lam_g + s.lam_x for k, s in steps.items()}
    scale = max(1.0, float(np.abs(act["qrqp"]).max()))
    np.testing.assert_allclose(act["hpipm"], act["qrqp"], rtol=0, atol=1e-8 * scale)


def test_feedback_from_the_preparation_equals_the_step_made_at_once():
    """The preparation phase made before the measurement, and the feedback after it,
    give the step a solve makes when it linearizes itself."""
    out = {}
    for prepared in (True, False):
        m = _case1()
        be, _, _ = _linearized(m)
        for s in m.S:  # back before the measurement, prepare, then measure
            m.z0[s].set_value((pyo.value(m.z0[s]) - 0.01) / 1.01)
        if prepared:
            assert be.prepare_step(m) >= 0
        for s in m.S:
            m.z0[s].set_value(1.01 * pyo.value(m.z0[s]) + 0.01)
        res = be.feedback(m)
        assert res.normalized == "acceptable", res.message
        assert res.metrics["prepared"] is prepared
        out[prepared] = np.array([v.value for v in be._entry(m).tr.variables])
    np.testing.assert_allclose(out[True], out[False], rtol=0, atol=1e-10)


def test_a_further_iteration_backtracks_where_the_first_is_a_full_step(monkeypatch):
    """``solve`` (a real-time step's first iteration) takes the options' full step,
    ``iterate`` (its further ones) backtracks on the merit function: 3 trials."""
    asked = []
    plain = StepFunctions.step

    def step(self, lin, point, max_iter_ls=None):
        asked.append(max_iter_ls)
        return plain(self, lin, point, max_iter_ls)

    monkeypatch.setattr(StepFunctions, "step", step)
    m = _case1()
    be, _, _ = _linearized(m)
    first = be.solve(m)
    more = be.iterate(m)
    assert asked == [None, 3]
    assert first.metrics["step_length"] == 1.0 and 0 < more.metrics["step_length"] <= 1.0
    assert np.isfinite(more.objective)


@pytest.mark.parametrize("convexify", ["regularize", "project-reduced"])
def test_sqp_with_hpipm_converges_to_the_known_optimum(convexify):
    """Not only one step: sqp with qpsol = hpipm iterates to sqpmethod's convergence test
    (both convexifications), to the optimum 1/3 - h^2/12 of the test problem."""
    opts = {"qpsol": "hpipm", "convexify_strategy": convexify, "convexify_margin": 1e-4}
    res, _ = solve_formulation(_one_third(20), solver_config("sqp", opts).backend())
    assert res.normalized == "optimal", (res.status, res.message)
    assert res.metrics["violation_after"] < 1e-6
    assert res.objective == pytest.approx(1 / 3 - 1 / 4800, rel=1e-4)
