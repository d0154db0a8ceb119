"""CIA with switch limits and switching-time optimization on the gallery problems.

For each problem file (``examples/lotka_volterra_fishing.py`` at its ``META`` N = 400,
``lotka_volterra_multimode.py`` at N = 400, ``catalyst_mixing.py`` at N = 100):

1. the relaxed (embedded) problem is solved with IPOPT on the file's grid;
2. for each switch limit (2, 4, 8, 16, none) the CIA schedule is computed by the branch
   and bound (:func:`~wmr_ocp.switched.solving.cia.cia_bnb`, with its status, bound and gap) and,
   for comparison, by the HiGHS MILP with a short time limit;
3. the schedule's switched cost: the schedule simulated with the relaxed solution's
   continuous controls (:func:`~wmr_ocp.switched.solving.switching.simulate_schedule`; the
   gallery problems have no continuous controls, so this is also the schedule re-solved);
4. the cost after switching-time optimization
   (:func:`~wmr_ocp.switched.solving.switching.optimize_switching_times`) of the schedule's
   mode sequence, on a stage grid of ``max(intervals of the stage, ceil(N / stages))``
   sub-intervals with steps of at most ``2 T / N``;
5. as a check on the grids, the CIA schedule and the STO schedule integrated in
   continuous time (``scipy.integrate.solve_ivp``, rtol 1e-10): values comparable with
   the literature's, free of the midpoint rule's error.

It prints one table per problem and the acceptance checks: the unlimited CIA value
within the file's ``rtol`` of the published relaxed value (as SUR's is), and on the
fishing problem with 2 switches the STO value within 0.5 % of mintOC's 1.38276 or better.

Run: python benchmarks/bench_cia.py [--bnb-time S] [--milp-time S] [names ...]

Measured (one run, about 2 minutes, 90 s of it the MILP's time limits). Switched costs
on the file's grid, and in parentheses integrated in continuous time:

| problem | limit | CIA B&B dev. (sw.) | MILP, 10 s | switched cost | after STO | STO, cont. |
|---|---|---|---|---|---|---|
| fishing | 2 | 0.2017 (2), optimal | optimal | 1.528816 (1.52927) | 1.382666 | 1.382755 |
| fishing | 4 | 0.1167 (4), optimal | gap 0.90 | 1.442424 | 1.349509 | 1.349674 |
| fishing | 8 | 0.06432 (8), optimal | gap 0.84 | 1.372992 | 1.345122 | 1.345295 |
| fishing | 16 | 0.03707 (16), optimal | gap 0.68 | 1.344991 | 1.344195 | 1.344376 |
| fishing | none | 0.01487 (48), optimal | optimal | 1.344289 (1.344467) | 1.343934 | 1.344114 |
| multimode | 2 | 1.566 (2), optimal | gap 0.83 | 15.66393 | 6.447825 (1) | 6.450718 |
| multimode | 4 | 0.4191 (4), optimal, 7 s | gap 0.78 | 1.979080 | 1.843997 | 1.844115 |
| multimode | 8 | 0.1004 (8), optimal, 4 s | gap 0.90 | 1.831441 | 1.828974 | 1.829146 |
| multimode | 16 | 0.04287 (16), optimal | gap 0.69 | 1.828867 | 1.828557 | 1.828750 |
| multimode | none | 0.01684 (47), optimal | optimal | 1.828552 (1.828760) | 1.828500 | 1.828705 |
| catalyst | 2 | 0.05331 (2), optimal | optimal | -0.04292152 | -0.04494746 (1) | -0.04494261 |
| catalyst | 4 | 0.02947 (4), optimal | gap 0.67 | -0.04638181 | -0.04744670 (3) | -0.04743847 |
| catalyst | 8 | 0.01569 (8), optimal | gap 0.73 | -0.04737609 | -0.04793859 (7) | -0.04793004 |
| catalyst | 16 | 0.008781 (15), optimal | optimal | -0.04803719 | -0.04803672 | -0.0480277 |
| catalyst | none | 0.004867 (27), optimal | optimal | -0.04806076 | -0.04805537 | -0.04804692 |

What the numbers say:

* The branch and bound proves every case optimal in at most 7.4 s (the multimode
  problem with 4 switches: 559,208 nodes; 10.4 s in a later run on a machine shared with
  other jobs, every value the same); the B&B optima for two modes agree to 1e-15
  with an exact dynamic program over (count of mode-0 intervals, last mode, switches)
  on the uniform grid. HiGHS proves the unlimited cases at once, and some limits, but
  stops at its 10 s with gaps of 0.7-0.9 on most switch-limited ones: the LP
  relaxation of CIA is 0 (``w = alpha``), so its bound rises slowly. (Its column
  depends on the wall clock: catalyst mixing with 4 switches ends near 10 s, optimal
  in one run and at the limit with gap 0.36 in another.)
* Unlimited, the CIA optimum has SUR's deviation on all three problems (the deviation
  is set by an early interval that every schedule must miss by that much; the max norm
  is flat there) and the schedule is SUR's: the same switched cost, within 1.1-1.6e-4
  of the published relaxed values (rtol 1e-3).
* Fishing, 2 switches: mintOC's 1.38276. The CIA schedule alone costs 1.5288 (its
  switches sit where the integrated weights are best matched, not where the cost is
  least); after STO (idle, fish on [2.612, 4.341], idle) 1.382666 on the stage grid and
  1.382755 in continuous time: mintOC's value to its 6 digits (-0.007 % on the grid).
* Fishing, unlimited: mintOC's 56-switch value 1.34416; here 48 switches, 1.344467 in
  continuous time before STO and 1.344114 after, 2.5e-5 above the continuous relaxed
  optimum 1.34408.
* Multimode, unlimited: mintOC's CIA value 1.82878681 (n_u = 400, integrated on
  n_t = 12000 steps). The CIA schedule here costs 1.828552 on the midpoint grid, lower
  by the midpoint rule's error (the relaxed values differ by the same 2.3e-4), and
  1.828760 integrated in continuous time: 1.5e-5 below mintOC's CIA value (both are
  deviation-optimal schedules of slightly different relaxed solutions, and the
  max norm has many optima).
* Few switches can be far off: on the multimode problem the 2-switch deviation-optimal
  schedule costs 15.66 and STO only brings its sequence to 6.45 (one stage vanishes).
  CIA measures the distance to the relaxed weights, not the cost; with two switches
  that distance is large (1.57) and the approximation theorem says nothing useful.
* STO values are on the stage grid; the continuous-time column is the fair one (the
  midpoint rule's error is 1e-4 here). On catalyst mixing with 16 switches STO gains
  nothing in continuous time: the CIA schedule is already at a local optimum of its
  sequence.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.files.problemfile import load_problem
from wmr_ocp.switched.results.solution import Solution
from wmr_ocp.switched.solving.cia import CIAConstraints, cia_bnb, cia_milp, evaluate_schedule
from wmr_ocp.switched.solving.rounding import sum_up_rounding
from wmr_ocp.switched.solving.switching import (
    optimize_switching_times,
    simulate_schedule,
    stages_from_schedule,
)

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ("lotka_volterra_fishing", "lotka_volterra_multimode", "catalyst_mixing")
LIMITS = (2, 4, 8, 16, None)

LITERATURE = {
    "lotka_volterra_fishing": {
        2: (1.38276, "mintOC, 2 switches"),
        None: (1.34416, "mintOC, 56 switches (grid not given)"),
    },
    "lotka_volterra_multimode": {None: (1.82878681, "mintOC, CIA at n_u = 400, n_t = 12000")},
    "catalyst_mixing": {},
}
"""Published switched values by switch limit (None: unlimited)."""


def integrate(ocp, sequence, durations) -> float:
    """The cost of a switched schedule in continuous time, for declarations whose
    functions take plain floats (the gallery's, which have no continuous controls)."""
    states = list(ocp.states)
    names = {k.name: k for k in ocp.modes}
    x = np.array(ocp.z0, dtype=float)
    J, t0 = 0.0, 0.0
    for k, d in zip(sequence, durations, strict=True):
        if d <= 0:
            continue
        if names[k].controls:
            raise ValueError("integrate() takes declarations without continuous controls")

        def rhs(t, y, k=k):
            z = dict(zip(states, y[:-1], strict=True))
            f = [float(v) for v in ocp.vector_field(None, k, t, z, {})]
            g = float(ocp.running_cost(None, k, t, z, {}))
            if ocp.path_cost is not None:
                g += float(ocp.path_cost(None, t, z))
            return [*f, g]

        sol = solve_ivp(rhs, (t0, t0 + d), [*x, J], rtol=1e-10, atol=1e-12, method="DOP853")
        x, J = sol.y[:-1, -1], sol.y[-1, -1]
        t0 += d
    return float(J)


def run_problem(name: str, backend, bnb_time: float, milp_time: float) -> dict:
    pf = load_problem(ROOT / "examples" / f"{name}.py")
    ocp = pf.declaration()
    m = pf.build()
    t0 = time.perf_counter()
    relaxed = backend.solve(m)
    sol = Solution.from_model(m)
    h = np.diff(sol.t)
    N = len(h)
    out = {
        "name": pf.name,
        "N": N,
        "relaxed": relaxed.objective,
        "relaxed_s": time.perf_counter() - t0,
        "published": pf.published["relaxed"],
        "rtol": pf.rtol,
        "rows": [],
    }
    w_sur = sum_up_rounding(sol.alpha, h)
    sur = simulate_schedule(m, w_sur, backend, controls=sol.controls)
    out["sur"] = (sur.objective, sur.switches, evaluate_schedule(w_sur, sol.alpha, h)[0])
    for limit in LIMITS:
        c = CIAConstraints(max_switches=limit)
        bnb = cia_bnb(sol.alpha, h, c, time_limit=bnb_time)
        milp = cia_milp(sol.alpha, h, c, time_limit=milp_time) if milp_time > 0 else None
        sim = simulate_schedule(m, bnb.w, backend, controls=sol.controls)
        seq, dur, cnt = stages_from_schedule(bnb.w, sol.t, list(m.K))
        n = np.maximum(cnt, math.ceil(N / len(seq)))
        sto = optimize_switching_times(
            ocp,
            seq,
            dur,
            intervals=n,
            solver=backend,
            start=sim.solution,
            max_step=2 * ocp.T / N,
        )
        act_seq, act_dur = sto.active_stages()
        out["rows"].append(
            {
                "limit": limit,
                "bnb": bnb,
                "milp": milp,
                "switched": sim.objective,
                "switched_ok": sim.success,
                "switched_continuous": integrate(ocp, seq, dur),
                "sto": sto,
                "sto_switches": sto.switches,
                "sto_continuous": integrate(ocp, act_seq, act_dur),
            }
        )
    return out


def print_problem(r: dict, literature: dict) -> None:
    pub = r["published"]
    err = abs(r["relaxed"] - pub) / abs(pub)
    sur_J, sur_sw, sur_dev = r["sur"]
    print(f"\n## {r['name']}, N = {r['N']} (midpoint rule)\n")
    print(
        f"relaxed {r['relaxed']:.7g} (published {pub:.7g}, rel. error {err:.1e}); "
        f"SUR: {sur_sw} switches, deviation {sur_dev:.4g}, switched cost {sur_J:.7g}"
    )
    print()
    print(
        "| max switches | CIA B&B: status, switches | deviation | bound, gap | nodes, time |"
        " MILP (HiGHS): status, deviation, gap | switched cost (continuous time) |"
        " after STO (switches) | STO in continuous time | STO time |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for row in r["rows"]:
        b, mi, sto = row["bnb"], row["milp"], row["sto"]
        lim = "none" if row["limit"] is None else str(row["limit"])
        milp = (
            "-"
            if mi is None
            else f"{mi.status}, {mi.deviation:.4g}, {mi.gap:.2g}"
            if mi.has_schedule
            else mi.status
        )
        flag = "" if sto.success else f", {sto.status}"
        print(
            f"| {lim} | {b.status}, {b.switches} | {b.deviation:.4g} | {b.bound:.4g}, "
            f"{b.gap:.2g} | {b.nodes}, {b.time_s:.1f} s | {milp} | {row['switched']:.7g} "
            f"({row['switched_continuous']:.7g}) | "
            f"{sto.objective:.7g} ({row['sto_switches']}{flag}) |"
            f" {row['sto_continuous']:.7g} | {sto.time_s:.1f} s |"
        )
    for lim, (value, source) in literature.items():
        row = next(x for x in r["rows"] if x["limit"] == lim)
        print(
            f"literature ({source}): {value:.8g}; here, limit {lim or 'none'}: switched "
            f"{row['switched']:.7g} (continuous time {row['switched_continuous']:.7g}), STO "
            f"{row['sto'].objective:.7g} (continuous time {row['sto_continuous']:.7g})"
        )


def checks(results: dict) -> list[tuple[str, bool]]:
    out = []
    for name, r in results.items():
        pub, rtol = r["published"], r["rtol"]
        free = next(x for x in r["rows"] if x["limit"] is None)
        err = abs(free["switched"] - pub) / abs(pub)
        sur_err = abs(r["sur"][0] - pub) / abs(pub)
        out.append(
            (
                f"{name}: unlimited CIA switched cost {free['switched']:.7g} within rtol "
                f"{rtol:g} of the published relaxed {pub:.7g} (rel. {err:.1e}; SUR {sur_err:.1e})",
                err <= rtol,
            )
        )
    if "lotka_volterra_fishing" in results:
        r = results["lotka_volterra_fishing"]
        two = next(x for x in r["rows"] if x["limit"] == 2)
        v = two["sto"].objective
        rel = (v - 1.38276) / 1.38276
        out.append(
            (
                f"lotka_volterra_fishing: 2 switches after STO {v:.7g} vs mintOC 1.38276 "
                f"({rel:+.3%}; continuous time {two['sto_continuous']:.7g})",
                rel <= 5e-3,
            )
        )
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="problem names (default: all three)")
    ap.add_argument("--bnb-time", type=float, default=120.0, help="B&B time limit, s")
    ap.add_argument("--milp-time", type=float, default=10.0, help="MILP time limit, s (0: skip)")
    args = ap.parse_args(argv)
    names = args.names or list(PROBLEMS)
    backend = solver_config("ipopt", local_files=False).backend()
    results = {}
    for name in names:
        results[name] = run_problem(name, backend, args.bnb_time, args.milp_time)
        print_problem(results[name], LITERATURE.get(name, {}))
        sys.stdout.flush()
    print("\n## Acceptance checks\n")
    ok = True
    for text, passed in checks(results):
        ok &= passed
        print(f"- [{'x' if passed else ' '}] {text}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
