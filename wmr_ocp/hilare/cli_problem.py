"""``wmr-ocp solve FILE.py`` and ``wmr-ocp run FILE.py``: the command line of a problem
file (:mod:`wmr_ocp.switched.files.problemfile`; the work is in
:mod:`wmr_ocp.switched.files.commands`)."""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from pathlib import Path

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.cli_args import (
    out_dir_flag,
    run_solver,
    seconds_text,
    solver_for,
    start_printer,
    status_text,
    switch_text,
)
from wmr_ocp.outdir import output_folder
from wmr_ocp.switched.files.problemfile import load_problem
from wmr_ocp.switched.solving.switching import check_switch_times


def _num(x, status=None) -> str:
    # A failed solve is said with the solver's own status.
    if x is not None:
        return f"{x:.6g}"
    return "failed" if status is None else f"failed ({status})"


def solve_problem_file(args: argparse.Namespace, strategy) -> int:
    from wmr_ocp.switched.files.commands import solve_problem

    pf = load_problem(args.scenario)
    if args.regime_changes and pf.declaration().regimes is None:
        raise WmrOcpError(
            f"{args.scenario}: --regimes and --eps are for a declaration with regimes "
            "(SwitchedOCP.regimes); this one has none"
        )
    if args.switch_times:  # before any output: it would fail after the relaxed solve
        check_switch_times(pf.declaration())
    cfg = solver_for(args)
    out = out_dir_flag(args.out, f"out/{Path(args.scenario).stem}-solve")
    workers = args.workers or (min(2, os.cpu_count() or 1) if strategy.starts > 1 else 1)
    t_command = time.perf_counter()
    with output_folder(out, "wmr-ocp solve"):
        print(f"solving {pf.name} with {cfg.name} ({'integer' if args.integer else 'relaxed'}) ...")
        s = solve_problem(
            pf,
            cfg,
            out,
            N=args.N,
            scheme=args.scheme,
            formulation=args.formulation or "hard",
            strategy=strategy,
            workers=workers,
            integer=args.integer,
            plot=not args.no_plot,
            on_start=None if args.quiet else start_printer(args.N or pf.N),
            rounding=args.rounding,
            max_switches=args.max_switches,
            min_dwell=args.min_dwell,
            switch_times=args.switch_times,
            on_saved=functools.partial(setattr, args, "kept"),
            regimes=args.regime_changes,
            fmt=args.format,
        )
    if not args.quiet:  # before the last line, which scripts read
        print(_solve_timings(args.timings, s, time.perf_counter() - t_command).report())
    pub = s["published"]["integer" if args.integer else "relaxed"]
    said = f"{status_text(s)}: objective {s['objective']}"
    if pub is not None and "relative_error" in s:
        said += f" (published {pub:.6g}, relative error {s['relative_error']:.1e})"
    if "rounding" in s:
        r = s["rounding"]
        limit = "" if r["max_switches"] is None else f" (at most {r['max_switches']})"
        said += (
            f"; {'sum-up rounded' if r['method'] == 'sur' else 'CIA'}{limit}: "
            f"{_num(r['resolved_objective'], r['resolved_status'])}, {r['switches']} "
            f"switches, deviation {r['deviation']:.3g}"
        )
        if r["sto_objective"] is not None or r["sto_status"] is not None:
            said += f"; switching times optimized: {_num(r['sto_objective'], r['sto_status'])}"
            if s["scheme"] != "midpoint":
                # The switching-time problem always discretizes by the midpoint rule: its
                # value is not comparable with the schedule's on another scheme (it may
                # even look worse).
                said += f" (midpoint rule, not {s['scheme']})"
    better = s.get("switched_objective")
    if s.get("switched_by") and s.get("switched_success") and better < s["objective"]:
        # (a free final time: the schedule's switching times leave the grid, and may
        # leave a local optimum of the grid's solve far behind: F-8, 51 %)
        below = (s["objective"] - better) / abs(s["objective"])
        said += (
            f"; the switched schedule's {better:.6g} is {below:.1%} below the "
            f"{'integer' if args.integer else 'relaxed'} solve's value on the grid"
        )
        if pub is not None:
            said += f" (published {pub:.6g}, relative error {abs(better - pub) / abs(pub):.1e})"
    if "regimes" in s:
        said += "; " + _regimes_text(s["regimes"])
        if "warning" in s["regimes"]:
            print(f"wmr-ocp: warning: {s['regimes']['warning']}", file=sys.stderr, flush=True)
    print(f"{said}; wrote {out}/")
    if target_missed(s, pf.declaration().terminal):
        return 1
    if s.get("switched_success") is False:  # the switched schedule's own solve failed
        print(
            f"wmr-ocp: error: the switched schedule's solve failed ({s['switched_status']}); "
            f"the relaxed solution is in {out}/",
            file=sys.stderr,
            flush=True,
        )
        return 1
    return 0 if s["success"] else 1


def _regimes_text(reg: dict) -> str:
    """The regimes of a solve in a few words: formulation, widths, switches."""
    widths = reg["eps_schedule"]
    switches = ", ".join(f"{w['kind']} at {w['t']:.4g}" for w in reg["switches"]) or "none"
    said = f"regimes ({reg['formulation']}, eps {widths[0]:g} to {widths[-1]:g}): {switches}"
    exact = reg.get("exact")
    if exact is not None and exact["success"]:
        est = [w["error_estimate"] for w in reg["switches"] if w["error_estimate"] is not None]
        said += "; located exactly"
        if est:
            said += f", switch-time error estimate {max(est):.1e}"
        if exact["objective_error_estimate"] is not None:
            said += f", J error estimate {exact['objective_error_estimate']:.1e}"
    if reg.get("approximate"):
        said += f"; APPROXIMATE ({reg['approximate_why']})"
    if reg.get("switch_time_error") is not None:
        said += f" (published switch times within {reg['switch_time_error']:.1e})"
    return said


def run_problem_file(args: argparse.Namespace, start) -> int:
    from tqdm import tqdm

    from wmr_ocp.switched.files.commands import problem_plant, run_problem

    pf = load_problem(args.scenario)
    if args.gif:
        raise WmrOcpError(
            "--gif animates the robot's closed loop; a problem file's run writes "
            "closed_loop.png (drop --gif)"
        )
    cfg = run_solver(args)  # the same rules as for the robot
    out = out_dir_flag(args.out, f"out/{Path(args.scenario).stem}-run")
    plant = problem_plant(pf)  # a field it cannot evaluate is said before any output
    N = pf.N if args.N is None else args.N
    n = N if args.steps is None else min(args.steps, N)
    t_command = time.perf_counter()
    with output_folder(out, "wmr-ocp run", inputs=[args.scenario]):
        bars = []  # the bar starts with the first step: an error before it is one line alone

        def progress(row):
            if not bars:
                bars.append(tqdm(total=n, unit="step", desc=f"{pf.name} MPC", disable=args.quiet))
            bars[0].update(1)
            args.kept = f"kept {out}/steps.csv and {out}/trajectory.csv ({row['step'] + 1} steps)"

        try:
            s = run_problem(
                pf,
                cfg,
                out,
                N=N,
                steps=args.steps if args.steps is None else min(args.steps, N),
                window=args.window,
                realization=args.realization,
                strategy=start,
                policy=args.mode,
                delay=args.delay,
                deadline=args.deadline,
                time_base=args.time,
                plan_cache="refresh" if args.fresh_plan else "use",
                max_switches=args.max_switches,
                plot=not args.no_plot,
                on_step=progress,
                plant=plant,
                fmt=args.format,
            )
        finally:  # closed before an error's line, which must be the last one
            for bar in bars:
                bar.close()
    if not args.quiet:  # before the last line, which scripts read
        print(_run_timings(args.timings, s, time.perf_counter() - t_command).report())
    err = "" if s["final_error"] is None else f"final error {s['final_error']:.4g}, "
    print(
        f"{pf.name} ({s['mode']} steps): {err}{s['failed_steps']} failed steps, wall "
        f"{s['wall_time_s']:.1f} s (median step {seconds_text(s['median_step_s'])}, max after "
        f"the first {seconds_text(s['max_step_after_first_s'])}, {s['late_steps']} late), "
        f"{s['rescued_steps']} rescued and {s['replanned_steps']} replanned steps"
        f"{switch_text(s)}"
        + (
            f", {len(s['regime_events'])} regime events (final regime {s['final_regime']})"
            if "regime_events" in s
            else ""
        )
        + (
            f", closed-loop cost {s['closed_loop_cost']:.6g} (first plan {s['plan_objective']:.6g},"
            f" ratio {s['cost_ratio']:.4f})"
            if s.get("cost_ratio") is not None
            else ""
        )
        + f", {s['time_base']} time"
        + (f", final time {s['final_time']:.6g}" if "final_time" in s else "")
        + f"; wrote {out}/"
    )
    if late_steps_fail(s, args.strict_deadlines):
        return 1
    # (a closed loop's plant may miss a hard target its plans met: said, not failed)
    target_missed(s, pf.declaration().terminal, fail_hard=False)
    return 1 if s["failed_steps"] == s["steps"] else 0  # no step had a usable plan


def target_missed(s: dict, terminal: str, fail_hard: bool = True) -> bool:
    """Say that the target was missed (after the result line); True where that fails the
    command: a hard target the solution does not meet (``fail_hard``). A soft target is a
    penalty the optimum trades against the rest of the cost: missing it is said only."""
    if s.get("target_reached", True):
        return False
    hard = terminal == "hard"
    print(
        f"wmr-ocp: {'error' if hard and fail_hard else 'warning'}: the target is missed by "
        f"{s['target_error']:.3g} ("
        + (
            "a hard target: the solution does not meet it"
            if hard
            else "a soft terminal penalty: raise terminal_weight, or make it hard"
        )
        + ")",
        file=sys.stderr,
        flush=True,
    )
    return hard and fail_hard and s.get("success", True)


def late_steps_fail(s: dict, strict: bool) -> bool:
    """Say that steps were late (each applied the plan before it: a real-time run that
    fell behind), after the result line; True if ``--strict-deadlines`` makes that a
    failure."""
    if not s["late_steps"]:
        return False
    print(
        f"wmr-ocp: {'error' if strict else 'warning'}: {s['late_steps']} of {s['steps']} "
        "steps were late (their compute time was above the sample, in wall-clock seconds); "
        "each applied the plan before it",
        file=sys.stderr,
        flush=True,
    )
    return strict


def _solve_timings(timings, s: dict, total: float):
    """Where a problem file's solve went: the solve (translation and compile, the
    solver), the rest (build, rounding, switching times, exact switches, files)."""
    timings.add("solve", s["wall_time_s"])
    timings.add(
        "translation and compile", s.get("translate_s", 0.0) + s.get("compile_s", 0.0), depth=1
    )
    timings.add("solver", s.get("solve_s") or 0.0, depth=1)
    rounding = (s.get("rounding") or {}).get("time_s") or 0.0
    sto = (s.get("rounding") or {}).get("sto_time_s") or 0.0
    exact = ((s.get("regimes") or {}).get("exact") or {}).get("time_s") or 0.0
    for name, sec in (("exact switches", exact), ("rounding", rounding), ("switching times", sto)):
        if sec:
            timings.add(name, sec)
    timings.add(
        "build, re-solves, files and figures",
        max(total - s["wall_time_s"] - exact - rounding - sto, 0.0),
    )
    return timings


def _run_timings(timings, s: dict, total: float):
    """Where a problem file's closed loop went: the first plan, the steps after it, the
    plant and logs, and the rest (build, files, figures)."""
    timings.add("closed loop", s["wall_time_s"])
    timings.add(f"first plan, start {s['start_strategy']}", s["initial_plan_s"], depth=1)
    after = s["steps_after_first_s"]
    timings.add(f"solves of the {s['steps'] - 1} steps after the first", after, depth=1)
    rest = s["wall_time_s"] - s["initial_plan_s"] - after
    timings.add("plant, logs (steps.csv, trajectory.csv)", max(rest, 0.0), depth=1)
    timings.add("build, files and figures", max(total - s["wall_time_s"], 0.0))
    return timings
