"""The embedded problem: structure per scheme, solves on the real solvers, bad input."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pyomo.environ as pyo
import pytest

from wmr_ocp.errors import ConfigError, WmrOcpError
from wmr_ocp.hilare.cli import main
from wmr_ocp.hilare.config import MODES
from wmr_ocp.hilare.controller import build_wmr_model, hilare_ocp, metrics
from wmr_ocp.switched import build_model, discretize, initialize_linear
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.solving.continuation import solve_formulation

from .conftest import MODELS, one_third

N_SMALL = 8


def _active(c):
    return sum(1 for d in c.values() if d.active)


@pytest.mark.parametrize(
    ("scheme", "ncp"),
    [
        ("midpoint", 1),
        ("legendre1", 1),
        ("radau1", 1),
        ("radau2", 2),
        ("radau3", 3),
        ("backward_euler", 1),
    ],
)
def test_structure_per_scheme(case1, scheme, ncp):
    m = build_wmr_model(case1, N=N_SMALL, scheme=scheme)
    assert _active(m.ode) == 8 * N_SMALL * ncp  # one set of state equations per point
    # One mode sum per interval: alpha is constant on it (more would be redundant rows).
    assert _active(m.mode_sum) == N_SMALL
    disc = discretization(m)
    assert disc.N == N_SMALL and disc.scheme == scheme and disc.switchable == (scheme == "midpoint")
    assert len(disc.elements) == N_SMALL and all(len(p) == ncp for _, _, p in disc.elements)
    n_controls = len(list(m.KU))  # pp: 2, pb: 1, bp: 1
    assert n_controls == 4
    if ncp > 1:  # piecewise-constant controls and weights: equalities inside intervals
        assert _active(m.u_interpolation_constraints) == (ncp - 1) * N_SMALL * n_controls
        assert _active(m.alpha_interpolation_constraints) == (ncp - 1) * N_SMALL * 4
    # collocation (continuity) equations of the transformation itself
    if scheme == "midpoint":  # (32) directly: no derivative variables, no continuity rows
        assert _active(m.dz_disc_eq) == 0
    elif scheme == "backward_euler":
        assert _active(m.dz_disc_eq) == 8 * N_SMALL
    else:
        assert _active(m.dz_disc_eq) == 8 * N_SMALL * ncp
    assert m.obj.active and not m.obj_penalty.active
    weights = sum(w for _, w in discretization(m).quadrature)
    assert weights == pytest.approx(case1.T)


def test_model_is_an_editable_pyomo_dae_model(case1):
    import pyomo.dae as dae

    m = build_model(hilare_ocp(case1))
    assert isinstance(m.t, dae.ContinuousSet) and isinstance(m.dz, dae.DerivativeVar)
    assert set(m.K) == set(MODES) and m.alpha[MODES[0], 0].bounds == (0.0, 1.0)
    m.y_floor = pyo.Constraint(m.t, rule=lambda m, t: m.z["x", t] >= -0.01)  # a user edit
    discretize(m, 6)
    assert len(m.y_floor) == len(m.t)  # expanded to every discretization point


@pytest.fixture(scope="module")
def ipopt():
    return solver_config("ipopt")


def test_case1_converges_and_user_constraint_holds(case1, ipopt):
    m = build_model(hilare_ocp(case1))
    m.x_floor = pyo.Constraint(m.t, rule=lambda m, t: m.z["x", t] >= -0.01)
    discretize(m, 10)
    initialize_linear(m)
    res, _ = solve_formulation(m, ipopt.backend())
    assert res.success, res.status
    assert min(pyo.value(m.z["x", t]) for t in m.t) >= -0.01 - 1e-7
    free = build_wmr_model(case1, N=10)
    res_free, _ = solve_formulation(free, ipopt.backend())
    assert res_free.success and min(pyo.value(free.z["x", t]) for t in free.t) < -0.02


def test_penalty_continuation_defect_falls_and_matches_hard(case1):
    m = build_wmr_model(case1, N=10)
    backend = solver_config("ipopt").backend()
    defects = []
    last, stages = solve_formulation(
        m,
        backend,
        "penalty",
        case1.c4,
        on_stage=lambda k, c4, r: defects.append(metrics(m)["max_defect"]),
    )
    assert all(s.success for s in stages) and len(stages) == 5
    assert all(b < a for a, b in itertools.pairwise(defects))
    assert backend.translations == 1  # c4 is a Param: five stages, one translation
    J_pen, zT_pen = last.objective, [pyo.value(m.z[s, m.t.last()]) for s in m.S]
    hard, _ = solve_formulation(m, backend, "hard")  # from the penalty solution
    assert hard.success
    # Stated tolerance: the last stage (c4 = 1e4) is within 2% of the hard optimum and its
    # final state within 0.05.
    assert abs(J_pen - hard.objective) <= 0.02 * hard.objective
    zT = [pyo.value(m.z[s, m.t.last()]) for s in m.S]
    assert np.max(np.abs(np.subtract(zT, zT_pen))) < 0.05


def test_resolve_after_param_change_reuses_the_translation(case1, ipopt):
    m = build_wmr_model(case1, N=6)
    backend = ipopt.backend()
    backend.solve(m)
    m.z0["vx"].set_value(0.5)
    res = backend.solve(m)
    assert res.success and backend.translations == 1 and res.translate_s == 0.0
    assert pyo.value(m.z["vx", 0]) == pytest.approx(0.5)


def test_pounce_solves_the_same_model(case1):
    m = build_wmr_model(case1, N=6)
    r_po, _ = solve_formulation(m, solver_config("pounce").backend())
    assert r_po.success, r_po.status
    assert r_po.iterations is not None and r_po.iterations > 0  # read from POUNCE's log
    assert metrics(m)["max_defect"] < 1e-6
    # Known gap, not hidden: at small N, IPOPT started from POUNCE's "optimal" point still
    # improves it a lot (N = 6: 16555 -> 4908); at N = 80 the two agree to 1e-4 (see
    # benchmarks/bench_esocp.py). So only feasibility and no-worse are checked here.
    r_ip, _ = solve_formulation(m, solver_config("ipopt", warm_start=True).backend())
    assert r_ip.success and r_ip.objective <= r_po.objective * (1 + 1e-9)


def test_second_switched_system_with_known_optimum(ipopt):
    """dz/dt = u (mode a, |u| <= 1) or -z (mode b); minimise the integral of z^2 from z0 = 1.
    Driving down at full speed beats the decay (1 - t >= e^-t fails only ... never on [0,1]
    for the cost): the optimum is mode a with u = -1, cost 1/3."""
    m = one_third(20)
    res, _ = solve_formulation(m, ipopt.backend())
    assert res.success
    h = 1.0 / 20
    assert res.objective == pytest.approx(1 / 3 - h**2 / 12, rel=1e-6)  # midpoint quadrature
    assert min(pyo.value(m.alpha["a", t]) for t in discretization(m).colloc) > 1 - 1e-3
    assert max(pyo.value(m.u["a", "u", t]) for t in discretization(m).colloc) < -1 + 1e-3


def test_bad_input_is_clear(case1):
    with pytest.raises(
        ConfigError,
        match=r"unknown solver 'snopt'.*allowed: ipopt, bonmin, bonmin_oa, scip, mindtpy, pounce",
    ):
        solver_config("snopt")
    with pytest.raises(ConfigError, match="unknown option of solver 'ipopt'"):
        solver_config("ipopt", overrides={"max_iterations": 5})
    with pytest.raises(ConfigError, match=r"must be an integer in \[0, 2147483647\], got .five."):
        solver_config("ipopt", overrides={"max_iter": "five"})
    with pytest.raises(WmrOcpError, match="unknown discretization scheme 'rk4'"):
        build_wmr_model(case1, N=4, scheme="rk4")
    with pytest.raises(WmrOcpError, match="N must be an integer >= 1"):
        build_wmr_model(case1, N=0)


def test_failed_solve_is_reported_not_raised(case1):
    m = build_wmr_model(case1, N=6)
    res, _ = solve_formulation(m, solver_config("ipopt", overrides={"max_iter": 1}).backend())
    assert res.status == "Maximum_Iterations_Exceeded" and res.normalized == "iteration_limit"
    assert not res.success and res.iterations == 1


def test_cli_solve_writes_its_files(tmp_path):
    out = tmp_path / "e"
    code = main(["solve", str(MODELS / "case1.toml"), "--N", "8", "--out", str(out)])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    for key in (
        "status",
        "objective",
        "wall_time_s",
        "iterations",
        "terminal_error",
        "max_defect",
        "bang_bang_fraction",
    ):
        assert key in s
    import pandas as pd

    df = pd.read_csv(out / "solution.csv")
    assert {"t", "x", "u1_eff", "u2_eff", "alpha_pp", "alpha_bb"} <= set(df.columns)
    assert len(df) == 9 and (out / "plan.png").exists()
    code = main(["solve", str(MODELS / "case1.toml"), "--solver", "nope", "--out", str(out)])
    assert code == 2


def test_bonmin_handles_binaries_and_duals_are_loaded():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(0, 4), initialize=0.5)
    m.b = pyo.Var(domain=pyo.Binary, initialize=0)
    m.c = pyo.Constraint(expr=m.x >= 1.5 * m.b + 0.5)
    m.o = pyo.Objective(expr=(m.x - 2.2) ** 2 - 2.0 * m.b)
    res = solver_config("bonmin").backend().solve(m)
    assert res.success, res.status
    assert pyo.value(m.b) == 1 and pyo.value(m.x) == pytest.approx(2.2, abs=1e-6)
    assert res.objective == pytest.approx(-2.0, abs=1e-8)
    # Duals of an NLP come back into an IMPORT Suffix, with Pyomo's sign convention.
    n = pyo.ConcreteModel()
    n.x = pyo.Var(initialize=0.0)
    n.c = pyo.Constraint(expr=n.x >= 1.0)
    n.o = pyo.Objective(expr=n.x**2)
    n.dual = pyo.Suffix(direction=pyo.Suffix.IMPORT)
    assert solver_config("ipopt").backend().solve(n).success
    assert pyo.value(n.x) == pytest.approx(1.0) and n.dual[n.c] == pytest.approx(2.0, rel=1e-6)
