"""The generic layer on a problem that is not the robot: declaration, solution object,
figure, closed loop against a plant made from the declaration's own vector field."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.loop.closed_loop import run_closed_loop
from wmr_ocp.switched.loop.plants import VectorFieldPlant
from wmr_ocp.switched.results.plots import save_figure
from wmr_ocp.switched.results.solution import Solution
from wmr_ocp.switched.solving.starts import solve


def gears() -> SwitchedOCP:
    """A cart with two gears and a brake: dx = v; dv = u (gear 1, |u| <= 1), 2u (gear 2,
    |u| <= 1, costs twice as much), -v (brake). Drive from x = 0 to x = 1 and stop."""
    return SwitchedOCP(
        states=("x", "v"),
        modes=(
            Mode("gear1", {"u": (-1.0, 1.0)}),
            Mode("gear2", {"u": (-1.0, 1.0)}),
            Mode("brake"),
        ),
        vector_field=lambda m, k, t, z, u: [
            z["v"],
            u["u"] if k == "gear1" else (2 * u["u"] if k == "gear2" else -z["v"]),
        ],
        running_cost=lambda m, k, t, z, u: (
            u["u"] ** 2 if k == "gear1" else (2 * u["u"] ** 2 if k == "gear2" else 0.0)
        ),
        z0=(0.0, 0.0),
        T=3.0,
        target=(1.0, 0.0),
        terminal_weight=100.0,
    )


def _solved(N: int = 30):
    m = build_model(gears())
    discretize(m, N)
    initialize_linear(m)
    out = solve(m, solver_config("ipopt").backend(), strategy="multistart:3")
    return m, out.result


def test_open_loop_solution_table_and_figure(tmp_path):
    m, res = _solved()
    assert res.success
    sol = Solution.from_model(m)
    df = sol.to_dataframe()
    assert list(df.columns[:3]) == ["t", "x", "v"]
    assert {"alpha_gear1", "alpha_gear2", "alpha_brake", "u_gear1", "u_gear2"} <= set(df)
    assert len(df) == 31 and np.isnan(df["alpha_brake"].iloc[-1])  # intervals: N values
    assert np.allclose(df[["alpha_gear1", "alpha_gear2", "alpha_brake"]].iloc[:-1].sum(axis=1), 1)
    assert sol.sample("x")[-1] == pytest.approx(1.0, abs=0.05)
    assert sol.metrics["max_defect"] < 1e-8 and 0 <= sol.metrics["bang_bang_fraction"] <= 1
    assert sol.objective == pytest.approx(res.objective)
    with pytest.raises(KeyError, match="no value named 'speed'"):
        sol.sample("speed")
    fig, axes = sol.plot(title="gears")
    assert len(axes) == 3
    assert save_figure(fig, tmp_path / "gears.png").stat().st_size > 0


def test_vector_field_plant_follows_the_model():
    """Under the plan's own (bang-bang) schedule, the exact integration of the vector
    field ends where the midpoint discretization does, up to its O(h^2) error."""
    m, _ = _solved(60)
    sol = Solution.from_model(m)
    plant = VectorFieldPlant(gears())
    for j in range(sol.N):
        k = int(np.argmax(sol.alpha[j]))
        mode = sol.modes[k]
        controls = {c: v[j] for (kk, c), v in sol.controls.items() if kk == mode}
        plant.apply([(mode, sol.t[j], sol.t[j + 1], controls)])
    assert plant.t == pytest.approx(3.0)
    assert np.allclose(plant.state(), [sol.states["x"][-1], sol.states["v"][-1]], atol=0.02)
    assert list(plant.frame().columns) == ["t", "x", "v", "mode"]


def test_closed_loop_of_a_users_problem(tmp_path):
    m = build_model(gears())
    discretize(m, 15)
    initialize_linear(m)
    plant = VectorFieldPlant(gears())
    run = run_closed_loop(
        m,
        solver_config("ipopt", warm_start=True).backend(),
        plant,
        start="multistart:2",
        out_dir=tmp_path,
    )
    assert len(run.steps) == 15 and not any(r["fallback"] for r in run.steps)
    assert run.translations <= 2  # hard and penalty structures, made once
    x, v = plant.state()
    assert x == pytest.approx(1.0, abs=0.05) and v == pytest.approx(0.0, abs=0.1)
    steps = pd.read_csv(tmp_path / "steps.csv")
    # The public columns first, in their order; the applied controls follow.
    assert list(steps.columns) == [
        "step", "t", "status", "normalized", "iterations", "solve_time_s", "objective",
        "fallback", "solve", "alpha_gear1", "alpha_gear2", "alpha_brake", "u_gear1", "u_gear2",
        "late", "delay_s", "lead_s",
    ]  # fmt: skip
    traj = pd.read_csv(tmp_path / "trajectory.csv")
    assert traj["t"].max() == pytest.approx(3.0) and "solve_status" in traj
