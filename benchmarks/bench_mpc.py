"""Hard real time in the closed loop: the converged loop beside the real-time loop.

For each case (1-3, N = 80 by default) four loops run from the same first plan (the start
strategy, ``auto`` by default, computed before the robot moves: ``initial_plan_s``,
counted apart; shared through the plan cache):

* **converged, delay none**: every step IPOPT to convergence, warm-started, applied at
  ``t_j`` as if it took no time, and without a deadline (the ideal loop, the reference);
* **the real-time loop without delay or deadline**: what its one QP per step costs
  against the converged steps, apart from what the delay costs;
* **the real-time loop, delay measured** (``--policy``, ``rti`` by default; the default
  loop of ``wmr-ocp run``): the plant goes on with the previous control for each step's
  measured compute time. The delay is compensated: each step is measured ``lead`` before
  its sample instant (the largest compute time of the last 5 steps) and solves from the
  state its model predicts at the instant (:mod:`wmr_ocp.switched.loop.predict`), so
  that a step ready within its lead applies its control from the instant. ``rti`` is
  one SQP iteration per step whose QP HPIPM solves on the stage-ordered NLP with the
  midpoint copies condensed out of its stages (:mod:`wmr_ocp.switched.backends.sqp_backend`),
  in two phases: the linearization and the condensed QP's matrices are made after each
  step, while the plant runs its interval (the preparation, ``prep``), and a step is only
  the feedback (the measurement into the bounds, the QP, the step). A step that misses
  its deadline (the sample, 0.1 s) applies the previous plan and is counted ``late``;
* **the same, not compensated**: measured at the sample instant, the previous control
  held for each step's whole compute time (what the compensation buys).

Why HPIPM on the condensed stages, with its ``robust`` preset and the Hessian clipped
stage by stage (measured, benchmarks/bench_qp.py and benchmarks/README.md): on the QPs
of case 1's real-time steps it took 7.5 ms (7-8 iterations, never failing, within 2e-4
of a 1e-10 solution) where PIQP, the best solver without the stage structure, took 11.3
ms, OSQP 20 ms (and 7e-2 away), Fatrop's QP 69 ms (and far away), qrqp failed;
``speed`` needed up to 18 iterations and failed 9 of 20 on another run's QPs,
``speed_abs`` ended 3e-2 away. The condensed form is what allows the stage-wise
clipping of the Hessian (``project-reduced``): with CasADi's whole-Hessian shift the
multipliers grew tenfold per step and the QPs ever harder. Its step equals qrqp's to
1e-8 (tests/test_qp_step.py).

Printed per case and loop: the step times after the first (max, p95, median; the
targets of issue 20: max <= 25 ms at N = 80, 0 late steps), the preparation times, the
closed-loop cost (20)-(21) of what the plant did, the position error at T, failed,
rescued, replanned and late steps, and the real-time loop's ratios to the converged
loop (cost within 2 %, position error within 15 %). Beside the wall times, each step's
processor time (``time.process_time``): what the step needs when no other work competes
for the cores. With ``--N 160 400`` the real-time
loop of case 1 runs at those N too (target at 160: max <= 50 ms, 0 late). The machine's
load (``os.getloadavg``) is printed with the figures: the times are noisy, the ratios
less so.

Run: python benchmarks/bench_mpc.py [--cases case1 case2 case3] [--N 160 400]
     [--policy rti] [--start auto] [--start-n linear]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

from wmr_ocp import load_scenario
from wmr_ocp.hilare.mpc import run_mpc, run_summary
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.loop import make_policy
from wmr_ocp.switched.solving.starts import DEFAULT_START

ROOT = Path(__file__).resolve().parents[1]


def loop(
    sc, policy: str, delay: str, start: str, deadline: float | None = None, compensate=True
) -> dict:
    """One closed loop of scenario ``sc``: its figures."""
    solver = solver_config("ipopt", warm_start=True, local_files=False)
    made = make_policy(policy, solver)
    notes = []  # the steps that were not real-time iterations, and why
    cpu = []  # each step's processor time: what it needs without the other work here
    plain_step = made.step

    def step(m, j, event, **kw):
        c0 = time.process_time()
        solved = plain_step(m, j, event, **kw)
        cpu.append(time.process_time() - c0)
        if solved.how not in ("real_time", "converged"):
            notes.append(f"step {j} {solved.how}: {solved.result.message}")
        return solved

    made.step = step
    t0 = time.perf_counter()
    # Every loop of a case from the same first plan (the plan cache).
    run = run_mpc(
        sc, solver, policy=made, start=start, delay=delay, deadline=deadline,
        plan_cache="use", compensate_delay=compensate,
    )  # fmt: skip
    s = run_summary(run, sc)
    after = np.array([r["solve_time_s"] for r in run.steps[1:]])
    prep = np.array(made.prepare_s or [0.0])
    return {
        "wall": time.perf_counter() - t0,
        "max": float(after.max()),
        "p95": float(np.percentile(after, 95)),
        "median": float(np.median(after)),
        "cpu_max": float(max(cpu)),
        "cpu_p95": float(np.percentile(cpu, 95)),
        "cpu_median": float(np.median(cpu)),
        "prep_max": float(prep.max()),
        "prep_median": float(np.median(prep)),
        "initial": run.initial_plan_s,
        "cost": s["closed_loop_cost"],
        "position_error": s["position_error"],
        "failed": s["failed_steps"],
        "rescued": s["rescued_steps"],
        "replanned": s["replanned_steps"],
        "late": s["late_steps"],
        "late_at": [r["step"] for r in run.steps if r["late"]],
        "lead": float(np.median([r["lead_s"] for r in run.steps[1:]])),
        "held": float(np.mean([r["delay_s"] for r in run.steps[1:]])),
        "notes": notes,
    }


def line(name: str, r: dict) -> str:
    return (
        f"  {name:22s} max {1e3 * r['max']:6.1f}  p95 {1e3 * r['p95']:6.1f}  median "
        f"{1e3 * r['median']:6.1f} ms (processor time max {1e3 * r['cpu_max']:6.1f} p95 "
        f"{1e3 * r['cpu_p95']:6.1f} median {1e3 * r['cpu_median']:6.1f} ms)\n"
        f"  {'':22s} prep max {1e3 * r['prep_max']:5.1f} median "
        f"{1e3 * r['prep_median']:5.1f} ms  cost {r['cost']:8.1f}  position error "
        f"{r['position_error']:.4f}  failed {r['failed']} rescued {r['rescued']} replanned "
        f"{r['replanned']} late {r['late']}  (first plan {r['initial']:.1f} s)\n"
        f"  {'':22s} lead median {1e3 * r['lead']:5.1f} ms, control held {1e3 * r['held']:5.1f} "
        "ms a step on average"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=["case1", "case2", "case3"])
    ap.add_argument("--N", nargs="*", type=int, default=[], help="case 1 real-time at these N")
    ap.add_argument("--policy", default="rti")
    ap.add_argument("--start", default=DEFAULT_START)
    ap.add_argument("--start-n", default="linear", help="first plan of the --N runs")
    a = ap.parse_args()
    print(f"load average at the start: {os.getloadavg()}")
    for case in a.cases:
        sc = load_scenario(ROOT / f"models/{case}.toml")
        # The ideal loop has no deadline either: a late step would apply the plan before
        # it, and its result would depend on the machine's load.
        ideal = loop(sc, "converged", "none", a.start, deadline=math.inf)
        rt = loop(sc, a.policy, "measured", a.start)
        # The same real-time loop without the delay: what the one QP per step costs,
        # apart from what the delay costs.
        undelayed = loop(sc, a.policy, "none", a.start, deadline=math.inf)
        # ... and with the measured delay uncompensated: the control held for each step's
        # whole compute time (measured at the sample instant).
        raw = loop(sc, a.policy, "measured", a.start, compensate=False)
        print(f"{case}: N = {sc.N}, first plan with {a.start}; load {os.getloadavg()[0]:.1f}")
        print(line("converged, delay none", ideal))
        print(line(f"{a.policy}, delay none", undelayed))
        print(line(f"{a.policy}, delay measured", rt))
        print(line("... not compensated", raw))
        for note in rt["notes"]:
            print(f"    {note[:200]}")
        print(f"    late steps: {rt['late_at']}")
        print(
            f"  {a.policy} / converged: cost {rt['cost'] / ideal['cost']:.3f} (target <= 1.02), "
            f"position error {rt['position_error'] / ideal['position_error']:.3f} (target <= "
            f"1.15); max step {1e3 * rt['max']:.1f} ms (target <= 25), {rt['late']} late "
            "(target 0)",
            flush=True,
        )
        print(
            f"  {a.policy} without the delay / converged: cost "
            f"{undelayed['cost'] / ideal['cost']:.4f}, position error "
            f"{undelayed['position_error'] / ideal['position_error']:.3f}; with the delay not "
            f"compensated: cost {raw['cost'] / ideal['cost']:.4f}, position error "
            f"{raw['position_error'] / ideal['position_error']:.3f}",
            flush=True,
        )
    sc1 = load_scenario(ROOT / "models/case1.toml")
    for n in a.N:
        rt = loop(sc1.with_(N=n), a.policy, "measured", a.start_n)
        print(f"case1 at N = {n}, first plan with {a.start_n}; load {os.getloadavg()[0]:.1f}")
        print(line(f"{a.policy}, delay measured", rt), flush=True)
        for note in rt["notes"]:
            print(f"    {note[:200]}")


if __name__ == "__main__":
    main()
