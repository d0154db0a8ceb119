"""Solve the gallery: each problem's embedded (relaxed) value and a switched one.

Every other file of this folder is a *problem file*: it declares one switched optimal
control problem from the literature, a function ``problem()`` returning a
:class:`~wmr_ocp.switched.SwitchedOCP` and a dict ``META`` with the grid and the
published values (:mod:`wmr_ocp.switched.files.problemfile`). For each, :func:`run`

1. builds and discretizes the embedded problem on ``META["N"]`` intervals with
   ``META["scheme"]`` and solves it with IPOPT from the constant initial state;
2. rounds the mode weights by sum-up rounding, fixes them (one mode per interval), solves
   again for whatever is left free (continuous controls; without any, the state equations
   alone: a simulation) and counts the switches.

A problem with autonomous regimes (``SwitchedOCP.regimes``) is solved by the smoothing
formulation and its eps continuation; its row adds the regime switches of the relaxed
solution and their distance to the published switch times (``META["switch_times"]``).

The same for one file from the command line: ``wmr-ocp solve examples/<file>.py``. Run
the whole gallery from the repository root with ``python examples/gallery.py`` (or name
some of the files).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from wmr_ocp.switched import (
    ProblemFile,
    Solution,
    load_problem,
    regimes_summary,
    round_and_resolve,
    solve,
    solver_config,
)

HERE = Path(__file__).resolve().parent


def example_paths() -> list[Path]:
    """The problem files of the gallery (every ``.py`` here but this one)."""
    return sorted(p for p in HERE.glob("*.py") if p.name != Path(__file__).name)


def run(pf: ProblemFile, backend=None) -> dict:
    """Relaxed and sum-up-rounded switched solution of one problem file."""
    backend = backend or solver_config("ipopt", local_files=False).backend()
    t0 = time.perf_counter()
    m = pf.build()
    relaxed = solve(m, backend).result
    t1 = time.perf_counter()
    # A problem with autonomous regimes: the switches its state makes on its own.
    regimes = regimes_summary(m, m.ocp.regimes.eps, pf.switch_times) if m.ocp.regimes else None
    switched, _, switches = round_and_resolve(m, backend)
    t2 = time.perf_counter()
    published = pf.published["relaxed"]
    return {
        "regime_switches": None if regimes is None else len(regimes["switches"]),
        "switch_time_error": None if regimes is None else regimes.get("switch_time_error"),
        "name": pf.name,
        "N": pf.N,
        "scheme": pf.scheme,
        "published_relaxed": published,
        "published_integer": pf.published["integer"],
        "relaxed": relaxed.objective,
        "relaxed_status": relaxed.status,
        "relaxed_ok": relaxed.success,
        "rel_error": abs(relaxed.objective - published) / abs(published),
        "switched": switched.objective,
        "switched_status": switched.status,
        "switched_ok": switched.success,
        "switched_defect": Solution.from_model(m).metrics["max_defect"],
        "switches": switches,
        "relaxed_s": t1 - t0,
        "switched_s": t2 - t1,
    }


def regimes_line(r: dict) -> str:
    """The line of a problem with regimes: its switches and their distance to the
    published times ("n/a" when the counts differ: no distance to give)."""
    err = r["switch_time_error"]
    return (
        f"{'':44s} autonomous regimes: {r['regime_switches']} switches, switch-time "
        f"error {'n/a' if err is None else f'{err:.2g}'}"
    )


def main(argv: list[str]) -> int:
    paths = [p for p in example_paths() if not argv or p.stem in argv]
    print(
        f"{'problem':44s} {'N':>4s} {'published':>11s} {'relaxed':>11s} {'rel.err':>8s}"
        f" {'switched':>11s} {'switches':>8s} {'time':>6s}"
    )
    for path in paths:
        r = run(load_problem(path))
        print(
            f"{r['name']:44s} {r['N']:4d} {r['published_relaxed']:11.6g} {r['relaxed']:11.7g}"
            f" {r['rel_error']:8.1e} {r['switched']:11.7g} {r['switches']:8d}"
            f" {r['relaxed_s'] + r['switched_s']:5.2f}s"
        )
        if r["regime_switches"] is not None:
            print(regimes_line(r))
        if r["published_integer"] is not None:
            print(f"{'':44s} published integer value: {r['published_integer']:.7g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
