"""The default start strategy (``auto``) against ``multistart:8`` and ``linear``; the
closed loop's first plan with and without the plan cache; the command line's time
outside the solve.

It prints, in one run:

1. for the seven N of ``studies/minlp_vs_embedding.toml`` (its scenario, case 1) and for
   cases 1-3 at N = 80: the objective J of ``auto``, of ``multistart:8`` (2 worker
   processes, as ``wmr-ocp solve`` runs it) and of ``linear``, and the wall time of each
   over the wall time of one ``linear`` solve of the same row (``t/lin``; each strategy
   from a new build of the model, the translation cache warm; ``auto`` and ``linear``
   the fastest of ``--repeat`` runs, taken in turns, as the machine is shared).
   ``auto`` passes a row when its J is at most ``multistart:8``'s (1e-6 relative) and
   its time at most 3 times the row's ``linear`` solve; ``t/ref`` is the same time over
   case 1's ``linear`` solve at N = 80 (one reference for every row);
2. the closed loop's first plan (``initial_plan_s`` of ``run_mpc`` of case 1, one step)
   with an empty cache (a new ``WMR_OCP_CACHE`` folder) and with its plan stored, over
   the same ``linear`` solve (targets: 3 times it, and 1 s);
3. ``wmr-ocp solve models/case1.toml --start linear`` as a process: its wall time less
   the ``wall_time_s`` of its summary.json (target: at most 2 s).

The machine is shared: compare the ratios, not the seconds.

Run: python benchmarks/bench_starts.py [--rows case1:8,case2:80] [--repeat R] [--no-loop]
[--no-cli]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STRATEGIES = ("auto", "multistart:8", "linear")


def _rows(text: str | None) -> list[tuple[str, int]]:
    if text:
        return [(c, int(n)) for c, n in (part.split(":") for part in text.split(","))]
    study = tomllib.loads((ROOT / "studies" / "minlp_vs_embedding.toml").read_text())
    case = Path(study["scenario"]).stem
    return [(case, n) for n in study["N"]] + [("case2", 80), ("case3", 80)]


def _solve(sc, N: int, strategy: str) -> tuple[float, float]:
    from wmr_ocp.hilare.controller import build_wmr_model
    from wmr_ocp.switched.backends import solver_config
    from wmr_ocp.switched.solving.starts import solve

    m = build_wmr_model(sc, N=N)
    out = solve(
        m,
        solver_config("ipopt"),
        strategy,
        formulation=sc.formulation,
        penalty_weights=sc.c4,
        rebuild=functools.partial(build_wmr_model, sc, scheme=sc.scheme),
        workers=2 if strategy.startswith("multistart") else 1,
    )
    return out.result.objective, out.result.wall_time_s


def strategies(rows: list[tuple[str, int]], repeat: int = 3) -> float:
    """Section 1; returns the reference (case 1's linear solve at N = 80) [s]."""
    from wmr_ocp.hilare.config import load_scenario

    results = {}
    for case, N in rows:
        sc = load_scenario(ROOT / "models" / f"{case}.toml")
        _solve(sc, N, "linear")  # warm-up: the translation cache holds this model now
        r = {"multistart:8": _solve(sc, N, "multistart:8")}
        for _ in range(repeat):  # in turns: a busy spell slows both
            for s in ("linear", "auto"):
                J, t = _solve(sc, N, s)
                r[s] = (J, min(t, r.get(s, (J, t))[1]))
        results[case, N] = r
        print(f"  {case} N = {N}: done", file=sys.stderr, flush=True)
    ref = results.get(("case1", 80), {}).get("linear", (0, float("nan")))[1]
    head = (
        f"{'case':6} {'N':>3} | {'J auto':>10} {'J ms:8':>10} {'J linear':>10} | "
        f"{'t/lin auto':>10} {'ms:8':>6} {'linear':>6} | {'t/ref auto':>10} | "
        f"{'lin [s]':>7} | pass"
    )
    print(head)
    print("-" * len(head))
    passed = 0
    for (case, N), r in results.items():
        (Ja, ta), (Jm, tm), (Jl, tl) = (r[s] for s in STRATEGIES)
        ok_J = Ja <= Jm + 1e-6 * abs(Jm)
        ok_t = ta <= 3 * tl
        passed += ok_J and ok_t
        verdict = "yes" if ok_J and ok_t else ("J" if not ok_J else "") + ("t" if not ok_t else "")
        print(
            f"{case:6} {N:>3} | {Ja:10.4f} {Jm:10.4f} {Jl:10.4f} | {ta / tl:10.2f} "
            f"{tm / tl:6.2f} {1.0:6.2f} | {ta / ref:10.2f} | {tl:7.2f} | {verdict}"
        )
    print(f"auto passes {passed} of {len(results)} rows (J <= multistart:8's, time <= 3 lin)")
    return ref


def first_plan(ref: float) -> None:
    """Section 2."""
    from wmr_ocp.hilare.config import load_scenario
    from wmr_ocp.hilare.mpc import run_mpc
    from wmr_ocp.switched.backends import solver_config

    sc = load_scenario(ROOT / "models" / "case1.toml")
    cfg = solver_config("ipopt", warm_start=True)
    before = os.environ.get("WMR_OCP_CACHE")
    with tempfile.TemporaryDirectory() as folder:
        os.environ["WMR_OCP_CACHE"] = folder
        try:
            times = []
            for _ in range(2):
                run = run_mpc(sc, cfg, steps=1, plan_cache="use")
                times.append((run.initial_plan_s, run.plan_cached))
        finally:
            if before is None:
                os.environ.pop("WMR_OCP_CACHE", None)
            else:
                os.environ["WMR_OCP_CACHE"] = before
    (fresh, c0), (stored, c1) = times
    print(
        f"closed loop, case 1, first plan (auto): empty cache {fresh:.2f} s = {fresh / ref:.2f} "
        f"linear solves (target 3; cached: {c0}); stored {stored:.3f} s (target 1 s; "
        f"cached: {c1})"
    )


def command_line() -> None:
    """Section 3."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "wmr_ocp.cli", "solve", "models/case1.toml"]
        cmd += ["--start", "linear", "--out", out, "--quiet"]
        t = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
        wall = time.perf_counter() - t
        solve_s = json.loads((Path(out) / "summary.json").read_text())["wall_time_s"]
    print(
        f"wmr-ocp solve models/case1.toml --start linear: process {wall:.2f} s, "
        f"wall_time_s {solve_s:.2f} s, outside the solve {wall - solve_s:.2f} s (target 2 s)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=None, help="case:N,... (default: see the text)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of auto and linear per row")
    parser.add_argument("--no-loop", action="store_true", help="skip the first-plan section")
    parser.add_argument("--no-cli", action="store_true", help="skip the command-line section")
    args = parser.parse_args()
    os.chdir(ROOT)
    ref = strategies(_rows(args.rows), args.repeat)
    if ref != ref:  # NaN: no case 1 at N = 80 among the rows; measure it
        from wmr_ocp.hilare.config import load_scenario

        ref = _solve(load_scenario(ROOT / "models" / "case1.toml"), 80, "linear")[1]
    if not args.no_loop:
        first_plan(ref)
    if not args.no_cli:
        command_line()


if __name__ == "__main__":
    main()
