"""Switching-time optimization and the cost of a fixed schedule, with IPOPT."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.files.problemfile import load_problem
from wmr_ocp.switched.results.solution import Solution
from wmr_ocp.switched.solving.cia import CIAConstraints, cia_bnb
from wmr_ocp.switched.solving.rounding import sum_up_rounding
from wmr_ocp.switched.solving.switching import (
    build_sto_model,
    optimize_switching_times,
    simulate_schedule,
    stages_from_schedule,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
MINTOC_TWO_SWITCHES = 1.38276  # mintOC, Lotka-Volterra fishing, 2 switches


@pytest.fixture(scope="module")
def ipopt():
    return solver_config("ipopt", local_files=False).backend()


def cart(time_dependent: bool = True, declare=None, field=None) -> SwitchedOCP:
    """The tutorial's cart (two gears and a brake), with a push that varies in time."""

    def default_field(m, k, t, z, u):
        gain = {"gear1": 1.0, "gear2": 2.0}
        push = 0.2 * pyo.sin(2.0 * t) if time_dependent else 0.0
        dv = gain[k] * u["u"] if k in gain else -z["v"]
        return [z["v"], dv + push]

    def cost(m, k, t, z, u):
        return {"gear1": 1.0, "gear2": 2.0}.get(k, 0.0) * (u["u"] ** 2 if k != "brake" else 0)

    return SwitchedOCP(
        states=("x", "v"),
        modes=(Mode("gear1", {"u": (-1, 1)}), Mode("gear2", {"u": (-1, 1)}), Mode("brake")),
        vector_field=field or default_field,
        running_cost=cost,
        path_cost=(lambda m, t, z: 0.01 * t * z["v"] ** 2) if time_dependent else None,
        z0=(0.0, 0.0),
        T=3.0,
        target=(1.0, 0.0),
        terminal_weight=100.0,
        declare=declare,
    )


def relaxed_model(ocp, N, ipopt):
    m = build_model(ocp)
    discretize(m, N)
    initialize_linear(m)
    res = ipopt.solve(m)
    assert res.success
    return m, Solution.from_model(m)


# ------------------------------------------------------------------------------------


def test_stages_from_schedule():
    t = np.linspace(0.0, 1.0, 6)
    seq, dur, cnt = stages_from_schedule(np.array([1, 1, 0, 0, 1]), t, ["a", "b"])
    assert seq == ["b", "a", "b"]
    assert np.allclose(dur, [0.4, 0.4, 0.2]) and list(cnt) == [2, 2, 1]
    assert stages_from_schedule(np.eye(2)[[0, 0, 0, 0, 0]], t)[0] == [0]


def test_time_dependent_declaration_matches_the_fixed_schedule(ipopt):
    """On the schedule's own grid, the stage model with the durations fixed is the
    discretized model with the weights fixed: the same cost, whatever t does."""
    ocp = cart(time_dependent=True)
    m, sol = relaxed_model(ocp, 24, ipopt)
    w = sum_up_rounding(sol.alpha, np.diff(sol.t))
    free = simulate_schedule(m, w, ipopt)
    fixed = simulate_schedule(m, w, ipopt, controls=sol.controls)
    assert free.success and fixed.success and fixed.controls_fixed
    assert free.objective <= fixed.objective + 1e-8  # optimized controls do no worse
    seq, dur, cnt = stages_from_schedule(w, sol.t, list(m.K))
    sto = optimize_switching_times(ocp, seq, dur, intervals=cnt, solver=ipopt, start=free.solution)
    assert sto.initial_result.success and sto.success
    assert sto.initial_objective == pytest.approx(free.objective, rel=1e-7)
    assert sto.objective <= sto.initial_objective + 1e-9
    assert sto.durations.sum() == pytest.approx(ocp.T)
    assert np.all(sto.durations >= -1e-9)
    assert np.allclose(sto.switch_times, np.cumsum(sto.durations)[:-1])
    assert sto.t[0] == 0.0 and sto.t[-1] == pytest.approx(ocp.T)
    assert len(sto.states["x"]) == len(sto.t) == len(sto.stage_of_interval) + 1


def test_simulate_schedule_leaves_the_model_as_it_was(ipopt):
    m, sol = relaxed_model(cart(), 12, ipopt)
    before = {v.name: (v.value, v.fixed) for v in m.component_data_objects(pyo.Var)}
    w = sum_up_rounding(sol.alpha, np.diff(sol.t))
    out = simulate_schedule(m, w, ipopt, controls=sol.controls)
    after = {v.name: (v.value, v.fixed) for v in m.component_data_objects(pyo.Var)}
    assert before == after
    assert out.switches == int(np.count_nonzero(np.diff(np.argmax(w, axis=1))))
    assert np.array_equal(out.solution.alpha, w)
    with pytest.raises(WmrOcpError, match="intervals"):
        simulate_schedule(m, w[:-1], ipopt)


def test_components_over_the_time_set_get_point_labels(ipopt):
    """A declaration that builds Expressions over m.t (as the robot's does) and indexes
    them by t works; one that computes with t there is refused."""

    def declare(m):
        m.drag = pyo.Expression(m.t, rule=lambda m, t: 0.1 * m.zc["v", t] ** 2)

    def field(m, k, t, z, u):
        gain = {"gear1": 1.0, "gear2": 2.0}
        dv = gain[k] * u["u"] if k in gain else -z["v"]
        return [z["v"], dv - m.drag[t]]

    ocp = cart(time_dependent=False, declare=declare, field=field)
    m, sol = relaxed_model(ocp, 16, ipopt)
    w = sum_up_rounding(sol.alpha, np.diff(sol.t))
    free = simulate_schedule(m, w, ipopt)
    seq, dur, cnt = stages_from_schedule(w, sol.t, list(m.K))
    sto = optimize_switching_times(ocp, seq, dur, intervals=cnt, solver=ipopt, start=free.solution)
    assert sto.initial_objective == pytest.approx(free.objective, rel=1e-7)
    assert sto.success and sto.objective <= sto.initial_objective + 1e-9

    def declare_with_time(m):
        m.wind = pyo.Expression(m.t, rule=lambda m, t: 0.1 * t)

    with pytest.raises(WmrOcpError, match="computes with the time t"):
        build_sto_model(cart(False, declare=declare_with_time), ["gear1"], [3.0])

    def field_both(m, k, t, z, u):  # indexes by t and takes sin(t)
        return [z["v"], -m.drag[t] + pyo.sin(t)]

    with pytest.raises(WmrOcpError, match="cannot also compute with t"):
        build_sto_model(cart(False, declare=declare, field=field_both), ["brake"], [3.0])


def test_bad_sequences_and_durations_are_errors():
    ocp = cart()
    with pytest.raises(WmrOcpError, match="sum to"):
        build_sto_model(ocp, ["gear1", "brake"], [1.0, 1.0])
    with pytest.raises(WmrOcpError, match="unknown mode"):
        build_sto_model(ocp, ["gear3"], [3.0])
    with pytest.raises(WmrOcpError, match="empty"):
        build_sto_model(ocp, [], [])
    with pytest.raises(WmrOcpError, match="intervals"):
        build_sto_model(ocp, ["gear1"], [3.0], intervals=0)
    with pytest.raises(WmrOcpError, match="one per stage"):
        build_sto_model(ocp, ["gear1", "brake"], [3.0])
    m = build_sto_model(ocp, [0, 2], [1.0, 2.0], intervals=[3, 5])
    assert m.sequence == ("gear1", "brake") and len(m.t) == 9
    # at most n_s times twice the longest start step (0.4), and at most T
    assert pyo.value(m.d[0].ub) == pytest.approx(3 * 0.8)
    assert pyo.value(m.d[1].ub) == pytest.approx(3.0)


# ------------------------------------------------------------------------------------
# The Lotka-Volterra fishing problem against mintOC's two-switch solution


@pytest.fixture(scope="module")
def fishing(ipopt):
    pf = load_problem(EXAMPLES / "lotka_volterra_fishing.py")
    m = pf.build(N=100)
    assert ipopt.solve(m).success
    return pf, m, Solution.from_model(m)


def test_fishing_two_switches_reach_mintoc(fishing, ipopt):
    pf, m, sol = fishing
    h = np.diff(sol.t)
    r = cia_bnb(sol.alpha, h, CIAConstraints(max_switches=2))
    assert r.status == "optimal" and r.switches == 2
    sim = simulate_schedule(m, r.w, ipopt)
    seq, dur, cnt = stages_from_schedule(r.w, sol.t, list(m.K))
    assert seq == ["idle", "fish", "idle"]
    n = np.maximum(cnt, 34)
    sto = optimize_switching_times(
        pf.declaration(), seq, dur, intervals=n, solver=ipopt, start=sim.solution
    )
    assert sto.success
    assert sto.objective < sim.objective - 0.05  # the grid's 2-switch schedule is poor
    assert sto.objective == pytest.approx(MINTOC_TWO_SWITCHES, rel=5e-3)
    assert sto.switch_times == pytest.approx([2.61, 4.34], abs=0.05)


def test_a_stage_shrinks_to_zero(fishing, ipopt):
    pf, _, _ = fishing
    # fishing first is wrong for this problem: the first stage should vanish
    sto = optimize_switching_times(
        pf.declaration(),
        ["fish", "idle", "fish", "idle"],
        [0.5, 2.0, 2.0, 7.5],
        intervals=[30, 30, 30, 30],
        solver=ipopt,
    )
    assert sto.success
    assert sto.durations[0] < 1e-4
    seq, dur = sto.active_stages()
    assert seq == ["idle", "fish", "idle"] and sto.switches == 2
    assert dur.sum() == pytest.approx(12.0)
    assert sto.objective == pytest.approx(MINTOC_TWO_SWITCHES, rel=5e-3)
