"""``wmr-ocp study FILE``: a declared study (``studies/*.toml``), in parallel and resumable.

The study's size is counted from its axes and said before its runs are listed (a study of
more than :data:`~wmr_ocp.limits.MAX_STUDY_RUNS` runs needs ``--yes``); what stands in the
way of its outputs is said before the first run; a file that cannot be written after the
runs (a full disk) is named in one line, exit status 1, and every finished run stays in
``results.sqlite``.
"""

from __future__ import annotations

import argparse
import os
import sys

from wmr_ocp.errors import UnwrittenFileError, WmrOcpError
from wmr_ocp.hilare.cli_args import out_dir_flag, workers_flag
from wmr_ocp.limits import duration_text, study_runs_problem


def study_command(args: argparse.Namespace) -> int:
    """``wmr-ocp study FILE``: the size first, then the runs, the table and the report."""
    from tqdm import tqdm

    from wmr_ocp.hilare.study import load_study, run_study, write_report
    from wmr_ocp.hilare.study.report import report_files
    from wmr_ocp.hilare.study.size import study_size
    from wmr_ocp.switched.backends.result import row_failed
    from wmr_ocp.switched.study.runner import STORE, TABLE, check_out_folder

    workers_flag(args.workers)
    if args.address is not None:
        from wmr_ocp.switched.study.runner import address_problem

        if problem := address_problem(args.address):
            raise WmrOcpError(f"--address {args.address!r}: {problem}")
    study = load_study(args.study)  # every error surfaces here, before any run
    out = out_dir_flag(args.out, f"out/{study.name}")
    workers = args.workers or min(2, os.cpu_count() or 1)
    # Counted from the axes: the runs themselves are listed only once this has passed.
    size = study_size(study)
    parallel = 1 if args.executor == "serial" else workers
    estimate = (
        f"roughly {duration_text(size.seconds / parallel)} on {parallel} "
        f"{'worker' if parallel == 1 else 'workers'}"
    )
    if not args.yes and (problem := study_runs_problem(size.runs, f"{estimate}, a rough guess")):
        raise WmrOcpError(f"{study.file}: {problem}")
    check_out_folder(out, files=() if args.no_report else report_files(args.format))
    print(
        f"study {study.name}: {size.runs} {'run' if size.runs == 1 else 'runs'} "
        f"({_axes(study, size.left_out)}); {estimate} (a rough guess from N, the start "
        "strategy and the MINLP time limits)",
        flush=True,
    )
    state = {"bar": None, "failed": 0}

    def start(todo, skipped):
        print(
            f"study {study.name}: {todo + skipped} runs, {skipped} already stored in "
            f"{out}/{STORE}, {todo} to run on {parallel} "
            f"{'worker' if parallel == 1 else 'workers'} ({args.executor})"
        )
        state["bar"] = tqdm(total=todo, unit="run", desc=study.name, disable=args.quiet)
        state["bar"].set_postfix_str(f"running {min(parallel, todo)}")

    def result(row, done, todo):
        state["failed"] += row_failed(row)
        bar = state["bar"]
        bar.set_postfix_str(
            f"running {min(parallel, todo - done)}, failed {state['failed']}; last: "
            f"{row['method']} N={row['N']} {row['status']} {row['wall_time_s'] or 0:.1f}s"
        )
        bar.update(1)

    def warn(message):
        print(f"wmr-ocp: warning: {message}", file=sys.stderr, flush=True)

    try:
        try:
            outcome = run_study(
                study,
                out,
                workers=workers,
                executor=args.executor,
                address=args.address,
                on_result=result,
                on_start=start,
                retry_failed=args.retry_failed,
                on_warning=warn,
            )
        finally:  # before any message: the bar's line ends first
            if state["bar"] is not None:
                state["bar"].close()
    except KeyboardInterrupt:
        print(
            f"wmr-ocp: interrupted; the finished runs are in {out}/{STORE} and are "
            "skipped when the study is started again",
            file=sys.stderr,
        )
        return 130
    unwritten = list(outcome.unwritten)
    report = None
    if not args.no_report:
        try:
            report = write_report(study, outcome.rows, out, fmt=args.format)
        except UnwrittenFileError as exc:
            unwritten.append(f"{exc.path} ({exc.reason})")
    table = out / TABLE
    wrote = [str(p) for p in (table, report) if p is not None and not _named(unwritten, p)]
    every_failed = bool(outcome.rows) and outcome.failed == len(outcome.rows)
    print(
        f"{study.name}: {outcome.executed} runs now, {outcome.skipped} stored before, "
        f"{outcome.failed} failed (not optimal or acceptable"
        f"{'; every run failed' if every_failed else ''}); {outcome.wall_time_s:.1f} s wall."
        + (f" Wrote {' and '.join(wrote)}" if wrote else "")
    )
    if unwritten:
        print(
            f"wmr-ocp: error: {_unwritten_line(unwritten, out, len(outcome.rows))}", file=sys.stderr
        )
        return 1
    # A comparison of solvers always has failing ones: only a study of which no run is
    # usable is a failed result.
    return 1 if every_failed else 0


def _axes(study, left_out: int) -> str:
    """How the count of runs comes about, in the study file's keys."""
    methods = len(study.methods)
    text = (
        f"the product of N: {len(study.N)}, schemes: {len(study.schemes)}, "
        f"state_equations: {len(study.state_equations)}, warm_start: "
        f"{len(study.warm_start)}, repetitions: {study.repetitions} and {methods} "
        f"{'method' if methods == 1 else 'methods'}"
    )
    return text + (f", less {left_out} above the methods' N_max" if left_out else "")


def _named(unwritten: list[str], path) -> bool:
    return any(u.startswith(f"{path} (") for u in unwritten)


def _unwritten_line(unwritten: list[str], out, stored: int) -> str:
    """One line for every file a study could not write: its table, report, logs."""
    from wmr_ocp.switched.study.runner import LOGS, STORE

    logs = str(out / LOGS) + os.sep
    log_failures = [u for u in unwritten if u.startswith(logs)]
    parts = [u for u in unwritten if not u.startswith(logs)]
    line_end = (
        ", and started again, the study writes its table and report from them without "
        "running them again"
        if parts
        else ""
    )
    if len(log_failures) == 1:
        parts += log_failures
    elif log_failures:
        parts.append(f"the logs of {len(log_failures)} runs (the first: {log_failures[0]})")
    return (
        f"could not write {' and '.join(parts)}; the {stored} finished runs are kept in "
        f"{out}/{STORE}{line_end}"
    )
