"""The closed loop on a short horizon: one translation, warm starts, fallback, logs."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pandas as pd
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.config import MODES
from wmr_ocp.hilare.mpc import ExactPlant, run_mpc
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.loop import BUDGET_OPTIONS

from .conftest import MODELS

STEPS = 6


def _short(case1):
    return case1.with_(N=12, T=1.2)


def test_loop_translates_once_and_logs_each_step(case1, tmp_path, monkeypatch):
    sc = _short(case1)
    seen = []
    applied = []  # the pieces the loop gave the plant
    apply = ExactPlant.apply
    monkeypatch.setattr(
        ExactPlant,
        "apply",
        lambda self, pieces: (applied.append(list(pieces)), apply(self, pieces)),
    )
    run = run_mpc(
        sc,
        solver_config("ipopt", warm_start=True),
        out_dir=tmp_path,
        steps=STEPS,
        on_step=lambda row: seen.append(len(pd.read_csv(tmp_path / "steps.csv"))),
        start="multistart:8",
    )
    # The model is never rebuilt: the first step's multistart makes the hard and the
    # penalty structure once each (its penalty starts), the later steps reuse the first.
    assert run.translations == 2
    assert run.start_strategy == "multistart:8" and len(run.starts) == 9  # + the restart
    assert run.starts[-1].kind == "restart"
    assert sum(r.chosen for r in run.starts) == 1 and run.initial_plan_s > 0
    chosen = next(r for r in run.starts if r.chosen)
    assert chosen.objective == min(r.objective for r in run.starts if r.normalized == "optimal")
    assert seen == list(range(1, STEPS + 1))  # steps.csv grows as each step finishes
    assert not any(r["fallback"] for r in run.steps)
    its = [r["iterations"] for r in run.steps]
    assert np.mean(its[1:]) < its[0]  # warm starts: later steps need fewer iterations
    res = run.plant.result()
    assert abs(res.t[-1] - STEPS * sc.h) < 1e-12
    # The duty cycle: in step j each mode runs for alpha_k h (weights below 1e-6 are
    # dropped and the rest renormalized), the pieces tile [t_j, t_j + h] ...
    assert len(applied) == STEPS
    for row, pieces in zip(run.steps, applied, strict=True):
        t0 = row["t"]
        assert pieces[0][1] == pytest.approx(t0, abs=1e-12)
        assert pieces[-1][2] == pytest.approx(t0 + sc.h, abs=1e-12)
        assert all(a[2] == b[1] for a, b in itertools.pairwise(pieces))
        kept = {k: row[f"alpha_{k}"] for k in MODES if row[f"alpha_{k}"] >= 1e-6}
        total = sum(kept.values())
        for k in MODES:
            spent = sum(b - a for mode, a, b, _ in pieces if mode == k)
            assert spent == pytest.approx(kept.get(k, 0.0) / total * sc.h, abs=1e-12)
        # ... and the plant ran each piece in its mode (samples strictly inside a piece).
        for mode, a, b, _ in pieces:
            inside = (res.t > a + 1e-9) & (res.t < b - 1e-9)
            assert set(res.mode[inside]) <= {mode}


def test_failed_steps_fall_back_and_are_flagged(case1, tmp_path):
    sc = _short(case1)
    run = run_mpc(
        sc,
        solver_config("ipopt", warm_start=True),
        out_dir=tmp_path,
        steps=STEPS,
        step_options=lambda j: {"max_iter": 1} if j in (2, 3) else {},
        start="linear",
    )
    flags = [r["fallback"] for r in run.steps]
    assert flags == [False, False, True, True, False, False]
    assert [r["normalized"] for r in run.steps][2:4] == ["iteration_limit"] * 2
    df = pd.read_csv(tmp_path / "steps.csv")
    assert list(df["fallback"]) == flags and len(df) == STEPS
    assert np.all(np.isfinite(run.plant.result().z))


def test_receding_window_and_sum_up_rounding(case1):
    sc = _short(case1)
    run = run_mpc(
        sc,
        solver_config("ipopt", warm_start=True),
        steps=4,
        window=5,
        realization="sur",
        start="linear",
    )
    assert run.translations == 1 and not any(r["fallback"] for r in run.steps)
    for r in run.steps:  # one mode per step under sum-up rounding
        assert sorted(r[f"alpha_{k}"] for k in ("pp", "pb", "bp", "bb")) == [0, 0, 0, 1]
    res = run.plant.result()
    for r in run.steps:
        inside = (res.t > r["t"] + 1e-9) & (res.t < r["t"] + sc.h - 1e-9)
        assert len(set(res.mode[inside])) == 1


def test_bad_mpc_options(case1):
    import pytest

    from wmr_ocp.errors import WmrOcpError

    with pytest.raises(WmrOcpError, match="window must be an integer >= 1"):
        run_mpc(case1, solver_config("ipopt"), window=0)
    with pytest.raises(WmrOcpError, match="realization must be"):
        run_mpc(case1, solver_config("ipopt"), realization="pwm")
    with pytest.raises(WmrOcpError, match="grid start strategy is for open-loop"):
        run_mpc(case1, solver_config("ipopt"), start="grid")


def test_penalty_formulation_runs_in_the_loop(case1):
    """The first step runs the continuation (26)-(27); later steps solve at the last c4."""
    sc = _short(case1).with_(formulation="penalty")
    run = run_mpc(sc, solver_config("ipopt", warm_start=True), steps=3, start="multistart:3")
    assert run.translations == 1  # penalty formulation: no hard structure in any start
    assert [r.kind for r in run.starts] == ["linear", "random", "sequence", "restart"]
    assert not any(r["fallback"] for r in run.steps)
    assert all(r["normalized"] == "optimal" for r in run.steps)


def test_real_time_iteration_takes_one_qp_per_step_and_is_rescued(case1, tmp_path):
    """The real-time mode: after the first, converged step, exactly one SQP iteration (one
    QP) per step. A step whose QP fails (here: OSQP allowed one iteration) is rescued by
    a converged solve from the same point; the next steps are real-time again."""
    sc = _short(case1)
    run = run_mpc(
        sc,
        solver_config("ipopt", warm_start=True),
        steps=STEPS,
        start="linear",
        policy="rti",
        step_options=lambda j: {"qp_max_iter": 1} if j == 3 else {},
        out_dir=tmp_path,
    )
    assert run.policy == "rti"
    rows = run.steps
    assert rows[0]["normalized"] == "optimal" and rows[0]["iterations"] > 1
    assert rows[0]["solve"] == "converged"
    for r in rows[1:]:
        assert not r["fallback"]
        if r["step"] == 3:
            assert r["solve"] == "rescued" and r["normalized"] == "optimal"
            assert r["iterations"] > 1
        else:
            assert r["solve"] == "real_time" and r["iterations"] == 1
            assert r["normalized"] == "acceptable"
    assert list(pd.read_csv(tmp_path / "steps.csv")["solve"]) == [r["solve"] for r in rows]
    assert np.all(np.isfinite(run.plant.result().z))


def test_real_time_step_that_leaves_the_rows_violated_is_rescued(case1):
    """A QP step that took the violation down but left it above ``step_violation`` is
    rescued too (here a limit no step meets, at step 2)."""
    run = run_mpc(
        _short(case1),
        solver_config("ipopt", warm_start=True),
        steps=4,
        start="linear",
        policy="rti",
        step_options=lambda j: {"step_violation": 1e-300} if j == 2 else {},
    )
    assert [r["solve"] for r in run.steps] == ["converged", "real_time", "rescued", "real_time"]
    assert not any(r["fallback"] for r in run.steps)
    with pytest.raises(WmrOcpError, match="the policy must be one of converged, budget, rti"):
        run_mpc(_short(case1), solver_config("ipopt"), policy="fast")


def test_budget_mode_caps_the_iterations_of_every_step(case1):
    """The budget mode: after the converged first step, at most BUDGET_OPTIONS["max_iter"]
    warm IPOPT iterations per step; a step that ends at the cap is used when it brought
    the constraint violation down (status iteration limit, judged acceptable)."""
    run = run_mpc(
        _short(case1),
        solver_config("ipopt", warm_start=True),
        steps=STEPS,
        start="linear",
        policy="budget",
        step_options=lambda j: {"max_iter": 2} if j == 2 else {},
    )
    rows = run.steps
    assert rows[0]["solve"] == "converged" and rows[0]["iterations"] > BUDGET_OPTIONS["max_iter"]
    for r in rows[1:]:
        assert r["iterations"] <= BUDGET_OPTIONS["max_iter"] and not r["fallback"]
    assert rows[2]["iterations"] == 2 and rows[2]["status"] == "Maximum_Iterations_Exceeded"
    assert rows[2]["normalized"] == "acceptable" and rows[2]["solve"] == "real_time"
    with pytest.raises(WmrOcpError, match="the budget mode needs ipopt or sqp"):
        run_mpc(_short(case1), solver_config("pounce"), policy="budget")


def test_cli_run_is_real_time_by_default(tmp_path):
    """``wmr-ocp run`` with IPOPT uses the real-time iteration under the measured,
    compensated delay unless told otherwise; the converged mode has no delay."""
    from wmr_ocp.hilare.cli import main

    out = tmp_path / "run"
    argv = ["run", str(MODELS / "case1.toml"), "--steps", "3", "--start", "linear"]
    assert main([*argv, "--out", str(out), "--quiet", "--no-plot"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mode"] == "rti" and s["delay"] == "measured" and s["failed_steps"] == 0
    steps = pd.read_csv(out / "steps.csv")
    assert steps["lead_s"].iloc[0] == 0.0 and (steps["lead_s"].iloc[1:] > 0).all()
    assert main([*argv, "--out", str(out), "--quiet", "--no-plot", "--mode", "converged"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mode"] == "converged" and s["delay"] == "none"
    assert main([*argv, "--out", str(out), "--quiet", "--no-plot", "--delay", "none"]) == 0
    assert json.loads((out / "summary.json").read_text())["delay"] == "none"


def test_rti_replans_an_event_in_real_time():
    """After an environment event (case 3's patch detected, here at step 2) the rti
    policy's step is one real-time iteration on the changed model, not a converged solve."""
    from wmr_ocp import load_scenario
    from wmr_ocp.hilare.controller import build_wmr_model, detection_slot
    from wmr_ocp.switched.loop import REPLAN_ITERATIONS, run_closed_loop

    sc = load_scenario(MODELS / "case3.toml").with_(N=12, T=1.2)
    d = sc.controller.detections[0]

    def detect(j, plant, m):
        if j != 2:
            return []
        m.patch_active[detection_slot(d)].set_value(1.0)
        return [(plant.t, "detected", d.patch)]

    run = run_closed_loop(
        build_wmr_model(sc),
        solver_config("ipopt", warm_start=True),
        ExactPlant(sc),
        policy="rti",
        steps=5,
        start="linear",
        before_step=detect,
        formulation=sc.formulation,
        penalty_weights=sc.c4,
    )
    rows = run.steps
    assert [r["solve"] for r in rows] == [
        "converged", "real_time", "replanned", "real_time", "real_time"
    ]  # fmt: skip
    assert all(r["iterations"] == 1 and r["normalized"] == "acceptable" for r in rows[1:])
    assert run.summary()["replanned_steps"] == 1 and REPLAN_ITERATIONS >= 0
