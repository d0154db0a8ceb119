"""Speed of the exact hybrid plant.

8 s of simulated motion of case 1 under a varying schedule (80 intervals of 0.1 s, mode
and torques changing every interval, with fractional mode weights realized by the duty
cycle). Target: under 1 s of wall time. Prints the ratio wall / simulated time, and, as a
reference measured in the same run, the cost of one bare solve_ivp integration of the
equations with the controller's smooth friction law (no events) over the same 8 s, so
that the ratio survives noisy machines.

Run: python benchmarks/bench_plant.py
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from wmr_ocp import load_scenario
from wmr_ocp.hilare import equations as hilare
from wmr_ocp.hilare.friction import uniform
from wmr_ocp.hilare.plant import ControlPlan, duty_cycle, simulate

ROOT = Path(__file__).resolve().parents[1]


def schedule(N: int = 80, T: float = 8.0) -> ControlPlan:
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, T, N + 1)
    alpha = np.eye(4)[rng.integers(0, 4, size=N)]
    alpha[::7] = rng.dirichlet(np.ones(4), size=len(alpha[::7]))  # some fractional weights
    u1 = np.clip(rng.normal(-3.0, 14.0, size=(N, 4)), -30, 30)
    u2 = np.clip(rng.normal(-3.0, 14.0, size=(N, 4)), -30, 30)
    return ControlPlan(t, alpha, u1, u2)


def reference(sc) -> float:
    p = sc.robot

    def rhs(t, z):
        s = hilare.slip_velocities(z, p)
        F = (
            *hilare.smooth_coulomb_force(s[0], s[1], 0.6, p.N_load, 0.05),
            *hilare.smooth_coulomb_force(s[2], s[3], 0.6, p.N_load, 0.05),
        )
        return hilare.state_derivative(z, (0.0, 0.0), F, p)

    t0 = time.perf_counter()
    solve_ivp(rhs, (0, 8), list(sc.z0), method="DOP853", rtol=1e-10, atol=1e-12)
    return time.perf_counter() - t0


def main(repeats: int = 5) -> None:
    sc = load_scenario(ROOT / "models/case1.toml")
    segs = duty_cycle(schedule())
    walls, refs = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = simulate(sc.robot, sc.plant_friction, sc.z0, segs)
        walls.append(time.perf_counter() - t0)
        refs.append(reference(sc))
    wall, ref = statistics.median(walls), statistics.median(refs)
    print(f"segments: {len(segs)}, regime events: {len(res.events)}, samples: {len(res.t)}")
    print(
        f"plant, 8 s simulated: median wall {wall:.3f} s over {repeats} runs "
        f"(min {min(walls):.3f}, max {max(walls):.3f})"
    )
    print(f"ratio wall / simulated time: {wall / 8.0:.4f}  (target: wall < 1 s)")
    print(
        f"reference (solve_ivp of the smooth model over 8 s, no events): {ref:.3f} s; "
        f"plant / reference "
        f"= {wall / ref:.2f}"
    )
    print(f"energy balance residual (relative): {res.energy.relative_residual:.2e}")
    # The same schedule on slippery ground (mu_s = 0.3, mu_d = 0.2): many regime events.
    slippery = uniform(0.3, 0.2)
    walls_s = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res_s = simulate(sc.robot, slippery, sc.z0, segs)
        walls_s.append(time.perf_counter() - t0)
    wall_s = statistics.median(walls_s)
    print(
        f"slippery ground: {len(res_s.events)} regime events, median wall {wall_s:.3f} s, "
        f"ratio wall / simulated {wall_s / 8.0:.4f}"
    )
    print("PASS" if max(wall, wall_s) < 1.0 else "FAIL: above 1 s")


if __name__ == "__main__":
    main()
