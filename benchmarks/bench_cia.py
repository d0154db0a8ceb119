"""CIA with switch limits and switching-time optimization on the gallery problems.

For each problem file (``examples/lotka_volterra_fishing.py`` at its ``META`` N = 400,
``lotka_volterra_multimode.py`` at N = 400, ``catalyst_mixing.py`` at N = 100):

1. the relaxed (embedded) problem is solved with IPOPT on the file's grid;
2. for each switch limit (2, 4, 8, 16, none) the CIA schedule is computed by the branch
   and bound (:func:`~wmr_ocp.switched.cia.cia_bnb`, with its status, bound and gap) and,
   for comparison, by the HiGHS MILP with a short time limit;
3. the schedule's switched cost: the schedule simulated with the relaxed solution's
   continuous controls (:func:`~wmr_ocp.switched.switching_times.simulate_schedule`; the
   gallery problems have no continuous controls, so this is also the schedule re-solved);
4. the cost after switching-time optimization
   (:func:`~wmr_ocp.switched.switching_times.optimize_switching_times`) of the schedule's
   mode sequence, on a stage grid of ``max(intervals of the stage, ceil(N / stages))``
   sub-intervals with steps of at most ``2 T / N``;
5. as a check on the grids, the CIA schedule and the STO schedule integrated in
   continuous time (``scipy.integrate.solve_ivp``, rtol 1e-10): values comparable with
   the literature's, free of the midpoint rule's error.

It prints one table per problem and the acceptance checks: the unlimited CIA value
within the file's ``rtol`` of the published relaxed value (as SUR's is), and on the
fishing problem with 2 switches the STO value within 0.5 % of mintOC's 1.38276 or better.

Run: python benchmarks/bench_cia.py [--bnb-time S] [--milp-time S] [names ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from wmr_ocp.switched.cia import CIAConstraints, cia_bnb, cia_milp, evaluate_schedule
from wmr_ocp.switched.problemfile import load_problem
from wmr_ocp.switched.rounding import sum_up_rounding
from wmr_ocp.switched.solution import Solution
from wmr_ocp.switched.solvers import solver_config
from wmr_ocp.switched.switching_times import (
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
