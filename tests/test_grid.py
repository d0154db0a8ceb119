"""The time grid is the toolkit's own: ``t_j = j T / N`` exactly, for every N and T.

Pyomo DAE rounds the points it adds to a ``ContinuousSet`` to 6 decimals; before this
was fixed, 181 of N = 1..200 failed in closed loop on T = 8 (the plant at 0.533334, the
loop at 0.533333), and tiny horizons solved on a collapsed grid. These tests check the
grid itself (no solver), and the closed loop on a sample of grid sizes, primes included,
for the robot (two steps each) and for a problem file (whole runs).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from wmr_ocp import load_scenario
from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.mpc import run_mpc
from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.loop.closed_loop import run_closed_loop
from wmr_ocp.switched.loop.plants import VectorFieldPlant
from wmr_ocp.switched.model.discretize import SCHEMES, discretization

from .conftest import MODELS

PRIMES = [p for p in range(2, 401) if all(p % d for d in range(2, math.isqrt(p) + 1))]
SAMPLE = sorted({1, 4, 6, 12, 30, 60, 80, 81, 100, 120, 150, 160, 199, 250, 300, 399, 400}
                | set(PRIMES[::3]))  # fmt: skip
"""Over 40 grid sizes in 1..400: every third prime, and the sizes users pick."""


def cart(T: float) -> SwitchedOCP:
    """Two gears and a brake, to x = T^2 / 4 at rest (the README's tutorial problem)."""

    def field(m, k, t, z, u):
        gain = {"gear1": 1.0, "gear2": 2.0}
        return [z["v"], gain[k] * u["u"] if k in gain else -z["v"]]

    return SwitchedOCP(
        states=("x", "v"),
        modes=(Mode("gear1", {"u": (-1, 1)}), Mode("gear2", {"u": (-1, 1)}), Mode("brake")),
        vector_field=field,
        running_cost=lambda m, k, t, z, u: 0.0 if k == "brake" else u["u"] ** 2,
        z0=(0.0, 0.0),
        T=T,
        target=(T * T / 4, 0.0),
        terminal_weight=100.0,
    )


def test_the_sample_has_forty_sizes_with_primes():
    assert len(SAMPLE) >= 40 and len(set(SAMPLE) & set(PRIMES)) >= 20
    assert min(SAMPLE) == 1 and max(SAMPLE) == 400


@pytest.mark.parametrize("T", [8.0, 2.0, 1e-3, 7.3e4])
@pytest.mark.parametrize("scheme", ["midpoint", "backward_euler", "radau2", "legendre1"])
def test_grid_points_are_exact_for_every_N(T, scheme):
    for N in SAMPLE if scheme in ("midpoint", "backward_euler") else SAMPLE[::5]:
        if scheme in ("radau2", "legendre1") and T / N < 1e-4:
            continue  # refused, see below
        m = build_model(cart(T))
        discretize(m, N, scheme)
        d = discretization(m)
        exact = [T * j / N for j in range(N + 1)]
        assert list(d.grid) == exact, (N, T)
        assert [t for t in m.t if t in set(exact)] == exact
        h = np.diff(d.grid)
        assert np.ptp(h) <= 1e-12 * T / N
        # The quadrature integrates 1 to T on every interval.
        assert sum(w for _, w in d.quadrature) == pytest.approx(T, rel=1e-12)
        assert len(d.elements) == N and all(len(p) == len(d.elements[0][2]) for *_, p in d.elements)


def test_midpoint_rows_use_the_exact_step():
    """The state equation of every interval uses h = T / N, not the set's differences."""
    T, N = 8.0, 30
    m = build_model(cart(T))
    discretize(m, N)
    initialize_linear(m)
    d = discretization(m)
    for j, (a, b, (t,)) in enumerate(d.elements):
        for s in m.S:
            m.z[s, a].set_value(0.0)
            m.z[s, b].set_value(1.0)
        m.u["gear1", "u", t].set_value(0.0)
        # z_j - z_{j-1} - h * interval_on * rhs: with rhs(v = 0.5) = 0.5 for x.
        body = m.ode["x", t].body
        rhs = float(m.rhs["x", t]())
        assert float(body()) == pytest.approx(1.0 - T / N * rhs, abs=1e-15), j


@pytest.mark.parametrize("scheme", ["radau2", "radau3", "legendre1"])
def test_collocation_on_microsecond_intervals_is_refused(scheme):
    m = build_model(cart(1e-3))
    with pytest.raises(WmrOcpError, match=r"needs intervals of at least 0\.0001"):
        discretize(m, 300, scheme)


def test_a_horizon_floating_point_cannot_cut_is_refused():
    m = build_model(cart(5e-324))  # the smallest positive float: j T / N collapse
    with pytest.raises(WmrOcpError, match="cannot be cut into N = 10 intervals"):
        discretize(m, 10)


def test_tiny_horizons_keep_every_point():
    """T = 1e-9 with N = 10 solved on a grid of 2 points before; now 11 exact ones."""
    m = build_model(cart(1e-9))
    discretize(m, 10)
    assert len(m.t) == 11 and list(discretization(m).grid) == [1e-9 * j / 10 for j in range(11)]


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_scheme_still_solves_the_cart(scheme):
    """The exact grid changes no solution: the cart reaches its target (N = 7, T = 3)."""
    m = build_model(cart(3.0))
    discretize(m, 7, scheme)
    initialize_linear(m)
    res = solver_config("ipopt").backend().solve(m)
    assert res.success, res.status
    assert pyomo_value(m.z["x", m.t.last()]) == pytest.approx(9 / 4, abs=0.05)


def pyomo_value(x):
    import pyomo.environ as pyo

    return pyo.value(x)


@pytest.mark.slow
def test_closed_loop_of_a_problem_file_for_every_sampled_N():
    """The whole closed loop on T = 2 for every sampled grid size: every step starts where the
    plant is, and the run ends at T exactly."""
    ocp = cart(2.0)
    for N in SAMPLE:
        m = build_model(ocp)
        discretize(m, N)
        initialize_linear(m)
        plant = VectorFieldPlant(ocp)
        steps = N if N <= 30 else 3  # whole runs for the small grids, a start for the rest
        backend = solver_config("ipopt", {"max_iter": 200}, warm_start=True).backend()
        run = run_closed_loop(m, backend, plant, steps=steps, start="linear")
        assert len(run.steps) == steps, N
        assert plant.t == 2.0 * steps / N, N
        assert [r["t"] for r in run.steps] == [2.0 * j / N for j in range(steps)]


@pytest.mark.slow
def test_closed_loop_of_the_robot_for_every_sampled_N(tmp_path):
    """Case 1 (two steps each, against the exact plant) for every sampled grid size."""
    base = load_scenario(MODELS / "case1.toml")
    # One cold backend and a few iterations: this checks the loop's times, not its plans
    # (the budget mode's own backends are checked in test_mpc.py).
    cfg = solver_config("ipopt", {"max_iter": 30})
    for N in SAMPLE:
        sc = base.with_(N=N)
        out = tmp_path / f"N{N}"
        run = run_mpc(sc, cfg, out_dir=out, steps=min(2, N), start="linear")
        assert len(run.steps) == min(2, N)
        assert run.plant.t == pytest.approx(8.0 * min(2, N) / N, rel=1e-15), N
        steps = pd.read_csv(out / "steps.csv")
        assert len(steps) == min(2, N)
        traj = pd.read_csv(out / "trajectory.csv")
        assert traj["t"].iloc[-1] == pytest.approx(8.0 * min(2, N) / N, rel=1e-12)
