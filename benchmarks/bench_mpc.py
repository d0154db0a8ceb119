"""Speed of the closed loop: the converged loop and the real-time loop, side by side.

Case 1 (and, with ``--cases``, 2 and 3): 80 shrinking-horizon steps against the exact
plant. Both loops start from the same first plan (the start strategy, computed before
the robot moves: ``initial_plan_s``, counted apart); then

* **converged**: every step IPOPT to convergence, warm-started from the previous
  primal-dual solution;
* **rti**: every step exactly one SQP iteration (one QP, OSQP) from the previous
  primal-dual solution, the real-time iteration; a step whose QP fails or leaves the
  constraints violated above ``step_violation`` is *rescued* by a converged solve, and
  a step after an environment event (case 3's detection) is *replanned* to convergence;
* **budget**: every step at most 15 IPOPT iterations, warm-started (a step that ends at
  the cap is used if it brought the constraint violation down), rescued and replanned
  as in rti.

For each: the wall time of steps 1-79 (solve, plant and logging) over the 7.9 s of motion
they stand for (target <= 1.0: real time), the median and 95th percentile of the step
solve time (target p95 <= 0.1 s), ``initial_plan_s``, the closed-loop cost (20)-(21) of
what the plant did, the position error at T and the fallback steps.

Run: python benchmarks/bench_mpc.py [--cases] [--start multistart:8]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from wmr_ocp import load_scenario
from wmr_ocp.hilare.mpc import run_mpc, run_summary
from wmr_ocp.switched.backends import solver_config

ROOT = Path(__file__).resolve().parents[1]


def loop(sc, mode: str, start: str) -> dict:
    stamps = []
    t0 = time.perf_counter()
    run = run_mpc(
        sc,
        solver_config("ipopt", warm_start=True, local_files=False),
        policy=mode,
        start=start,
        on_step=lambda row: stamps.append(time.perf_counter()),
    )
    s = run_summary(run, sc)
    solve = np.array([r["solve_time_s"] for r in run.steps])
    after_first = stamps[-1] - stamps[0]  # steps 1 .. N-1, everything included
    return {
        "wall": time.perf_counter() - t0,
        "after_first": after_first,
        "motion": (len(stamps) - 1) * sc.h,
        "median": float(np.median(solve[1:])),
        "p95": float(np.percentile(solve[1:], 95)),
        "initial": run.initial_plan_s,
        "cost": s["closed_loop_cost"],
        "position_error": s["position_error"],
        "final_error": s["final_error"],
        "fallbacks": s["failed_steps"],
        "rescued": s["rescued_steps"],
        "replanned": s["replanned_steps"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", action="store_true", help="also cases 2 and 3")
    ap.add_argument("--start", default="multistart:8")
    a = ap.parse_args()
    cases = ["case1", "case2", "case3"] if a.cases else ["case1"]
    for case in cases:
        sc = load_scenario(ROOT / f"models/{case}.toml")
        res = {mode: loop(sc, mode, a.start) for mode in ("converged", "rti", "budget")}
        print(f"{case}: 80 steps, first plan with {a.start}")
        for mode, r in res.items():
            print(
                f"  {mode:9s}: steps 1-79 {r['after_first']:.2f} s for {r['motion']:.1f} s of "
                f"motion, ratio {r['after_first'] / r['motion']:.2f} (target <= 1.0); step "
                f"solve median {1e3 * r['median']:.0f} ms, p95 {1e3 * r['p95']:.0f} ms (target "
                f"<= 100); initial_plan_s {r['initial']:.1f}; closed-loop cost {r['cost']:.1f}; "
                f"position error {r['position_error']:.4f}; final error {r['final_error']:.4f}; "
                f"{r['fallbacks']} fallbacks, {r['rescued']} rescued and {r['replanned']} "
                "replanned steps"
            )
        c = res["converged"]
        for mode in ("rti", "budget"):
            q = res[mode]
            print(
                f"  {mode} / converged: cost {q['cost'] / c['cost']:.3f}, position error "
                f"{q['position_error'] / c['position_error']:.3f} (target: within 10 %)"
            )


if __name__ == "__main__":
    main()
