"""The parser of ``wmr-ocp``, the checks of its flags, and the parser's error format.

Every flag is checked before anything is built, solved or written, so that a bad value
ends in one line naming the flag (``main()`` prints it), never in a traceback mid-run.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
from pathlib import Path

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.config import MODES
from wmr_ocp.limits import MAX_STUDY_RUNS, intervals_problem, workers_problem
from wmr_ocp.outdir import FIGURE_FORMATS, broken_link


def finite_flag(flag: str, value: float, unit: str = "") -> float:
    """``value`` if it is a finite number (argparse's float() takes 'nan' and 'inf')."""
    if not math.isfinite(value):
        raise WmrOcpError(f"{flag} must be a finite number{unit}, got {value}")
    return value


def positive_int_flag(flag: str, value: int | None, what: str = "") -> None:
    if value is not None and value < 1:
        raise WmrOcpError(f"{flag} must be an integer >= 1{what}, got {value}")


def workers_flag(value: int | None) -> None:
    positive_int_flag("--workers", value)
    if value is not None and (problem := workers_problem(value)):
        raise WmrOcpError(f"--workers {problem}")


def start_flags(args: argparse.Namespace, *, open_loop: bool):
    """The parsed ``--start`` and ``--seed``, or an error naming the flag."""
    from wmr_ocp.switched.solving.starts import parse_start

    if args.seed < 0:
        raise WmrOcpError(f"--seed must be an integer >= 0, got {args.seed}")
    try:
        strategy = parse_start(args.start, seed=args.seed)
    except WmrOcpError as exc:
        raise WmrOcpError(f"--start: {exc}") from None
    if not open_loop and strategy.kind == "grid":
        raise WmrOcpError(
            f"--start {args.start!r} is for open-loop solves (solve, study); the first MPC "
            "step allows linear, penalty, multistart:K or auto[:K]"
        )
    return strategy


def regime_flags(args: argparse.Namespace, problem_file: bool) -> dict | None:
    """``--regimes`` and ``--eps`` checked; the changes to the declaration's
    ``Regimes`` (None: none asked)."""
    asked = {}
    if args.regimes is not None:
        asked["formulation"] = args.regimes
    if args.eps is not None:
        try:
            eps = tuple(float(x) for x in args.eps.split(","))
        except ValueError:
            raise WmrOcpError(
                f"--eps must be comma-separated numbers (0.1,0.01,0.001), got {args.eps!r}"
            ) from None
        if not all(math.isfinite(e) and e > 0 for e in eps) or any(
            b >= a for a, b in itertools.pairwise(eps)
        ):
            raise WmrOcpError(f"--eps must be decreasing numbers > 0, got {args.eps!r}")
        asked["eps"] = eps
    if asked and not problem_file:
        raise WmrOcpError(
            f"--{'regimes' if 'formulation' in asked else 'eps'} is for problem files with "
            "regimes (examples/filippov_*.py); the robot has none"
        )
    if asked and args.integer:
        raise WmrOcpError("--regimes and --eps are for the relaxed problem; drop --integer")
    return asked or None


def rounding_flags(args: argparse.Namespace, problem_file: bool) -> str:
    """``--rounding``, ``--max-switches``, ``--min-dwell``, ``--switch-times`` checked;
    the rounding (``sur`` by default)."""
    asked = [
        f
        for f, v in (
            ("--rounding", args.rounding),
            ("--max-switches", args.max_switches),
            ("--min-dwell", args.min_dwell),
            ("--switch-times", args.switch_times or None),
        )
        if v is not None
    ]
    if asked and not problem_file:
        raise WmrOcpError(
            f"{asked[0]} is for problem files (a switched schedule of the relaxed solution "
            "of examples/*.py); the robot's switched schedules are the study's"
        )
    if asked and args.integer:
        raise WmrOcpError(f"{asked[0]} rounds a relaxed solution; drop --integer")
    rounding = args.rounding or "sur"
    if (args.max_switches is not None or args.min_dwell is not None) and rounding != "cia":
        which = "--max-switches" if args.max_switches is not None else "--min-dwell"
        raise WmrOcpError(f"{which} needs --rounding cia (sum-up rounding has no limits)")
    if args.max_switches is not None and args.max_switches < 0:
        raise WmrOcpError(f"--max-switches must be an integer >= 0, got {args.max_switches}")
    if args.min_dwell is not None and not (math.isfinite(args.min_dwell) and args.min_dwell > 0):
        raise WmrOcpError(
            f"--min-dwell must be a finite number of seconds > 0, got {args.min_dwell}"
        )
    return rounding


def run_flags(args: argparse.Namespace) -> None:
    """The flags of ``run`` that need no file: counts, the deadline."""
    positive_int_flag("--steps", args.steps, " (MPC steps)")
    positive_int_flag("--window", args.window, " (intervals)")
    positive_int_flag("--N", args.N)
    if args.N is not None and (problem := intervals_problem(args.N)):
        raise WmrOcpError(f"--N {problem}")
    if args.deadline is not None and not (math.isfinite(args.deadline) and args.deadline > 0):
        raise WmrOcpError(f"--deadline must be a finite number of seconds > 0, got {args.deadline}")
    if args.max_switches is not None:
        if args.realization != "cia":
            raise WmrOcpError(
                f"--max-switches needs --realization cia (the switch budget of its rounding; "
                f"--realization {args.realization} has none)"
            )
        if args.max_switches < 0:
            raise WmrOcpError(
                f"--max-switches must be an integer >= 0 (switches in the run), got "
                f"{args.max_switches}"
            )


def seconds_text(x: float | None) -> str:
    """``"0.012 s"``, or ``"none"`` for a figure a run does not have (the steps after the
    first of a one-step run): a 0.000 would read as a measured time."""
    return "none" if x is None else f"{x:.3f} s"


def switch_text(summary: dict) -> str:
    """``", 3 switches applied (at most 4)"`` for a run with the realization ``cia``."""
    if summary.get("realization") != "cia":
        return ""
    limit = summary.get("max_switches")
    return f", {summary['applied_switches']} switches applied" + (
        "" if limit is None else f" (at most {limit})"
    )


ROBOT_MODE, ROBOT_DELAY = "rti", "measured"
"""``run``'s defaults on the robot (a scenario file) where the solver has a real-time mode
(``ipopt``, ``sqp``): the real-time iteration under the measured, compensated delay. It
met issue 20's bars on cases 1-3 (every step within 25 ms, none late, the closed-loop cost
within 2 % and the position error within 15 % of the converged ideal loop's;
benchmarks/README.md). A problem file keeps ``budget`` and no delay: its time need not be
seconds, and a compute time in seconds would be another system's delay."""


def run_solver(args: argparse.Namespace, robot: bool = False):
    """The solver of ``run`` (warm-started): an NLP solver, checked against ``--mode``;
    ``--mode`` and ``--delay`` given their defaults (``robot``: :data:`ROBOT_MODE` and
    :data:`ROBOT_DELAY` where the solver has the real-time modes)."""
    from wmr_ocp.switched.backends import solver_config
    from wmr_ocp.switched.backends.registry import MINLP_SOLVERS

    solver_flag(args.solver)
    cfg = solver_config(args.solver, warm_start=True)
    if cfg.name in MINLP_SOLVERS:
        raise WmrOcpError(
            f"--solver {cfg.name} is a mixed-integer solver; the closed loop solves the "
            "embedded problem at every step: use an NLP solver (ipopt, sqp, ...)"
        )
    args.mode = mode_flag(args.mode, cfg, robot)
    if getattr(args, "delay", "none") is None:
        real_time = args.mode != "converged"
        args.delay = ROBOT_DELAY if robot and real_time else "none"
    return cfg


def mode_flag(mode: str | None, cfg, robot: bool = False) -> str:
    """``--mode`` checked against the solver (the step policy), or its default: where the
    solver has the real-time modes (``ipopt``, ``sqp``) :data:`ROBOT_MODE` on the robot,
    ``budget`` for a problem file; else ``converged``."""
    from wmr_ocp.switched.loop import check_policy, default_policy

    if mode is None:
        mode = default_policy(cfg)
        if robot and mode != "converged":
            mode = ROBOT_MODE
    try:
        check_policy(mode, cfg)
    except WmrOcpError as exc:
        raise WmrOcpError(f"--mode {mode}: {exc}") from None
    return mode


def solver_flag(text: str) -> None:
    """A registry name or a ``.toml`` file (a missing file is named by the reader)."""
    from wmr_ocp.switched.backends.registry import REGISTRY

    if text not in REGISTRY and not text.endswith(".toml"):
        raise WmrOcpError(
            f"--solver must be a registry name ({', '.join(REGISTRY)}) or a solver file "
            f"such as solvers_cfg/ipopt.toml, got {text!r}"
        )


def out_dir_flag(given: str | None, default: str) -> Path:
    """The output folder of ``--out`` (or its default), checked before anything runs.

    It may exist as a folder; neither it nor any folder above it may be an existing file
    or a symbolic link that leads nowhere (dangling, or in a loop): ``mkdir`` would fail
    with FileExistsError after the work is done.
    """
    if given is not None and not given.strip():
        raise WmrOcpError("--out must name a folder, got an empty name")
    out = Path(given or default)
    which = "--out" if given else f"the default output folder {out} (choose one with --out)"
    try:
        return _checked_out(out, given, which)
    except OSError as exc:  # a name too long for the file system, a loop of links, ...
        raise WmrOcpError(f"{which} cannot be used: {exc.strerror or exc}: {out}") from None


def _checked_out(out: Path, given, which: str) -> Path:
    for p in (out, *out.parents):
        if problem := broken_link(p):
            raise WmrOcpError(
                f"{which} cannot be made: {problem}; remove the link or give another --out"
            )
        if p.exists() and not p.is_dir():
            if given:
                raise WmrOcpError(f"--out must name a folder, but {p} is an existing file")
            raise WmrOcpError(f"{which} cannot be made: {p} is an existing file")
        if p.exists():  # the nearest existing folder: the rest is made in it
            if not os.access(p, os.W_OK | os.X_OK):
                raise WmrOcpError(f"{which} cannot be written: no permission in {p}")
            break
    return out


def add_start_arguments(p: argparse.ArgumentParser, parallel: bool) -> None:
    from wmr_ocp.switched.solving.starts import DEFAULT_START

    p.add_argument(
        "--start",
        default=DEFAULT_START,
        help="start strategy of the cold solve: linear, penalty, grid[:L], multistart:K, "
        f"auto[:K] (default {DEFAULT_START})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    if parallel:
        p.add_argument(
            "--workers",
            type=int,
            default=None,
            help="processes for the starts of a multistart (default: up to 2 CPUs)",
        )


def add_format_argument(p: argparse.ArgumentParser) -> None:
    """``--format``: the file format of the figures a command writes."""
    p.add_argument(
        "--format",
        choices=FIGURE_FORMATS,
        default="png",
        help="file format of the figures (default png): plan.pdf, closed_loop.svg, ...",
    )


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, like every other error of wmr-ocp.

    argparse prints the usage and then ``<prog>: error: ...``; scripts that read the
    first line of stderr would see the usage only. The usage stays one ``--help`` away.
    """

    def error(self, message: str):
        self.exit(2, f"wmr-ocp: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wmr-ocp``.

    Returns
    -------
    argparse.ArgumentParser
        The parser; its errors exit with status 2 after one line on stderr.
    """
    parser = Parser(
        prog="wmr-ocp",
        description="Hybrid optimal control by embedding (Pyomo DAE) of a switched problem: "
        "the Hilare robot's scenarios (models/*.toml) or any problem declared in a problem "
        "file (a .py file with problem() and META, as in examples/).",
    )
    from wmr_ocp import __version__

    parser.add_argument("--version", action="version", version=f"wmr-ocp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="open-loop run of the robot's exact hybrid plant")
    sim.add_argument("scenario", help="scenario file, e.g. models/case1.toml")
    sim.add_argument("--mode", choices=MODES, default="pp", help="controlled mode (default pp)")
    sim.add_argument(
        "--u1", type=float, default=0.0, help="torque of wheel 1 when it propels [N m]"
    )
    sim.add_argument(
        "--u2", type=float, default=0.0, help="torque of wheel 2 when it propels [N m]"
    )
    sim.add_argument(
        "--duration", type=float, default=None, help="seconds (default: the scenario's T)"
    )
    sim.add_argument("--sample-dt", type=float, default=0.01, help="sample spacing [s] (<= 0.01)")
    sim.add_argument("--out", default=None, help="output folder (default out/<scenario>-simulate)")
    sim.add_argument("--no-plot", action="store_true", help="skip the figure")
    add_format_argument(sim)

    sol = sub.add_parser("solve", help="solve the open-loop embedded (or mixed-integer) problem")
    sol.add_argument(
        "scenario", help="scenario file (models/case1.toml) or problem file (examples/*.py)"
    )
    sol.add_argument(
        "--solver",
        default="ipopt",
        help="registry name (ipopt, pounce; with --integer bonmin, bonmin_oa, scip, mindtpy) "
        "or a solvers_cfg/*.toml file",
    )
    sol.add_argument(
        "--integer",
        action="store_true",
        help="solve the mixed-integer problem (alpha in {0, 1}) with an MINLP solver",
    )
    sol.add_argument(
        "--relaxed",
        action="store_true",
        help="give an MINLP solver the relaxed problem (alpha in [0, 1]) on purpose",
    )
    sol.add_argument("--time-limit", type=float, default=None, help="solver time limit [s]")
    sol.add_argument(
        "--formulation",
        choices=("hard", "penalty"),
        default=None,
        help="state equations as constraints or penalty continuation (default: the scenario's)",
    )
    sol.add_argument("--scheme", default=None, help="discretization scheme (default: scenario's)")
    sol.add_argument(
        "--N", type=int, default=None, help="number of intervals (default: scenario's)"
    )
    add_start_arguments(sol, parallel=True)
    sol.add_argument("--out", default=None, help="output folder (default out/<scenario>-solve)")
    sol.add_argument(
        "--rounding",
        choices=("sur", "cia"),
        default=None,
        help="how a problem file's relaxed solution becomes a switched schedule: sum-up "
        "rounding (sur, the default) or combinatorial integral approximation (cia, with "
        "--max-switches and --min-dwell)",
    )
    sol.add_argument(
        "--max-switches", type=int, default=None, help="cia: at most this many switches"
    )
    sol.add_argument(
        "--min-dwell", type=float, default=None, help="cia: minimum time in a mode [s]"
    )
    sol.add_argument(
        "--switch-times",
        action="store_true",
        help="also optimize the switching times of the schedule's mode sequence",
    )
    sol.add_argument(
        "--regimes",
        choices=("exact", "smoothing", "complementarity"),
        default=None,
        help="a problem file with regimes: how the NLP selects the regime (default: the "
        "declaration's Regimes.formulation)",
    )
    sol.add_argument(
        "--eps",
        default=None,
        help="a problem file with regimes: the widths of the eps continuation, decreasing, "
        "comma-separated (0.1,0.01,0.001; default: the declaration's Regimes.eps)",
    )
    sol.add_argument("--no-plot", action="store_true", help="skip the figure")
    add_format_argument(sol)
    sol.add_argument(
        "--quiet", action="store_true", help="no line per start, no table of where the time went"
    )

    run = sub.add_parser(
        "run",
        help="hybrid MPC in closed loop: a scenario against the robot's exact plant, a "
        "problem file against its own vector field",
    )
    run.add_argument(
        "scenario",
        help="scenario file (models/case1.toml), or a problem file (examples/*.py): then the "
        "plant integrates the problem's own vector field",
    )
    run.add_argument("--solver", default="ipopt", help="registry name or solvers_cfg/*.toml")
    run.add_argument("--steps", type=int, default=None, help="stop after this many steps")
    run.add_argument(
        "--mode",
        choices=("budget", "rti", "converged"),
        default=None,
        help="after a converged first plan: rti, one SQP iteration per step (the robot's "
        "default with ipopt and sqp); budget, at most 15 warm-started iterations of --solver "
        "per step (a problem file's default with ipopt and sqp); converged, every step to "
        "convergence (the default with other solvers)",
    )
    run.add_argument(
        "--delay",
        choices=("none", "measured", "one-step"),
        default=None,
        help="how a step's compute time reaches the plant: measured (the previous control "
        "runs for the step's compute time; each step measured ahead of its sample instant "
        "by the expected time and solved from the state predicted there; the robot's "
        "default in a real-time mode), none (the ideal; a problem file's default), "
        "one-step (each step plans one sample ahead and its control is applied at the "
        "next sample)",
    )
    run.add_argument(
        "--deadline",
        type=float,
        default=None,
        help="the longest compute time of a step after the first [s] (default: the "
        "sample); a step that misses it applies the previous plan and is marked late",
    )
    run.add_argument(
        "--time",
        choices=("abstract", "seconds"),
        default=None,
        help="a problem file's time: abstract units (no deadlines, no late steps) or "
        "wall-clock seconds (real time; default: the file's META['time'], else abstract; "
        "a robot scenario's time is seconds)",
    )
    run.add_argument(
        "--strict-deadlines",
        action="store_true",
        help="fail (exit 1) if a step was late (real time only)",
    )
    run.add_argument(
        "--N", type=int, default=None, help="number of intervals (default: the file's)"
    )
    run.add_argument("--out", default=None, help="output folder (default out/<scenario>-run)")
    run.add_argument(
        "--window",
        type=int,
        default=None,
        help="receding window of this many intervals (default: shrink to T)",
    )
    run.add_argument(
        "--realization",
        choices=("duty_cycle", "sur", "cia"),
        default="duty_cycle",
        help="how fractional mode weights reach the plant: duty_cycle (one sub-interval "
        "per mode, the default), sur (sum-up rounding over the steps) or cia (CIA of the "
        "whole horizon at every step, with --max-switches)",
    )
    run.add_argument(
        "--max-switches",
        type=int,
        default=None,
        help="cia: at most this many switches of the applied mode over the run",
    )
    add_start_arguments(run, parallel=False)
    run.add_argument(
        "--fresh-plan",
        action="store_true",
        help="solve the first plan even if the plan cache holds one of the same model, "
        "data, start strategy and solver (and store the new one)",
    )
    run.add_argument("--gif", action="store_true", help="also write an animation (GIF)")
    run.add_argument(
        "--quiet", action="store_true", help="no progress bar, no table of where the time went"
    )
    run.add_argument("--no-plot", action="store_true", help="skip the figures")
    add_format_argument(run)

    stu = sub.add_parser(
        "study",
        help="run a study of a scenario or a problem file (studies/*.toml), parallel and resumable",
    )
    stu.add_argument("study", help="study file, e.g. studies/minlp_vs_embedding.toml")
    stu.add_argument("--out", default=None, help="output folder (default out/<study>)")
    stu.add_argument(
        "--workers", type=int, default=None, help="parallel runs (default: up to 2 CPUs)"
    )
    stu.add_argument(
        "--executor",
        choices=("processes", "dask", "serial"),
        default="processes",
        help="local process pool (default), a Dask cluster, or in this process",
    )
    stu.add_argument(
        "--address",
        default=None,
        help="Dask scheduler address (tcp://host:8786); without it a LocalCluster starts",
    )
    stu.add_argument(
        "--retry-failed", action="store_true", help="run again the stored runs that failed"
    )
    stu.add_argument("--no-report", action="store_true", help="skip the figures and report.md")
    add_format_argument(stu)
    stu.add_argument(
        "--yes",
        action="store_true",
        help=f"run a study of more than {MAX_STUDY_RUNS} runs (its size is said first)",
    )
    stu.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def solver_for(args: argparse.Namespace, warm: bool = False):
    """The solver configuration of ``--solver`` with ``--time-limit``, checked against
    ``--integer`` (an MINLP solver on the relaxed problem is an explicit choice)."""
    from wmr_ocp.switched.backends import solver_config
    from wmr_ocp.switched.backends.registry import MINLP_SOLVERS, TIME_LIMIT_OPTION

    solver_flag(args.solver)
    cfg = solver_config(args.solver, warm_start=warm or None)
    integer = getattr(args, "integer", False)
    if integer and getattr(args, "relaxed", False):
        raise WmrOcpError(
            "--integer (alpha in {0, 1}) and --relaxed (alpha in [0, 1]) contradict each "
            "other; give one of them"
        )
    if integer and cfg.name not in MINLP_SOLVERS:
        raise WmrOcpError(
            f"--integer solves the mixed-integer problem (alpha in {{0, 1}}): --solver must "
            f"be one of {', '.join(MINLP_SOLVERS)}, got {cfg.name!r}"
        )
    if not integer and cfg.name in MINLP_SOLVERS and not getattr(args, "relaxed", False):
        raise WmrOcpError(
            f"--solver {cfg.name} is a mixed-integer solver: add --integer for alpha in "
            "{0, 1}, or --relaxed to give it the relaxed problem (alpha in [0, 1]) on purpose"
        )
    limit = getattr(args, "time_limit", None)
    if limit is not None:
        if not (math.isfinite(limit) and limit > 0):
            raise WmrOcpError(f"--time-limit must be a finite number of seconds > 0, got {limit}")
        cfg = solver_config(
            args.solver, {TIME_LIMIT_OPTION[cfg.name]: float(limit)}, warm_start=cfg.warm_start
        )
    return cfg


def status_text(res) -> str:
    """A solve's status for the last line: the solver's word, and for a failure its
    normalized status and why (a solver that says ``Solve_Succeeded`` of a point that
    violates the constraints is a failure too)."""
    get = res.get if isinstance(res, dict) else lambda k: getattr(res, k)
    if get("normalized") in ("optimal", "acceptable"):
        return str(get("status"))
    why = f": {get('message')}" if get("message") else ""
    return f"{get('status')} ({get('normalized')}{why})"


def start_printer(N: int):
    def show(rec):
        print(
            f"  start {rec.index} ({rec.kind}{'' if rec.seed is None else f', seed {rec.seed}'}"
            f"{'' if rec.N == N else f', N = {rec.N}'}): {rec.status}, objective "
            f"{rec.objective:.6g}, {rec.iterations} iterations, {rec.time_s:.2f} s",
            flush=True,
        )

    return show
