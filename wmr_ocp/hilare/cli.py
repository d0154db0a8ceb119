"""The ``wmr-ocp`` command line.

Sub-commands:

* ``simulate``: an open-loop run of the exact hybrid plant under a fixed mode and torques;
* ``solve``: the open-loop embedded problem (ESOCP) of a scenario, on a chosen solver;
* ``run``: hybrid MPC (shrinking horizon) in closed loop against the exact plant;
* ``study``: a declared study (``studies/*.toml``), in parallel and resumable.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from wmr_ocp import interrupts
from wmr_ocp.errors import ConfigError, FaultError, WmrOcpError
from wmr_ocp.hilare.cli_args import (
    build_parser,
    finite_flag,
    out_dir_flag,
    positive_int_flag,
    regime_flags,
    rounding_flags,
    run_flags,
    run_solver,
    seconds_text,
    solver_for,
    start_flags,
    start_printer,
    status_text,
    switch_text,
    workers_flag,
)
from wmr_ocp.hilare.cli_problem import late_steps_fail, run_problem_file, solve_problem_file
from wmr_ocp.hilare.cli_study import study_command
from wmr_ocp.hilare.config import load_scenario
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.limits import intervals_problem, samples_problem
from wmr_ocp.outdir import Figures, output_folder, write_csv, write_text
from wmr_ocp.switched.files.problemfile import is_problem_file
from wmr_ocp.timings import Timings


def _cmd_simulate(args: argparse.Namespace) -> int:
    from wmr_ocp.hilare.plant import PlantOptions, constant, simulate
    from wmr_ocp.hilare.plots import plot_simulation
    from wmr_ocp.switched.results.plots import figure_path, save_figure

    if is_problem_file(args.scenario):
        raise WmrOcpError(
            f"simulate runs the robot's exact plant from a scenario file (.toml), got the "
            f"problem file {args.scenario}; a problem file's plant runs in 'wmr-ocp run FILE.py'"
        )
    sc = load_scenario(args.scenario)
    u_max = sc.robot.u_max
    for flag, u in (("--u1", args.u1), ("--u2", args.u2)):
        finite_flag(flag, u, " [N m]")
        if abs(u) > u_max:  # the drive saturates: the plant would run another torque
            raise WmrOcpError(
                f"{flag} must be within the torque limit [-{u_max:g}, {u_max:g}] N m "
                f"(the robot file's robot.u_max), got {u:g}"
            )
    duration = sc.T if args.duration is None else args.duration
    if not (duration > 0 and math.isfinite(duration)):
        raise WmrOcpError(f"--duration must be > 0 and finite [s], got {duration}")
    if not (0 < args.sample_dt <= 0.01):  # also false for NaN
        raise WmrOcpError(f"--sample-dt must be in (0, 0.01] s, got {args.sample_dt}")
    if problem := samples_problem(duration, args.sample_dt):
        raise WmrOcpError(
            f"--duration and --sample-dt: {problem}; use a shorter --duration or a larger "
            "--sample-dt"
        )
    out = out_dir_flag(args.out, f"out/{sc.name}-simulate")
    with output_folder(out, "wmr-ocp simulate"):
        t0 = time.perf_counter()
        res = simulate(
            sc.robot,
            sc.plant_friction,
            sc.z0,
            constant(args.mode, args.u1, args.u2, duration),
            PlantOptions(sample_dt=args.sample_dt),
        )
        wall = time.perf_counter() - t0
        if not args.no_plot:
            fig, _ = plot_simulation(
                res.to_frame(),
                res.events_frame(),
                sc.plant_friction,
                title=f"{sc.name}: open loop, mode {args.mode}, u = ({args.u1:g}, {args.u2:g}) N m",
            )
            save_figure(fig, figure_path(out, "simulation", args.format))
        extra = {"scenario": sc.name, "mode": args.mode, "u1": args.u1, "u2": args.u2}
        res.save(out, extra | {"duration": duration, "wall_time_s": wall})
    print(f"simulated {duration:g} s of {sc.name} in {wall:.3f} s wall; wrote {out}/")
    for e in res.events:
        print(f"  t = {e.t:9.6f} s  wheel {e.wheel}: {e.from_} -> {e.to}")
    for e in res.surface_events:
        print(f"  t = {e.t:9.6f} s  surface: {e.from_} -> {e.to}")
    led = res.energy
    print(
        f"  energy spent {sum(led.spent):.4g} J, recovered {sum(led.recovered):.4g} J, "
        f"friction loss {led.friction_loss:.4g} J (balance residual {led.residual:.2e} J)"
    )
    return 0


def _cmd_solve(args: argparse.Namespace) -> int:
    from wmr_ocp.switched.model.discretize import SCHEMES

    positive_int_flag("--N", args.N)
    if args.N is not None and (problem := intervals_problem(args.N)):
        raise WmrOcpError(f"--N {problem}")
    if args.scheme is not None and args.scheme not in SCHEMES:
        raise WmrOcpError(f"--scheme {args.scheme!r} is unknown; allowed: {', '.join(SCHEMES)}")
    strategy = start_flags(args, open_loop=True)
    workers_flag(args.workers)
    args.rounding = rounding_flags(args, is_problem_file(args.scenario))
    args.regime_changes = regime_flags(args, is_problem_file(args.scenario))
    if is_problem_file(args.scenario):
        return solve_problem_file(args, strategy)
    return _solve_scenario(args, strategy)


def _solve_scenario(args: argparse.Namespace, strategy) -> int:

    sc = load_scenario(args.scenario)
    cfg = solver_for(args)
    formulation = args.formulation or sc.formulation
    if args.integer and formulation != "hard":
        raise WmrOcpError("--integer solves the hard state equations; drop --formulation penalty")
    out = out_dir_flag(args.out, f"out/{sc.name}-solve")
    with output_folder(out, "wmr-ocp solve"):
        return _solve_into(args, strategy, sc, cfg, formulation, out)


def _solve_into(args, strategy, sc, cfg, formulation, out) -> int:
    timings = args.timings
    with timings.part("imports (model, solver, tables)"):
        import functools

        from wmr_ocp.hilare.controller import build_wmr_model, solution_table
        from wmr_ocp.switched.files.commands import solve_model
        from wmr_ocp.switched.model.discretize import discretization
        from wmr_ocp.switched.results.solution import Solution

    t0 = time.perf_counter()
    m = build_wmr_model(sc, N=args.N, scheme=args.scheme)
    disc = discretization(m)
    build_s = time.perf_counter() - t0
    timings.add(f"build (N = {disc.N})", build_s)
    many = strategy.kind == "multistart" and strategy.starts > 1
    workers = args.workers or (min(2, os.cpu_count() or 1) if many else 1)
    kind = "mixed-integer" if args.integer else f"{formulation}, start {strategy}"
    print(f"solving {sc.name} (N = {disc.N}, {disc.scheme}, {kind}) with {cfg.name} ...")
    prefetch = prefetch_imports(figures=not args.no_plot)
    t0 = time.perf_counter()
    res, stages, part = solve_model(
        m,
        cfg,
        integer=args.integer,
        formulation=formulation,
        penalty_weights=sc.c4,
        strategy=strategy,
        rebuild=functools.partial(build_wmr_model, sc, scheme=disc.scheme),
        workers=workers,
        on_start=None if args.quiet else start_printer(disc.N),
    )
    solve_parts(timings, time.perf_counter() - t0, res, part.get("starts", []), workers)
    prefetch.join()
    with timings.part("metrics and tables"):
        sol = Solution.of_solve(m, res)  # once: metrics and table
        res.metrics = sol.metrics
        df = solution_table(m, sc, sol)
    summary = res.to_dict() | {
        "scenario": sc.name,
        "N": disc.N,
        "scheme": disc.scheme,
        "formulation": formulation,
        "build_s": build_s,
        "wall_time_s": res.wall_time_s,
        "stages": [s.to_dict() for s in stages],
        **part,
    }
    with timings.part("files (solution.csv, summary.json)"):
        write_csv(out / "solution.csv", df)
        write_text(out / "summary.json", dumps_json(summary) + "\n")  # the solve finished
    figures = Figures()  # after the data: a figure that cannot be written loses nothing
    if not args.no_plot:
        with timings.part(f"figures (plan.{args.format})"):
            from wmr_ocp.hilare.plots import plot_plan
            from wmr_ocp.switched.results.plots import figure_path, save_figure

            title = (
                f"{sc.name}: planned solution ({cfg.name}, {kind}, N = {disc.N}, "
                f"{disc.scheme}); J = {res.objective:.5g}"
            )
            figures.write(
                figure_path(out, "plan", args.format),
                lambda p: save_figure(plot_plan(df, sc.controller.friction, title=title)[0], p),
            )
    figures.check(f"summary.json and solution.csv are in {out}/")
    if not args.quiet:  # before the last line, which scripts read
        print(timings.report())
    print(
        f"{status_text(res)}: objective {res.objective:.6g}, terminal error "
        f"{res.metrics['terminal_error']:.4f}, max defect {res.metrics['max_defect']:.2e}, "
        f"bang-bang share {res.metrics['bang_bang_fraction']:.3f}, {res.wall_time_s:.2f} s; "
        f"wrote {out}/"
    )
    return 0 if res.success else 1


def _import_for_files(figures: bool) -> None:
    import pandas  # noqa: F401 (imported for later: the tables)

    if figures:
        import wmr_ocp.hilare.plots  # noqa: F401 (matplotlib, with the Agg backend)
        from wmr_ocp.switched.results.plots import pyplot

        pyplot()


def prefetch_imports(figures: bool):
    """Import pandas (and matplotlib) in a thread while the solver runs: IPOPT runs
    without the GIL, so on a second core the imports cost the command nothing (0.2-0.5 s
    otherwise, after the solve). The caller joins the thread before using them (the import
    lock would make it wait anyway)."""
    import threading

    thread = threading.Thread(target=_import_for_files, args=(figures,), daemon=True)
    thread.start()
    return thread


def solve_parts(timings, seconds: float, res, starts: list[dict], workers: int) -> None:
    """The solve's part of the timings: its whole wall time, the translation and compile
    in it (this process's), and each start."""
    timings.add("solve" + (f" ({workers} worker processes)" if workers > 1 else ""), seconds)
    prep = sum(s.get("prepare_s", 0.0) for s in starts) if starts else res.translate_s
    timings.add("translation and compile (in the starts)", prep, depth=1)
    for s in starts:
        at = "" if s["N"] == starts[-1]["N"] else f", N = {s['N']}"
        timings.add(f"start {s['index']} ({s['kind']}{at})", s["time_s"], depth=1)


def _cmd_run(args: argparse.Namespace) -> int:
    run_flags(args)
    start = start_flags(args, open_loop=False)
    if is_problem_file(args.scenario):
        return run_problem_file(args, start)
    if args.time == "abstract":
        raise WmrOcpError(
            f"{args.scenario}: a robot scenario's time is wall-clock seconds; --time is for "
            "problem files (drop --time abstract)"
        )
    sc = load_scenario(args.scenario)
    if sc.scheme != "midpoint":
        raise ConfigError(
            sc.source or args.scenario,
            "formulation.scheme",
            f"is {sc.scheme!r}; run (MPC) needs 'midpoint', whose intervals it switches off "
            "one by one (solve and study take every scheme)",
        )
    if args.N is not None:  # a faster (or slower) rate: h = T / N
        sc = sc.with_(N=args.N)
    cfg = run_solver(args, robot=True)  # real time where the solver allows it
    out = out_dir_flag(args.out, f"out/{sc.name}-run")
    with output_folder(out, "wmr-ocp run", inputs=[args.scenario]):
        return _run_into(args, sc, cfg, start, out)


def _run_into(args, sc, cfg, start, out) -> int:
    timings = args.timings
    with timings.part("imports (model, solver, plant, tables)"):
        from tqdm import tqdm

        from wmr_ocp.hilare.mpc import run_mpc, save_run

    bar = tqdm(
        total=sc.N if args.steps is None else min(args.steps, sc.N),
        unit="step",
        desc=f"{sc.name} MPC",
        disable=args.quiet,
    )
    # The first plan takes seconds before step 0 is counted: said, not a bar at 0.
    bar.set_postfix_str(f"first plan (start {start}) ...")

    def progress(row):
        # A step that met its tolerance or its budget is "ok": a real-time step's
        # "acceptable" is its normal end, not a warning.
        said = "ok" if row["normalized"] in ("optimal", "acceptable") else row["normalized"]
        bar.set_postfix_str(
            f"t={row['t']:.1f}s solve={row['solve_time_s']:.2f}s "
            f"{said}{' FALLBACK' if row['fallback'] else ''}"
            + (f" ({row['solve']})" if row["solve"] in ("rescued", "replanned") else "")
        )
        bar.update(1)
        args.kept = (
            f"kept {out}/steps.csv and {out}/trajectory.csv ({row['step'] + 1} steps, "
            f"the plant up to t = {row['t'] + sc.h:.2f} s at most: under the measured delay it "
            "stops where the next step is measured); the interrupted step was not applied"
        )

    t0 = time.perf_counter()
    try:
        run = run_mpc(
            sc,
            cfg,
            out_dir=out,
            # "stop after this many steps": more than N intervals runs them all, as for a
            # problem file (and as the bar counts).
            steps=args.steps if args.steps is None else min(args.steps, sc.N),
            on_step=progress,
            window=args.window,
            realization=args.realization,
            start=start,
            policy=args.mode,
            delay=args.delay,
            deadline=args.deadline,
            plan_cache="refresh" if args.fresh_plan else "use",
            max_switches=args.max_switches,
        )
    finally:  # closed before an error's line, which must be the last one
        bar.close()
    loop_s = time.perf_counter() - t0
    timings.add("build, backends", loop_s - run.wall_time_s)
    timings.add("closed loop", run.wall_time_s)
    cached = " (from the plan cache)" if run.plan_cached else ""
    timings.add(f"first plan, start {run.start_strategy}{cached}", run.initial_plan_s, depth=1)
    if not run.plan_cached:
        prep = sum(s.prepare_s for s in run.starts)
        timings.add("translation and compile (in the starts)", prep, depth=2)
        for s in run.starts:
            timings.add(f"start {s.index} ({s.kind})", s.time_s, depth=2)
    after = sum(r["solve_time_s"] for r in run.steps[1:])
    timings.add(f"solves of the {len(run.steps) - 1} steps after the first", after, depth=1)
    rest = run.wall_time_s - run.initial_plan_s - after
    timings.add("plant, logs (steps.csv, trajectory.csv)", rest, depth=1)
    # The data first, summary.json with them (the run finished); the figures after, so
    # that one that cannot be written loses nothing else.
    with timings.part("files (trajectory.csv, events.csv, summary.json)"):
        traj, ev, summary = save_run(run, sc, out)
    figures = Figures()
    if not args.no_plot or args.gif:
        with timings.part("figures (matplotlib included)"):
            from wmr_ocp.hilare.plots import animate_run, plot_closed_loop
            from wmr_ocp.switched.results.plots import figure_path, save_figure

            if not args.no_plot:
                title = f"{sc.name}: hybrid MPC against the exact plant"
                figures.write(
                    figure_path(out, "closed_loop", args.format),
                    lambda p: save_figure(
                        plot_closed_loop(traj, ev, sc.plant_friction, title=title)[0], p
                    ),
                )
            if args.gif:
                figures.write(
                    out / "closed_loop.gif",
                    lambda p: animate_run(traj, p, sc.plant_friction, L=sc.robot.L),
                )
    figures.check(f"the run's data and summary.json are in {out}/")
    if not args.quiet:  # before the last line, which scripts read
        print(timings.report())
    print(
        f"{sc.name}: final error {summary['final_error']:.4f}, position error "
        f"{summary['position_error']:.4f}, {summary['failed_steps']} failed steps, wall "
        f"{run.wall_time_s:.1f} s (median step {seconds_text(summary['median_step_s'])}, p95 "
        f"{seconds_text(summary['p95_step_s'])}, max after the first "
        f"{seconds_text(summary['max_step_after_first_s'])}, {summary['late_steps']} late)"
        + (
            f", {summary['rescued_steps']} rescued and {summary['replanned_steps']} replanned steps"
            if args.mode != "converged"
            else ""
        )
        + f", mode {summary['mode']}, delay {summary['delay']}, closed-loop cost "
        f"{summary['closed_loop_cost']:.1f}"
        + (
            f" (first plan {summary['plan_objective']:.1f}, ratio {summary['cost_ratio']:.4f})"
            if summary.get("cost_ratio") is not None
            else ""
        )
        + switch_text(summary)
        + f"; wrote {out}/"
    )
    if late_steps_fail(summary, args.strict_deadlines):
        return 1
    # Every step fell back (no plan was ever usable): the run is not a result.
    return 1 if summary["failed_steps"] == summary["steps"] else 0


COMMANDS = {"simulate": _cmd_simulate, "solve": _cmd_solve, "run": _cmd_run, "study": study_command}


def main(argv: list[str] | None = None, process_ends: bool = False) -> int:
    """Entry point of the ``wmr-ocp`` console script.

    Exit status: 0 done, 1 a solve that did not succeed (a closed loop of which every
    step fell back, a study of which every run failed) or a fault (a worker process died,
    the disk or the output folder failed: one line naming the path and what was kept),
    2 bad input (one line naming the file or flag and the key), 130 interrupted by SIGINT
    or SIGTERM (the message says what was kept; an interrupted solve is never stored or
    applied). ``process_ends``: the console script, whose process ends with the command
    (:func:`wmr_ocp.interrupts.handled`).
    """
    # First: without argv, this process is the command, and its time before this point
    # is the interpreter's start and the imports.
    timings = Timings(process=argv is None)
    args = build_parser().parse_args(argv)
    args.kept = "nothing was written"
    args.timings = timings
    with interrupts.handled(process_ends):
        try:
            return COMMANDS[args.command](args)
        except FaultError as exc:  # the input was fine: the same command may succeed
            print(f"wmr-ocp: error: {exc}", file=sys.stderr)
            return 1
        except WmrOcpError as exc:
            print(f"wmr-ocp: error: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:  # a fault of the disk or of a file outside our checks
            where = f"{exc.filename}: " if exc.filename else ""
            print(f"wmr-ocp: error: {where}{exc.strerror or exc}", file=sys.stderr)
            return 1
        except MemoryError:  # the machine's memory or the process's limit (ulimit -v)
            print(f"wmr-ocp: error: out of memory; {args.kept}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"wmr-ocp: interrupted; {args.kept}", file=sys.stderr)
            return 130
        except SystemError as exc:
            # A KeyboardInterrupt raised by the signal handler inside a SWIG call of
            # CasADi's comes out as a SystemError caused by it: still an interrupt.
            if not isinstance(exc.__cause__, KeyboardInterrupt):
                raise
            print(f"wmr-ocp: interrupted; {args.kept}", file=sys.stderr)
            return 130


if __name__ == "__main__":
    sys.exit(main())
