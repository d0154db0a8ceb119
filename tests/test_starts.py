"""Start strategies of the embedded solve, and rows without a free variable."""

from __future__ import annotations

import functools

import numpy as np
import pyomo.environ as pyo
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.controller import build_wmr_model, metrics
from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.model.points import interpolate_solution, randomize_controls
from wmr_ocp.switched.solving.continuation import solve_formulation
from wmr_ocp.switched.solving.starts import DEFAULT_START, parse_start, solve, start_plan
from wmr_ocp.switched.solving.starts.auto import COARSE_N, auto_plan, coarse_size


def _gears(N: int, T: float = 2.0) -> pyo.ConcreteModel:
    """Two gears and no continuous control: dx/dt = +1 ('up') or -1 ('down'), dv too."""
    ocp = SwitchedOCP(
        states=("x", "v"),
        modes=(Mode("up"), Mode("down")),
        vector_field=lambda m, k, t, z, u: [z["v"], 1.0 if k == "up" else -1.0],
        running_cost=lambda m, k, t, z, u: 0.0,
        path_cost=lambda m, t, z: z["x"] ** 2,
        z0=(1.0, 0.0),
        T=T,
        target=(0.0, 0.0),
        terminal_weight=10.0,
    )
    m = build_model(ocp)
    discretize(m, N)
    initialize_linear(m)
    return m


def test_parse_start_and_its_errors():
    assert str(parse_start("multistart:8")) == "multistart:8"
    assert parse_start("grid").levels == 3 and parse_start("grid:2").levels == 2
    assert parse_start("penalty", seed=4).seed == 4
    for bad, msg in [
        ("multistart", "number must be in 1..256"),
        ("multistart:0", "number must be in 1..256"),
        ("grid:x", "number must be in 1..10"),
        ("random", "unknown start strategy 'random'"),
        ("linear:3", "unknown start strategy"),
    ]:
        with pytest.raises(WmrOcpError, match=msg):
            parse_start(bad)
    with pytest.raises(WmrOcpError, match="seed must be an integer >= 0"):
        parse_start("linear", seed=-1)


def test_grid_interpolation_is_exact_for_controls_and_consistent_for_states(case1):
    coarse = build_wmr_model(case1, N=5)
    fine = build_wmr_model(case1, N=20)
    rng = np.random.default_rng(1)
    for v in coarse.component_data_objects(pyo.Var):
        lo, hi = (v.lb if v.lb is not None else -5.0), (v.ub if v.ub is not None else 5.0)
        v.set_value(float(rng.uniform(lo, hi)))
    interpolate_solution(coarse, fine)
    first = [pts[0] for _, _, pts in discretization(coarse).elements]
    for j, (_, _, pts) in enumerate(discretization(fine).elements):
        jc = j // 4  # 4 fine intervals per coarse one
        for t in pts:
            for k in fine.K:
                assert fine.alpha[k, t].value == coarse.alpha[k, first[jc]].value
            for k, c in fine.KU:
                assert fine.u[k, c, t].value == coarse.u[k, c, first[jc]].value
    # States: equal at the coarse grid points, linear in between.
    tc = list(coarse.t)
    for s in fine.S:
        for i, t in enumerate(fine.t):
            if i % 4 == 0:
                assert fine.z[s, t].value == pytest.approx(coarse.z[s, tc[i // 4]].value)
            else:
                a, b = tc[i // 4], tc[i // 4 + 1]
                w = (t - a) / (b - a)
                want = (1 - w) * coarse.z[s, a].value + w * coarse.z[s, b].value
                assert fine.z[s, t].value == pytest.approx(want)


def test_grid_continuation_solves_each_level(case1):
    m = build_wmr_model(case1, N=16)
    out = solve(
        m,
        solver_config("ipopt").backend(),
        strategy="grid:2",
        rebuild=functools.partial(build_wmr_model, case1),
    )
    assert [r.N for r in out.records] == [4, 8, 16]
    assert out.result.success and out.records[-1].chosen
    assert metrics(m)["max_defect"] < 1e-8


def test_multistart_is_reproducible_from_its_seed_and_keeps_the_best(case1):
    plan = start_plan(parse_start("multistart:5", seed=3))
    assert [k for k, _ in plan] == ["linear", "penalty", "sequence", "random+penalty", "sequence"]
    assert [s for _, s in plan][2:] == [[3, 2], [3, 3], [3, 4]]
    m1 = build_wmr_model(case1, N=6)
    randomize_controls(m1, [3, 2])
    m2 = build_wmr_model(case1, N=6)
    randomize_controls(m2, [3, 2])
    assert [v.value for v in m1.u.values()] == [v.value for v in m2.u.values()]
    randomize_controls(m2, [4, 2])
    assert [v.value for v in m1.u.values()] != [v.value for v in m2.u.values()]

    be = solver_config("ipopt").backend()
    outs = []
    for _ in range(2):
        m = build_wmr_model(case1, N=6)
        outs.append((m, solve(m, be, strategy=parse_start("multistart:5", seed=3))))
    (ma, a), (_, b) = outs
    assert [r.objective for r in a.records] == pytest.approx([r.objective for r in b.records])
    assert [r.seed for r in a.records] == [None, None, [3, 2], [3, 3], [3, 4], None]
    assert a.records[-1].kind == "restart"  # one more cold solve from the best point
    best = min(r.objective for r in a.records if r.normalized == "optimal")
    chosen = [r for r in a.records if r.chosen]
    assert len(chosen) == 1 and chosen[0].objective == best
    assert a.result.objective == pytest.approx(best)
    assert pyo.value(ma.obj) == pytest.approx(best)  # the best point is left in the model
    assert a.summary()["start_strategy"] == "multistart:5" and len(a.summary()["starts"]) == 6


def test_auto_is_the_default_and_its_plan_follows_the_grid():
    assert DEFAULT_START == "auto" and str(parse_start("auto")) == "auto"
    assert parse_start("auto").starts == 8 and str(parse_start("auto:4", seed=2)) == "auto:4"
    with pytest.raises(WmrOcpError, match="auto:K"):
        parse_start("auto:0")
    coarse = auto_plan(parse_start("auto", seed=3), COARSE_N)
    # The straight line first (auto is never worse than it), the last draw of ms:8.
    assert coarse == [("linear", None), ("sequence", [3, 6]), ("coarse", None)]
    assert auto_plan(parse_start("auto:4"), 4) == [("linear", None), ("sequence", [0, 2])]
    assert auto_plan(parse_start("auto:2"), 12) == [("linear", None), ("coarse", None)]
    # The coarse grid: N // 4 intervals, at least 3 of them.
    assert [coarse_size(n) for n in (4, 11, 12, 16)] == [None, None, 3, 4]
    assert auto_plan(parse_start("auto"), COARSE_N + 1) == [("linear", None), ("penalty", None)]
    # With the penalty formulation every start runs the continuation already.
    assert auto_plan(parse_start("auto"), 80, "penalty") == [("linear", None)]


def test_auto_matches_or_beats_multistart(case1):
    """The default reaches multistart:8's objective (or lower) with fewer solves; its
    chosen start is its best, and the best point is left in the model."""
    N = 4
    be = solver_config("ipopt").backend()
    m = build_wmr_model(case1, N=N)
    auto = solve(m, be, "auto")
    many = solve(build_wmr_model(case1, N=N), be, "multistart:8")
    assert auto.result.success and many.result.success
    assert auto.result.objective <= many.result.objective * (1 + 1e-6)
    assert pyo.value(m.obj) == pytest.approx(auto.result.objective)
    chosen = [r for r in auto.records if r.chosen]
    assert len(chosen) == 1 and chosen[0].objective == auto.result.objective
    assert sum(r.iterations for r in auto.records) < sum(r.iterations for r in many.records)
    assert {r.kind for r in auto.records} == {"linear", "sequence", "restart"}
    assert all(r.prepare_s >= 0 for r in auto.records)


def test_auto_reaches_the_switched_optimum_at_12_intervals(case1):
    """Case 1 at N = 12: the coarse start (N = 3, put on the grid) and its restart reach
    the embedded optimum below MindtPy's switched point (J = 1827.525), which the
    straight line and the random schedules miss (1845.12); without a rebuild function
    there is no coarse start."""
    be = solver_config("ipopt").backend()
    m = build_wmr_model(case1, N=12)
    rebuild = functools.partial(build_wmr_model, case1, scheme=case1.scheme)
    auto = solve(m, be, "auto", rebuild=rebuild)
    assert auto.result.success and auto.result.objective <= 1827.525
    kinds = [(r.kind, r.N) for r in auto.records]
    assert kinds[:2] == [("linear", 12), ("restart", 12)]  # the straight line always runs
    # (the draw ends more than 5 % above the straight line's optimum: no restart of it)
    assert kinds[2:] == [("sequence", 12), ("grid", 3), ("grid", 12), ("restart", 12)]
    assert auto.records[-1].chosen and auto.records[-1].objective == auto.result.objective
    assert pyo.value(m.obj) == pytest.approx(auto.result.objective)
    plain = solve(build_wmr_model(case1, N=12), be, "auto")
    assert [r.kind for r in plain.records] == ["linear", "restart", "sequence"]


@pytest.mark.parametrize("formulation", ["hard", "penalty"])
def test_parallel_multistart_gives_the_serial_records(case1, formulation):
    """The same starts, stages and multipliers whether the starts run one after the other
    on the model or in worker processes (the two paths once drifted: the parallel one
    returned its result as its only stage, and no multipliers)."""
    strategy = parse_start("multistart:3", seed=2)
    serial = build_wmr_model(case1, N=6)
    be_a = solver_config("ipopt", warm_start=True).backend()
    a = solve(serial, be_a, strategy=strategy, formulation=formulation)
    par = build_wmr_model(case1, N=6)
    be_b = solver_config("ipopt", warm_start=True).backend()
    b = solve(
        par,
        be_b,
        strategy=strategy,
        formulation=formulation,
        rebuild=functools.partial(build_wmr_model, case1),
        workers=2,
    )
    assert [r.objective for r in b.records] == pytest.approx([r.objective for r in a.records])
    assert [r.chosen for r in b.records] == [r.chosen for r in a.records]
    assert pyo.value(par.obj) == pytest.approx(pyo.value(serial.obj), rel=1e-8)
    assert len(b.stages) == len(a.stages) == (5 if formulation == "penalty" else 1)
    assert [s.status for s in b.stages] == [s.status for s in a.stages]
    assert [s.objective for s in b.stages] == pytest.approx([s.objective for s in a.stages])
    lam_a, lam_b = be_a.multipliers(serial), be_b.multipliers(par)
    assert lam_a is not None and lam_b is not None
    for x, y in zip(lam_a, lam_b, strict=True):
        assert np.allclose(x, y, rtol=1e-5, atol=1e-7)


def test_parallel_starts_need_a_rebuild(case1):
    m = build_wmr_model(case1, N=4)
    with pytest.raises(WmrOcpError, match="parallel starts need a rebuild function"):
        solve(m, solver_config("ipopt").backend(), strategy="multistart:2", workers=2)
    with pytest.raises(WmrOcpError, match="grid start strategy needs a rebuild"):
        solve(m, solver_config("ipopt").backend(), strategy="grid")


def test_fixed_modes_without_controls_solve_instead_of_failing():
    """No continuous control and alpha fixed: the mode sums hold only Params, and the
    state equations are a square system. IPOPT used to stop at Not_Enough_Degrees_Of_Freedom."""
    m = _gears(8)
    pts = list(discretization(m).colloc)
    for i, t in enumerate(pts):
        up = 1.0 if i < 4 else 0.0
        m.alpha["up", t].fix(up)
        m.alpha["down", t].fix(1.0 - up)
    res, _ = solve_formulation(m, solver_config("ipopt").backend())
    assert res.success, res.message
    # v rises for 1 s, then falls back: v(2) = 0.
    assert pyo.value(m.z["v", m.t.last()]) == pytest.approx(0.0, abs=1e-9)
    assert pyo.value(m.z["v", 1.0]) == pytest.approx(1.0, abs=1e-9)


def test_everything_fixed_is_evaluated():
    m = _gears(4)
    for t in discretization(m).colloc:
        m.alpha["up", t].fix(0.5)
        m.alpha["down", t].fix(0.5)
    for s in m.S:  # dv/dt = 0: v stays 0 and x stays 1
        for t in m.t:
            m.z[s, t].fix(1.0 if s == "x" else 0.0)
    res, _ = solve_formulation(m, solver_config("ipopt").backend())
    assert res.status == "Evaluated" and res.normalized == "optimal"
    assert res.objective == pytest.approx(pyo.value(m.obj))


def test_violated_fixed_constraint_is_reported_by_name():
    m = _gears(4)
    t = list(discretization(m).colloc)[2]
    m.alpha["up", t].fix(0.7)
    m.alpha["down", t].fix(0.7)  # the mode sum of that interval is 1.4
    res, _ = solve_formulation(m, solver_config("ipopt").backend())
    assert res.normalized == "infeasible" and not res.success
    assert f"mode_sum[{t}]" in res.message and "value 1.4" in res.message


def test_violated_pinned_constraint_is_reported_by_name():
    """Variables pinned by equal bounds (the MPC's past intervals): a row among them that
    does not hold is named, and no solve runs."""
    m = _gears(4)
    t = list(discretization(m).colloc)[1]
    for v in (m.alpha["up", t], m.alpha["down", t]):
        v.setlb(0.0)
        v.setub(0.0)
        v.set_value(0.0)
    res, _ = solve_formulation(m, solver_config("ipopt").backend())
    assert res.normalized == "infeasible"
    assert f"mode_sum[{t}]" in res.message


def test_pinned_rows_in_a_shrinking_horizon_keep_the_input_check_quiet(case1, capfd):
    """Past intervals pinned by equal bounds: their rows leave the solve, so CasADi's own
    input check (back on) does not find the NLP overconstrained."""
    from wmr_ocp.hilare.mpc import run_mpc

    sc = case1.with_(N=10, T=1.0)
    run = run_mpc(sc, solver_config("ipopt", warm_start=True), steps=8, start="linear")
    assert not any(r["fallback"] for r in run.steps)
    assert "overconstrained" not in capfd.readouterr().err
