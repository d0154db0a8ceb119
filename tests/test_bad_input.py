"""A corpus of malformed inputs: every one must end in one clear line, never a traceback.

Each case copies the shipped files (``models/``, ``solvers_cfg/``, ``studies/``) into a
temporary folder, breaks one thing in one file (or passes one bad flag), runs
``wmr_ocp.cli.main`` in this process and checks that

* the exit status is 2;
* stderr is exactly one line, ``wmr-ocp: error: ...``, that names the file and the key
  (or the flag) and says what is allowed;
* nothing was printed to stdout, nothing was written to the output folder, and no
  traceback appears anywhere.

Nothing here may build a model or start a solve or a simulation: every case must fail
while its input is validated. The fixture :func:`no_work` makes that a hard rule (the
entry points of real work raise), so the whole corpus runs in a few seconds.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from wmr_ocp.hilare import cli

ROOT = Path(__file__).resolve().parents[1]

HILARE = "models/hilare.toml"
CASE1 = "models/case1.toml"
CASE3 = "models/case3.toml"
IPOPT = "solvers_cfg/ipopt.toml"
IPOPT_WARM = "solvers_cfg/ipopt_warm.toml"
BONMIN = "solvers_cfg/bonmin.toml"
BONMIN_OA = "solvers_cfg/bonmin_oa.toml"
POUNCE = "solvers_cfg/pounce.toml"
SCIP = "solvers_cfg/scip.toml"
MINDTPY = "solvers_cfg/mindtpy.toml"
TABLE2 = "studies/minlp_vs_embedding.toml"
COMPARISON = "studies/solver_comparison.toml"

OUT = "{tmp}/out"
SIM = ("simulate", f"{{tmp}}/{CASE1}", "--no-plot", "--out", OUT)
SOLVE = ("solve", f"{{tmp}}/{CASE1}", "--no-plot", "--out", OUT)
RUN = ("run", f"{{tmp}}/{CASE1}", "--no-plot", "--quiet", "--out", OUT)
STUDY = ("study", f"{{tmp}}/{TABLE2}", "--out", OUT, "--executor", "serial", "--quiet")

EMBEDDED = '[[method]]\nname = "embedded"\nformulation = "embedded"\nsolver = "ipopt"\n'
PATCH = """
[[plant.friction.patches]]
name = "ice"
r1 = {r1}
r2 = {r2}
mu_s = {mu_s}
mu_d = {mu_d}
center = {center}
"""


@dataclass(frozen=True)
class Case:
    """One malformed input and what its error line must say."""

    argv: tuple[str, ...]
    file: str | None = None  # the file the line must name (relative to the copy)
    key: str | None = None  # the dotted key it must name
    flag: str | None = None  # or the flag
    words: tuple[str, ...] = ()  # what is allowed, or what is wrong
    edit: tuple | None = None  # (file, old text, new text[, count]): replace once by default
    # Paths to create first (relative): "a/b" a file, "a/b/" a folder, "a -> t" a symbolic
    # link to t (t as written, relative to the link's folder).
    setup: tuple[str, ...] = field(default=())


def _case(id_, argv, *, file=None, key=None, flag=None, words=(), edit=None, setup=()):
    return pytest.param(Case(tuple(argv), file, key, flag, tuple(words), edit, setup), id=id_)


def robot(id_, old, new, key, *words):
    """A broken robot file, read through the scenario that names it."""
    return _case(f"robot-{id_}", SIM, file=HILARE, key=key, words=words, edit=(HILARE, old, new))


def scenario(id_, old, new, key, *words, file=CASE1, argv=SIM):
    """A broken scenario file (case 1 unless ``file`` says otherwise)."""
    argv = tuple(a.replace(CASE1, file) for a in argv)
    return _case(f"scenario-{id_}", argv, file=file, key=key, words=words, edit=(file, old, new))


def solver(id_, file, old, new, key, *words, argv=SOLVE):
    """A broken solver file, passed as ``--solver <file>``."""
    argv = (*argv, "--solver", f"{{tmp}}/{file}")
    return _case(f"solver-{id_}", argv, file=file, key=key, words=words, edit=(file, old, new))


def option(id_, file, line, key, *words):
    """A solver file with one more option line in its [options] table."""
    return solver(id_, file, "[options]\n", f"[options]\n{line}\n", key, *words)


def study(id_, old, new, key, *words, file=TABLE2, names=None):
    """A broken study file (or a file it names: ``names``)."""
    argv = tuple(a.replace(TABLE2, file) for a in STUDY)
    target = names or file
    return _case(f"study-{id_}", argv, file=target, key=key, words=words, edit=(target, old, new))


def flag(id_, argv, name, *words, setup=()):
    """A bad command-line flag (the files are the shipped ones)."""
    return _case(f"cli-{id_}", argv, flag=name, words=words, setup=setup)


ROBOT_CASES = [
    robot("m_b-negative", "m_b = 1.0", "m_b = -1.0", "robot.m_b", "must be > 0"),
    robot("m_b-zero", "m_b = 1.0", "m_b = 0.0", "robot.m_b", "must be > 0"),
    robot("m_b-nan", "m_b = 1.0", "m_b = nan", "robot.m_b", "finite"),
    robot("m_b-inf", "m_b = 1.0", "m_b = inf", "robot.m_b", "finite"),
    robot("m_b-bool", "m_b = 1.0", "m_b = true", "robot.m_b", "must be a number"),
    robot("m_b-list", "m_b = 1.0", "m_b = [1.0]", "robot.m_b", "must be a number"),
    robot("m_w-string", "m_w = 0.5", 'm_w = "heavy"', "robot.m_w", "must be a number"),
    robot("m_w-minus-inf", "m_w = 0.5", "m_w = -inf", "robot.m_w", "finite"),
    robot("L-zero", "L = 1.0", "L = 0", "robot.L", "must be > 0"),
    robot("r-negative", "\nr = 4.0", "\nr = -4.0", "robot.r", "must be > 0"),
    robot("g-nan", "g = 9.8", "g = nan", "robot.g", "finite"),
    robot("g-missing", "g = 9.8", "gg = 9.8", "robot.g", "missing"),
    robot("K_b-negative", "K_b = 10.0", "K_b = -1.0", "robot.K_b", "must be >= 0"),
    robot("K_b-inf", "K_b = 10.0", "K_b = inf", "robot.K_b", "finite"),
    robot("u_max-zero", "u_max = 30.0", "u_max = 0.0", "robot.u_max", "must be > 0"),
    robot("u_max-nan", "u_max = 30.0", "u_max = nan", "robot.u_max", "finite"),
    robot("I_w-negative", "I_w = 4.0", "I_w = -4.0", "inertia.I_w", "must be > 0"),
    robot("I_v-zero", "I_v = 2.5", "I_v = 0", "inertia.I_v", "must be > 0"),
    robot("I_b-nan", "I_b = 0.6666666666666666", "I_b = nan", "inertia.I_b", "finite"),
    robot("mu_s-zero", "mu_s = 0.7", "mu_s = 0.0", "surface.mu_s", "must be > 0"),
    robot("mu_s-nan", "mu_s = 0.7", "mu_s = nan", "surface.mu_s", "finite"),
    robot("mu_d-equal-mu_s", "mu_d = 0.6", "mu_d = 0.7", "surface.mu_d", "must be < mu_s"),
    robot("mu_d-above-mu_s", "mu_d = 0.6", "mu_d = 0.9", "surface.mu_d", "must be < mu_s"),
    robot("mu_d-negative", "mu_d = 0.6", "mu_d = -0.1", "surface.mu_d", "must be >= 0"),
    robot("unknown-key", "K_b = 10.0", "K_b = 10.0\nKb = 3", "robot.Kb", "unknown key"),
    robot("unknown-top-key", "\n[robot]", 'colour = "red"\n\n[robot]', "colour", "unknown key"),
    robot("missing-table", "[inertia]", "[inertias]", "inertia", "missing"),
    robot(
        "description-number",
        'description = "Two',
        'description = 2\nd = "Two',
        "description",
        "must be a string",
    ),
    robot("m_b-huge-integer", "m_b = 1.0", f"m_b = {'9' * 400}", "robot.m_b", "finite"),
    robot("m_b-5000-digits", "m_b = 1.0", f"m_b = {'9' * 5000}", None, "not valid TOML"),
    robot("empty-file", None, "", "robot", "missing"),
    robot("not-toml", "m_b = 1.0", "m_b = 1.0.0", None, "not valid TOML"),
    robot("non-utf8", "# The Hilare robot", b"# The Hilare robot \xff\xfe", None, "not UTF-8"),
]

SCENARIO_CASES = [
    scenario("T-zero", "T = 8.0", "T = 0.0", "horizon.T", "must be > 0"),
    scenario("T-negative", "T = 8.0", "T = -1.0", "horizon.T", "must be > 0"),
    scenario("T-nan", "T = 8.0", "T = nan", "horizon.T", "finite"),
    scenario("T-inf", "T = 8.0", "T = inf", "horizon.T", "finite"),
    scenario("T-huge", "T = 8.0", "T = 1e9", "horizon.T", "at most 10000 s", "samples"),
    scenario("T-string", "T = 8.0", 'T = "8 s"', "horizon.T", "must be a number"),
    scenario("N-zero", "N = 80", "N = 0", "horizon.N", "must be >= 1"),
    scenario("N-negative", "N = 80", "N = -5", "horizon.N", "must be >= 1"),
    scenario("N-float", "N = 80", "N = 8.5", "horizon.N", "must be an integer"),
    scenario("N-bool", "N = 80", "N = true", "horizon.N", "must be an integer"),
    scenario("N-string", "N = 80", 'N = "80"', "horizon.N", "must be an integer"),
    scenario("N-huge", "N = 80", "N = 10000000", "horizon.N", "at most 5000", "GB", argv=SOLVE),
    scenario(
        "N-huge-integer", "N = 80", f"N = {'9' * 400}", "horizon.N", "at most 5000", argv=SOLVE
    ),
    scenario("N-too-large", "N = 80", "N = 5001", "horizon.N", "at most 5000", argv=SOLVE),
    scenario(
        "z0-short",
        "z0 = [0.0, 4.0, 1.0, 1.0, 2.0, 0.0, 0.5, 1.0]",
        "z0 = [0.0, 4.0]",
        "initial.z0",
        "must have 8 entries",
    ),
    scenario("z0-nan", "z0 = [0.0, 4.0,", "z0 = [nan, 4.0,", "initial.z0[0]", "finite"),
    scenario("z0-inf", "z0 = [0.0, 4.0,", "z0 = [0.0, inf,", "initial.z0[1]", "finite"),
    scenario("z0-string", "z0 = [0.0, 4.0,", 'z0 = ["0", 4.0,', "initial.z0[0]", "finite"),
    scenario(
        "z0-not-list",
        "z0 = [0.0, 4.0, 1.0, 1.0, 2.0, 0.0, 0.5, 1.0]",
        "z0 = 0.0",
        "initial.z0",
        "must be a list",
    ),
    scenario("z0-missing", "z0 = [", "zz = [", "initial.z0", "missing"),
    scenario(
        "z0-huge-integer",
        "z0 = [0.0, 4.0,",
        f"z0 = [{'9' * 400}, 4.0,",
        "initial.z0[0]",
        "beyond 1e308",
    ),
    scenario("z_f-nan", "z_f = [0.0,", "z_f = [-nan,", "target.z_f[0]", "finite"),
    scenario("free-unknown", "free = []", 'free = ["zz"]', "target.free", "allowed"),
    scenario("free-not-list", "free = []", 'free = "x"', "target.free", "list of strings"),
    scenario("c0-negative", "c0 = 1e3", "c0 = -1e3", "cost.c0", "must be >= 0"),
    scenario("c1-inf", "c1 = 1.0", "c1 = inf", "cost.c1", "finite"),
    scenario("c3-nan", "c3 = 1e3", "c3 = nan", "cost.c3", "finite"),
    scenario("cost-unknown", "c3 = 1e3", "c3 = 1e3\nc5 = 1.0", "cost.c5", "unknown key"),
    scenario(
        "c4-decreasing",
        "c4 = [1.0, 10.0, 100.0, 1000.0, 10000.0]",
        "c4 = [10.0, 1.0]",
        "formulation.c4",
        "strictly increasing",
    ),
    scenario(
        "c4-empty",
        "c4 = [1.0, 10.0, 100.0, 1000.0, 10000.0]",
        "c4 = []",
        "formulation.c4",
        "at least one",
    ),
    scenario("c4-nan", "c4 = [1.0, 10.0,", "c4 = [1.0, nan,", "formulation.c4[1]", "finite"),
    scenario("c4-zero", "c4 = [1.0, 10.0,", "c4 = [0.0, 10.0,", "formulation.c4[0]", "> 0"),
    scenario(
        "scheme-unknown", 'scheme = "midpoint"', 'scheme = "rk99"', "formulation.scheme", "allowed"
    ),
    scenario(
        "state-equations-unknown",
        'state_equations = "hard"',
        'state_equations = "soft"',
        "formulation.state_equations",
        "allowed",
    ),
    scenario(
        "friction_eps-zero",
        "friction_eps = 0.05",
        "friction_eps = 0.0",
        "controller.friction_eps",
        "must be > 0",
    ),
    scenario(
        "friction_eps-nan",
        "friction_eps = 0.05",
        "friction_eps = nan",
        "controller.friction_eps",
        "finite",
    ),
    scenario(
        "brake_eps-negative",
        "brake_eps = 1.0",
        "brake_eps = -1.0",
        "controller.brake_eps",
        "must be > 0",
    ),
    scenario(
        "patch_edge-inf", "patch_edge = 0.05", "patch_edge = inf", "controller.patch_edge", "finite"
    ),
    scenario(
        "controller-unknown",
        "friction_eps = 0.05",
        "friction_eps = 0.05\nfriction_epsilon = 1",
        "controller.friction_epsilon",
        "unknown key",
    ),
    scenario("horizon-missing", "[horizon]", "[horizont]", "horizon", "missing"),
    scenario("robot-missing", 'robot = "hilare.toml"', 'robot = "nope.toml"', "robot", "not found"),
    scenario("robot-number", 'robot = "hilare.toml"', "robot = 1", "robot", "must be a string"),
    scenario(
        "evaluate_at-unknown",
        'evaluate_at = "com"',
        'evaluate_at = "tyres"',
        "plant.friction.evaluate_at",
        "allowed",
    ),
    scenario("name-parent-path", 'name = "case1"', 'name = "../../x"', "name", "'/'"),
    scenario("name-separator", 'name = "case1"', 'name = "a/b"', "name", "'/'"),
    scenario("name-backslash", 'name = "case1"', 'name = "a\\\\b"', "name", "'\\'"),
    scenario("name-dot-dot", 'name = "case1"', 'name = ".."', "name", "'..'"),
    scenario("name-empty", 'name = "case1"', 'name = ""', "name", "non-empty"),
    scenario("name-control-char", 'name = "case1"', 'name = "a\\u0000b"', "name", "control"),
    scenario("name-number", 'name = "case1"', "name = 5", "name", "must be a string"),
    scenario("name-too-long", 'name = "case1"', f'name = "{"x" * 101}"', "name", "at most 100"),
    scenario("name-blank", 'name = "case1"', 'name = "   "', "name", "non-empty"),
    scenario("empty-file", None, "", "robot", "missing"),
    scenario(
        "plant-mu_d-equal",
        'evaluate_at = "com"',
        'evaluate_at = "com"\nmu_s = 0.5\nmu_d = 0.5',
        "plant.friction.mu_d",
        "must be < mu_s",
    ),
    scenario(
        "plant-mu_s-nan",
        'evaluate_at = "com"',
        'evaluate_at = "com"\nmu_s = nan',
        "plant.friction.mu_s",
        "finite",
    ),
    scenario(
        "plant-unknown",
        'evaluate_at = "com"',
        'evaluate_at = "com"\nmu = 0.5',
        "plant.friction.mu",
        "unknown key",
    ),
    scenario(
        "patch-r1-above-r2",
        'evaluate_at = "com"\n',
        'evaluate_at = "com"\n'
        + PATCH.format(r1=2.5, r2=2.0, mu_s=0.1, mu_d=0.01, center="[0.0, 0.0]"),
        "plant.friction.patches[0].r1",
        "must be < r2",
    ),
    scenario(
        "patch-mu_d-equal",
        'evaluate_at = "com"\n',
        'evaluate_at = "com"\n'
        + PATCH.format(r1=1.0, r2=2.0, mu_s=0.01, mu_d=0.01, center="[0.0, 0.0]"),
        "plant.friction.patches[0].mu_d",
        "must be < mu_s",
    ),
    scenario(
        "patch-center-nan",
        'evaluate_at = "com"\n',
        'evaluate_at = "com"\n'
        + PATCH.format(r1=1.0, r2=2.0, mu_s=0.1, mu_d=0.01, center="[nan, 0.0]"),
        "plant.friction.patches[0].center[0]",
        "finite",
    ),
    scenario(
        "patch-r2-inf",
        'evaluate_at = "com"\n',
        'evaluate_at = "com"\n'
        + PATCH.format(r1=1.0, r2="inf", mu_s=0.1, mu_d=0.01, center="[0.0, 0.0]"),
        "plant.friction.patches[0].r2",
        "finite",
    ),
    scenario(
        "patch-shape",
        'shape = "annulus"',
        'shape = "square"',
        "plant.friction.patches[0].shape",
        "allowed",
        file=CASE3,
    ),
    scenario(
        "patch-names-twice",
        'evaluate_at = "com"\n',
        'evaluate_at = "com"\n'
        + 2 * PATCH.format(r1=1.0, r2=2.0, mu_s=0.1, mu_d=0.01, center="[0.0, 0.0]"),
        "plant.friction.patches",
        "used twice",
    ),
    scenario(
        "detection-unknown-patch",
        'patch = "ice"',
        'patch = "snow"',
        "controller.detections[0].patch",
        "names no plant patch",
        file=CASE3,
    ),
    scenario(
        "detection-radius-zero",
        "radius = 2.8",
        "radius = 0.0",
        "controller.detections[0].radius",
        "must be > 0",
        file=CASE3,
    ),
    scenario(
        "detection-radius-nan",
        "radius = 2.8",
        "radius = nan",
        "controller.detections[0].radius",
        "finite",
        file=CASE3,
    ),
    scenario(
        "detection-mu_d-above",
        "mu_d = 0.01",
        "mu_d = 0.05",
        "controller.detections[0].mu_d",
        "must be < mu_s",
        file=CASE3,
    ),
    scenario("not-toml", "T = 8.0", "T = 8.0 s", None, "not valid TOML"),
    scenario("duplicate-key", "T = 8.0", "T = 8.0\nT = 9.0", None, "not valid TOML"),
    scenario(
        "non-utf8-comment",
        "# Case 1 of the paper",
        b"# Case 1 \xff of the paper",
        None,
        "not UTF-8",
    ),
    scenario("non-utf8-string", 'name = "case1"', b'name = "case\xe91"', None, "not UTF-8"),
]

SOLVER_CASES = [
    # IPOPT
    solver(
        "ipopt-max_iter-negative",
        IPOPT,
        "max_iter = 3000",
        "max_iter = -1",
        "options.max_iter",
        "an integer in [0, 2147483647]",
    ),
    solver(
        "ipopt-max_iter-float",
        IPOPT,
        "max_iter = 3000",
        "max_iter = 3.5",
        "options.max_iter",
        "an integer",
    ),
    solver(
        "ipopt-max_iter-int32",
        IPOPT,
        "max_iter = 3000",
        "max_iter = 10000000000",
        "options.max_iter",
        "2147483647",
    ),
    solver("ipopt-tol-negative", IPOPT, "tol = 1e-8", "tol = -1.0", "options.tol", "(0, inf)"),
    solver("ipopt-tol-zero", IPOPT, "tol = 1e-8", "tol = 0.0", "options.tol", "(0, inf)"),
    solver("ipopt-tol-nan", IPOPT, "tol = 1e-8", "tol = nan", "options.tol", "finite"),
    solver("ipopt-tol-inf", IPOPT, "tol = 1e-8", "tol = inf", "options.tol", "finite"),
    solver(
        "ipopt-tol-string", IPOPT, "tol = 1e-8", 'tol = "small"', "options.tol", "a finite number"
    ),
    solver("ipopt-tol-bool", IPOPT, "tol = 1e-8", "tol = true", "options.tol", "a finite number"),
    solver(
        "ipopt-print_level-13",
        IPOPT,
        "print_level = 0",
        "print_level = 13",
        "options.print_level",
        "[0, 12]",
    ),
    solver(
        "ipopt-print_level-negative",
        IPOPT,
        "print_level = 0",
        "print_level = -1",
        "options.print_level",
        "[0, 12]",
    ),
    option(
        "ipopt-mu_strategy",
        IPOPT,
        'mu_strategy = "bogus"',
        "options.mu_strategy",
        "'monotone', 'adaptive'",
    ),
    option(
        "ipopt-ma57",
        IPOPT,
        'linear_solver = "ma57"',
        "options.linear_solver",
        "'mumps'",
        "not built in",
    ),
    option("ipopt-pardiso", IPOPT, 'linear_solver = "pardiso"', "options.linear_solver", "'mumps'"),
    # A capped step is the loop's to ask for, never a solver file's (issue 18).
    option("ipopt-budgeted", IPOPT, "budgeted = true", "options.budgeted", "unknown option"),
    option(
        "ipopt-step-violation-zero",
        IPOPT,
        "step_violation = 0.0",
        "options.step_violation",
        "(0, inf)",
    ),
    option(
        "ipopt-hessian",
        IPOPT,
        'hessian_approximation = "bfgs"',
        "options.hessian_approximation",
        "'limited-memory'",
    ),
    option(
        "ipopt-scaling-equilibration",
        IPOPT,
        'nlp_scaling_method = "equilibration-based"',
        "options.nlp_scaling_method",
        "MC19",
    ),
    option("ipopt-bound_frac", IPOPT, "bound_frac = 0.6", "options.bound_frac", "(0, 0.5]"),
    option(
        "ipopt-acceptable_iter",
        IPOPT,
        "acceptable_iter = -3",
        "options.acceptable_iter",
        "an integer in [0",
    ),
    option(
        "ipopt-max_cpu_time-zero", IPOPT, "max_cpu_time = 0.0", "options.max_cpu_time", "(0, inf)"
    ),
    option(
        "ipopt-mumps_mem_percent",
        IPOPT,
        "mumps_mem_percent = -1",
        "options.mumps_mem_percent",
        "[0, 2147483647]",
    ),
    option(
        "ipopt-fixed_variable_treatment",
        IPOPT,
        'fixed_variable_treatment = "drop"',
        "options.fixed_variable_treatment",
        "'make_parameter'",
    ),
    option(
        "ipopt-obj_scaling-nan",
        IPOPT,
        "obj_scaling_factor = nan",
        "options.obj_scaling_factor",
        "finite",
    ),
    option("ipopt-sb", IPOPT, 'sb = "maybe"', "options.sb", "'yes', 'no'"),
    option(
        "ipopt-expect_infeasible-bool",
        IPOPT,
        "expect_infeasible_problem = true",
        "options.expect_infeasible_problem",
        "'yes', 'no'",
    ),
    option(
        "ipopt-unknown-option",
        IPOPT,
        "tolerance = 1e-6",
        "options.tolerance",
        "unknown option",
        "acceptable_tol",
    ),
    solver(
        "ipopt_warm-bound_push-zero",
        IPOPT_WARM,
        "[options]\n",
        "[options]\nwarm_start_bound_push = 0.0\n",
        "options.warm_start_bound_push",
        "(0, inf)",
    ),
    solver(
        "ipopt-warm_start-string",
        IPOPT,
        "warm_start = false",
        'warm_start = "yes"',
        "warm_start",
        "true or false",
    ),
    solver(
        "ipopt-solver-unknown", IPOPT, 'solver = "ipopt"', 'solver = "cplex"', "solver", "allowed"
    ),
    solver(
        "ipopt-solver-missing", IPOPT, 'solver = "ipopt"', 'solvr = "ipopt"', "solver", "missing"
    ),
    solver(
        "ipopt-top-unknown",
        IPOPT,
        "warm_start = false",
        "warm_start = false\noption = 1",
        "option",
        "unknown key",
    ),
    solver(
        "ipopt-options-not-table",
        IPOPT,
        "[options]\ntol = 1e-8\nmax_iter = 3000\nprint_level = 0",
        "options = 3",
        "options",
        "must be a table",
    ),
    solver("ipopt-non-utf8", IPOPT, "# IPOPT 3.14", b"# IPOPT \xc3\x28 3.14", None, "not UTF-8"),
    solver("ipopt-not-toml", IPOPT, "tol = 1e-8", "tol = = 1e-8", None, "not valid TOML"),
    # a bare registry name reads solvers_cfg/<name>.toml of the current folder
    _case(
        "solver-ipopt-local-file-by-name",
        (*SOLVE, "--solver", "ipopt"),
        file=IPOPT,
        key="options.max_iter",
        words=("[0, 2147483647]",),
        edit=(IPOPT, "max_iter = 3000", "max_iter = -1"),
    ),
    solver("empty-file", IPOPT, None, "", "solver", "missing"),
    # Bonmin
    solver(
        "bonmin-algorithm",
        BONMIN,
        'algorithm = "B-BB"',
        'algorithm = "B-XX"',
        "options.algorithm",
        "'B-BB', 'B-OA'",
    ),
    solver(
        "bonmin-algorithm-number",
        BONMIN_OA,
        'algorithm = "B-OA"',
        "algorithm = 7",
        "options.algorithm",
        "one of",
    ),
    solver(
        "bonmin-time_limit-negative",
        BONMIN,
        "time_limit = 120.0",
        "time_limit = -1.0",
        "options.time_limit",
        "[0, inf)",
    ),
    solver(
        "bonmin-time_limit-nan",
        BONMIN,
        "time_limit = 120.0",
        "time_limit = nan",
        "options.time_limit",
        "finite",
    ),
    option("bonmin-node_limit", BONMIN, "node_limit = -1", "options.node_limit", "[0, 2147483647]"),
    option(
        "bonmin-milp-cplex",
        BONMIN_OA,
        'milp_solver = "Cplex"',
        "options.milp_solver",
        "'Cbc_D'",
        "abort",
    ),
    option("bonmin-bb_log_level", BONMIN, "bb_log_level = 6", "options.bb_log_level", "[0, 5]"),
    option(
        "bonmin-integer_tolerance",
        BONMIN,
        "integer_tolerance = 0.0",
        "options.integer_tolerance",
        "(0, inf)",
    ),
    option(
        "bonmin-variable_selection",
        BONMIN,
        'variable_selection = "guess"',
        "options.variable_selection",
        "'strong-branching'",
    ),
    option(
        "bonmin-node_comparison",
        BONMIN,
        'node_comparison = "random"',
        "options.node_comparison",
        "'best-bound'",
    ),
    option(
        "bonmin-num_resolve_at_root",
        BONMIN,
        "num_resolve_at_root = -1",
        "options.num_resolve_at_root",
        "[0, 2147483647]",
    ),
    option(
        "bonmin-allowable_gap-inf", BONMIN, "allowable_gap = inf", "options.allowable_gap", "finite"
    ),
    option(
        "bonmin-allowable_gap-huge",
        BONMIN,
        "allowable_gap = 1e21",
        "options.allowable_gap",
        "[-1e+20, 1e+20]",
    ),
    option("bonmin-unknown", BONMIN, "tol = 1e-6", "options.tol", "unknown option", "algorithm"),
    # POUNCE
    solver("pounce-tol-negative", POUNCE, "tol = 1e-8", "tol = -1.0", "options.tol", "(0, inf)"),
    solver(
        "pounce-max_iter-negative",
        POUNCE,
        "max_iter = 3000",
        "max_iter = -1",
        "options.max_iter",
        "[0, 2147483647]",
    ),
    option(
        "pounce-mu_strategy",
        POUNCE,
        'mu_strategy = "bogus"',
        "options.mu_strategy",
        "'monotone', 'adaptive'",
    ),
    option("pounce-print_level", POUNCE, "print_level = 99", "options.print_level", "[0, 12]"),
    option(
        "pounce-unknown",
        POUNCE,
        'linear_solver = "ma57"',
        "options.linear_solver",
        "unknown option",
    ),
    # SCIP
    solver(
        "scip-time-negative",
        SCIP,
        '"limits/time" = 60.0',
        '"limits/time" = -1.0',
        "options.limits/time",
        "[0, 1e+20]",
    ),
    solver(
        "scip-time-nan",
        SCIP,
        '"limits/time" = 60.0',
        '"limits/time" = nan',
        "options.limits/time",
        "finite",
    ),
    option("scip-gap-negative", SCIP, '"limits/gap" = -0.1', "options.limits/gap", "[0, inf)"),
    option(
        "scip-feastol",
        SCIP,
        '"numerics/feastol" = 0.1',
        "options.numerics/feastol",
        "[1e-17, 0.001]",
    ),
    option(
        "scip-verblevel", SCIP, '"display/verblevel" = 6', "options.display/verblevel", "[0, 5]"
    ),
    option("scip-nodes", SCIP, '"limits/nodes" = -2', "options.limits/nodes", "[-1,"),
    option(
        "scip-solutions-float",
        SCIP,
        '"limits/solutions" = 1.5',
        "options.limits/solutions",
        "an integer",
    ),
    option("scip-unknown", SCIP, '"limits/timee" = 1.0', "options.limits/timee", "unknown option"),
    # MindtPy
    solver(
        "mindtpy-strategy",
        MINDTPY,
        'strategy = "OA"',
        'strategy = "XX"',
        "options.strategy",
        "'OA', 'ECP'",
    ),
    solver(
        "mindtpy-mip_solver",
        MINDTPY,
        'mip_solver = "appsi_highs"',
        'mip_solver = "excel"',
        "options.mip_solver",
        "'appsi_highs'",
    ),
    solver(
        "mindtpy-nlp_solver",
        MINDTPY,
        'nlp_solver = "ipopt"',
        'nlp_solver = "pounce"',
        "options.nlp_solver",
        "'ipopt'",
    ),
    solver(
        "mindtpy-time_limit",
        MINDTPY,
        "time_limit = 120.0",
        "time_limit = -1.0",
        "options.time_limit",
        "[0, inf)",
    ),
    solver(
        "mindtpy-heuristic-string",
        MINDTPY,
        "heuristic_nonconvex = true",
        'heuristic_nonconvex = "yes"',
        "options.heuristic_nonconvex",
        "true or false",
    ),
    option(
        "mindtpy-iteration_limit",
        MINDTPY,
        "iteration_limit = -1",
        "options.iteration_limit",
        "[0, inf)",
    ),
    option(
        "mindtpy-init_strategy",
        MINDTPY,
        'init_strategy = "zero"',
        "options.init_strategy",
        "'rNLP'",
    ),
    option("mindtpy-nlp_tol", MINDTPY, "nlp_tol = 0.0", "options.nlp_tol", "(0, inf)"),
    option(
        "mindtpy-bound_tolerance",
        MINDTPY,
        "absolute_bound_tolerance = 0.0",
        "options.absolute_bound_tolerance",
        "(0, inf)",
    ),
]

STUDY_CASES = [
    study("N-zero", "N = [4, 8,", "N = [0, 8,", "N[0]", ">= 1"),
    study("N-twice", "N = [4, 8,", "N = [4, 4,", "N", "lists 4 twice: [4, 4, 12"),
    study("N-huge", "N = [4, 8,", "N = [10000000, 8,", "N[0]", "at most 5000"),
    study("N-empty", "N = [4, 8, 12, 16, 20, 40, 80]", "N = []", "N", "non-empty"),
    study("N-string", "N = [4, 8, 12, 16, 20, 40, 80]", 'N = "4"', "N", "list of integers"),
    study("N-float", "N = [4, 8,", "N = [4.5, 8,", "N[0]", "integer"),
    study(
        "schemes-twice",
        'schemes = ["midpoint"]',
        'schemes = ["midpoint", "midpoint"]',
        "schemes",
        "twice",
    ),
    study("schemes-unknown", 'schemes = ["midpoint"]', 'schemes = ["rk4"]', "schemes", "allowed"),
    study("schemes-empty", 'schemes = ["midpoint"]', "schemes = []", "schemes", "at least one"),
    study(
        "state_equations-twice",
        'state_equations = ["hard"]',
        'state_equations = ["hard", "hard"]',
        "state_equations",
        "twice",
    ),
    study(
        "state_equations-unknown",
        'state_equations = ["hard"]',
        'state_equations = ["soft"]',
        "state_equations",
        "allowed",
    ),
    study(
        "warm_start-twice",
        "warm_start = [false]",
        "warm_start = [false, false]",
        "warm_start",
        "lists false twice: [false, false]",
    ),
    study(
        "warm_start-twice-true",
        "warm_start = [false, true]",
        "warm_start = [true, true, false]",
        "warm_start",
        "lists true twice",
        file=COMPARISON,
    ),
    study(
        "warm_start-string",
        "warm_start = [false]",
        'warm_start = ["no"]',
        "warm_start",
        "true or false",
    ),
    study("repetitions-zero", "repetitions = 1", "repetitions = 0", "repetitions", ">= 1"),
    study(
        "repetitions-huge",
        "repetitions = 1",
        "repetitions = 1000000000",
        "repetitions",
        "at most 1000",
    ),
    study("seed-negative", "repetitions = 1", "repetitions = 1\nseed = -1", "seed", ">= 0"),
    study(
        "start-unknown",
        "repetitions = 1",
        'repetitions = 1\nstart = "best"',
        "start",
        "unknown start",
    ),
    study(
        "start-zero-starts",
        "repetitions = 1",
        'repetitions = 1\nstart = "multistart:0"',
        "start",
        "1..256",
    ),
    study(
        "scenario-missing",
        'scenario = "../models/case1.toml"',
        'scenario = "../models/nope.toml"',
        "scenario",
        "not found",
    ),
    study("name-parent-path", 'study = "minlp_vs_embedding"', 'study = "../../x"', "study", "'/'"),
    study("name-dot-dot", 'study = "minlp_vs_embedding"', 'study = ".."', "study", "'..'"),
    study(
        "unknown-key", "repetitions = 1", "repetitions = 1\nworkers = 3", "workers", "unknown key"
    ),
    study(
        "description-number",
        'description = "Case 1',
        'description = 1\nd = "Case 1',
        "description",
        "must be a string",
    ),
    study(
        "method-solver-unknown",
        'solver = "../solvers_cfg/bonmin.toml"',
        'solver = "gurobi"',
        "method[1].solver",
        "unknown solver",
    ),
    study(
        "method-solver-file-missing",
        'solver = "../solvers_cfg/bonmin.toml"',
        'solver = "../solvers_cfg/nope.toml"',
        "method[1].solver",
        "not found",
    ),
    study(
        "method-formulation-unknown",
        'formulation = "sur"',
        'formulation = "rounding"',
        "method[6].formulation",
        "allowed",
    ),
    study(
        "method-cia-key-on-sur",
        'formulation = "sur"',
        'formulation = "sur"\nmax_switches = 2',
        "method[6].max_switches",
        "is a key of cia methods",
    ),
    study(
        "method-cia-max-switches-negative",
        'formulation = "sur"',
        'formulation = "cia"\nmax_switches = -1',
        "method[6].max_switches",
        ">= 0",
    ),
    study(
        "method-cia-min-dwell-zero",
        'formulation = "sur"',
        'formulation = "cia"\nmin_dwell = 0.0',
        "method[6].min_dwell",
        "> 0",
    ),
    study(
        "method-minlp-with-nlp-solver",
        'solver = "../solvers_cfg/bonmin.toml"',
        'solver = "ipopt"',
        "method[1].solver",
        "NLP solver",
    ),
    study(
        "method-option-unknown",
        EMBEDDED,
        EMBEDDED + "options = { tolerance = 1e-6 }\n",
        "method[0].options.tolerance",
        "unknown option",
    ),
    study(
        "method-option-max_iter-negative",
        EMBEDDED,
        EMBEDDED + "options = { max_iter = -1 }\n",
        "method[0].options.max_iter",
        "[0, 2147483647]",
    ),
    study(
        "method-option-tol-nan",
        EMBEDDED,
        EMBEDDED + "options = { tol = nan }\n",
        "method[0].options.tol",
        "finite",
    ),
    study(
        "method-option-linear_solver",
        EMBEDDED,
        EMBEDDED + 'options = { linear_solver = "ma57" }\n',
        "method[0].options.linear_solver",
        "'mumps'",
    ),
    study(
        "method-option-bonmin-time",
        'solver = "../solvers_cfg/bonmin.toml"',
        'solver = "../solvers_cfg/bonmin.toml"\noptions = { time_limit = -1.0 }',
        "method[1].options.time_limit",
        "[0, inf)",
    ),
    study(
        "method-option-pounce-mu",
        'name = "pounce"\nformulation = "embedded"\nsolver = "pounce"\n'
        "options = { tol = 1e-8, max_iter = 3000, max_wall_time = 60.0 }",
        'name = "pounce"\nformulation = "embedded"\nsolver = "pounce"\n'
        'options = { tol = 1e-8, mu_strategy = "fast" }',
        "method[1].options.mu_strategy",
        "'monotone', 'adaptive'",
        file=COMPARISON,
    ),
    study("method-N_max-zero", EMBEDDED, EMBEDDED + "N_max = 0\n", "method[0].N_max", ">= 1"),
    study(
        "method-start-grid-zero",
        EMBEDDED,
        EMBEDDED + 'start = "grid:0"\n',
        "method[0].start",
        "1..10",
    ),
    study("method-names-twice", 'name = "bonmin_oa"', 'name = "bonmin_bb"', "method", "unique"),
    study(
        "method-unknown-key",
        EMBEDDED,
        EMBEDDED + "timeout = 3\n",
        "method[0].timeout",
        "unknown key",
    ),
    _case(
        "study-no-method",
        STUDY,
        file=TABLE2,
        key="method",
        words=("at least one",),
        edit=(TABLE2, "[[method]]", "[[removed]]", -1),  # every [[method]]
    ),
    study("empty-file", None, "", "scenario", "missing"),
    study(
        "method-not-array",
        None,
        'scenario = "../models/case1.toml"\nN = [4]\nmethod = 3\n',
        "method",
        "array of tables",
    ),
    study(
        "warm_perturbation-not-table",
        "warm_perturbation = { vx = 0.1, omega = 0.05 }",
        "warm_perturbation = 0.1",
        "warm_perturbation",
        "must be a table",
        file=COMPARISON,
    ),
    study(
        "warm_perturbation-unknown",
        "warm_perturbation = { vx = 0.1, omega = 0.05 }",
        "warm_perturbation = { vz = 0.1 }",
        "warm_perturbation.vz",
        "unknown state",
        file=COMPARISON,
    ),
    study(
        "warm_perturbation-nan",
        "warm_perturbation = { vx = 0.1, omega = 0.05 }",
        "warm_perturbation = { vx = nan }",
        "warm_perturbation.vx",
        "finite",
        file=COMPARISON,
    ),
    study("non-utf8", "# The paper's Table II", b"# The paper\x92s Table II", None, "not UTF-8"),
    study("not-toml", "repetitions = 1", "repetitions = [1", None, "not valid TOML"),
    # files a study names: their errors name that file
    study("scenario-T-nan", "T = 8.0", "T = nan", "horizon.T", "finite", names=CASE1),
    study("robot-negative-mass", "m_b = 1.0", "m_b = -1.0", "robot.m_b", "> 0", names=HILARE),
    study(
        "solver-file-bad-value",
        "time_limit = 120.0",
        "time_limit = -5.0",
        "options.time_limit",
        "[0, inf)",
        names=BONMIN,
    ),
    study("solver-file-non-utf8", "# Bonmin", b"# Bonmin \xff", None, "not UTF-8", names=BONMIN),
]

CLI_CASES = [
    # simulate
    flag("simulate-u1-nan", (*SIM, "--u1", "nan"), "--u1", "finite"),
    flag("simulate-u1-inf", (*SIM, "--u1", "inf"), "--u1", "finite"),
    flag("simulate-u2-minus-inf", (*SIM, "--u2=-inf"), "--u2", "finite"),
    flag("simulate-u1-word", (*SIM, "--u1", "abc"), "--u1", "invalid float"),
    flag("simulate-duration-inf", (*SIM, "--duration", "inf"), "--duration", "> 0 and finite"),
    flag("simulate-duration-nan", (*SIM, "--duration", "nan"), "--duration", "> 0 and finite"),
    flag("simulate-duration-zero", (*SIM, "--duration", "0"), "--duration", "> 0"),
    flag("simulate-duration-negative", (*SIM, "--duration", "-2"), "--duration", "> 0"),
    flag("simulate-duration-huge", (*SIM, "--duration", "1e5"), "--duration", "1000000", "GB"),
    flag("simulate-sample-dt-tiny", (*SIM, "--sample-dt", "1e-9"), "--sample-dt", "1000000", "TB"),
    flag("simulate-sample-dt-zero", (*SIM, "--sample-dt", "0"), "--sample-dt", "(0, 0.01]"),
    flag("simulate-sample-dt-nan", (*SIM, "--sample-dt", "nan"), "--sample-dt", "(0, 0.01]"),
    flag("simulate-sample-dt-inf", (*SIM, "--sample-dt", "inf"), "--sample-dt", "(0, 0.01]"),
    flag("simulate-sample-dt-coarse", (*SIM, "--sample-dt", "0.02"), "--sample-dt", "(0, 0.01]"),
    flag("simulate-mode-unknown", (*SIM, "--mode", "xx"), "--mode", "invalid choice"),
    flag("simulate-out-is-file", SIM, "--out", "existing file", setup=("out",)),
    flag(
        "simulate-out-below-file",
        (*SIM[:-1], "{tmp}/afile/sub"),
        "--out",
        "existing file",
        setup=("afile",),
    ),
    flag("simulate-default-out-under-file", SIM[:3], "--out", "existing file", setup=("out",)),
    flag(
        "simulate-default-out-is-file",
        SIM[:3],
        "--out",
        "default output folder",
        setup=("out/case1-simulate",),
    ),
    _case(
        "cli-simulate-scenario-missing",
        ("simulate", "{tmp}/models/nope.toml"),
        file="models/nope.toml",
        words=("file not found",),
    ),
    _case(
        "cli-simulate-scenario-is-folder",
        ("simulate", "{tmp}/models"),
        file="models",
        words=("is a folder",),
    ),
    _case(
        "cli-simulate-scenario-is-solver-file",
        ("simulate", f"{{tmp}}/{IPOPT}"),
        file=IPOPT,
        key="robot",
        words=("missing",),
    ),
    flag("simulate-no-scenario", ("simulate",), "scenario", "required"),
    flag("no-command", (), "command", "required"),
    flag("unknown-command", ("simulat", "x.toml"), "simulat", "invalid choice"),
    # solve
    flag("solve-N-zero", (*SOLVE, "--N", "0"), "--N", ">= 1"),
    flag("solve-N-negative", (*SOLVE, "--N", "-3"), "--N", ">= 1"),
    flag("solve-N-huge", (*SOLVE, "--N", "10000000"), "--N", "at most 5000", "GB"),
    flag("solve-N-word", (*SOLVE, "--N", "abc"), "--N", "invalid int"),
    flag("solve-N-float", (*SOLVE, "--N", "8.5"), "--N", "invalid int"),
    flag("solve-scheme-unknown", (*SOLVE, "--scheme", "rk4"), "--scheme", "allowed"),
    flag("solve-start-unknown", (*SOLVE, "--start", "best"), "--start", "allowed"),
    flag("solve-start-zero-starts", (*SOLVE, "--start", "multistart:0"), "--start", "1..256"),
    flag("solve-start-grid-levels", (*SOLVE, "--start", "grid:11"), "--start", "1..10"),
    flag("solve-seed-negative", (*SOLVE, "--seed", "-1"), "--seed", ">= 0"),
    flag("solve-workers-zero", (*SOLVE, "--workers", "0"), "--workers", ">= 1"),
    flag("solve-workers-huge", (*SOLVE, "--workers", "100000"), "--workers", "at most 256"),
    flag("solve-solver-unknown", (*SOLVE, "--solver", "gurobi"), "--solver", "registry name"),
    _case(
        "cli-solve-solver-file-missing",
        (*SOLVE, "--solver", "{tmp}/solvers_cfg/nope.toml"),
        file="solvers_cfg/nope.toml",
        words=("file not found",),
    ),
    flag(
        "solve-formulation-unknown",
        (*SOLVE, "--formulation", "soft"),
        "--formulation",
        "invalid choice",
    ),
    flag("solve-out-is-file", SOLVE, "--out", "existing file", setup=("out",)),
    # run
    flag("run-steps-zero", (*RUN, "--steps", "0"), "--steps", ">= 1"),
    flag("run-steps-negative", (*RUN, "--steps", "-1"), "--steps", ">= 1"),
    flag("run-window-zero", (*RUN, "--window", "0"), "--window", ">= 1"),
    flag("run-start-grid", (*RUN, "--start", "grid"), "--start", "open-loop"),
    flag("run-start-unknown", (*RUN, "--start", "random"), "--start", "allowed"),
    flag("run-seed-negative", (*RUN, "--seed", "-5"), "--seed", ">= 0"),
    flag("run-solver-unknown", (*RUN, "--solver", "knitro"), "--solver", "registry name"),
    flag(
        "run-realization-unknown", (*RUN, "--realization", "pwm"), "--realization", "invalid choice"
    ),
    flag(
        "run-max-switches-without-cia",
        (*RUN, "--max-switches", "2"),
        "--max-switches",
        "needs --realization cia",
    ),
    flag(
        "run-max-switches-negative",
        (*RUN, "--realization", "cia", "--max-switches", "-1"),
        "--max-switches",
        "integer >= 0",
    ),
    flag("run-out-is-file", RUN, "--out", "existing file", setup=("out",)),
    scenario(
        "run-needs-midpoint",
        'scheme = "midpoint"',
        'scheme = "radau2"',
        "formulation.scheme",
        "needs 'midpoint'",
        argv=RUN,
    ),
    # study
    flag("study-workers-zero", (*STUDY, "--workers", "0"), "--workers", ">= 1"),
    flag("study-workers-huge", (*STUDY, "--workers", "5000"), "--workers", "at most 256"),
    flag("study-out-is-file", STUDY, "--out", "existing file", setup=("out",)),
    flag(
        "study-executor-unknown", (*STUDY, "--executor", "threads"), "--executor", "invalid choice"
    ),
    _case(
        "cli-study-file-missing",
        ("study", "{tmp}/studies/nope.toml"),
        file="studies/nope.toml",
        words=("file not found",),
    ),
]


# -- issue 18: a study's size and its output folder, said before any run -------------------
def _study_text(N, repetitions: int = 1, methods: str = EMBEDDED) -> str:
    """A whole study file of case 1 (in studies/, so the scenario is ../models)."""
    return (
        'study = "minlp_vs_embedding"\nscenario = "../models/case1.toml"\n'
        f"N = {list(N)}\nrepetitions = {repetitions}\n{methods}"
    )


SUR_N_MAX_1 = '[[method]]\nname = "sur"\nformulation = "sur"\nsolver = "ipopt"\nN_max = 1\n'


def size(id_, edit, *words):
    """A study too large to start without --yes (``edit``: the whole file, or old and new
    text): the line names the file, the count and the flag."""
    old, new = (None, edit) if isinstance(edit, str) else edit
    return _case(
        f"size-{id_}",
        STUDY,
        file=TABLE2,
        words=("above the limit of 10000 runs", "--yes", *words),
        edit=(TABLE2, old, new),
    )


def out_case(id_, *setup, words=(), argv=STUDY):
    """Something in the way of a study's outputs in its --out folder (made by ``setup``)."""
    return _case(f"out-{id_}", argv, words=words, setup=setup)


STUDY_OUT_CASES = [
    size("10001", _study_text(range(1, 74), 137), "the study has 10001 runs"),
    size("3-million", _study_text(range(1, 3001), 1000), "3000000 runs", "years"),
    size(
        "N_max-counted",
        _study_text(range(1, 201), 100, EMBEDDED + "N_max = 100\n" + SUR_N_MAX_1),
        "10100 runs",
    ),
    size("repetitions-times-methods", ("repetitions = 1", "repetitions = 1000"), "49000 runs"),
    study(
        "N_max-leaves-no-run",
        None,
        _study_text([4, 8], 1, EMBEDDED + "N_max = 3\n" + SUR_N_MAX_1),
        "N",
        "no run is left",
        "(3, 1)",
    ),
    out_case("logs-is-file", "out/logs", words=("out/logs is a file", "folder", "--out")),
    out_case("results-csv-is-folder", "out/results.csv/", words=("out/results.csv is a folder",)),
    out_case("lock-is-folder", "out/.lock/", words=("out/.lock is a folder",)),
    out_case("report-is-folder", "out/report.md/", words=("out/report.md is a folder",)),
    out_case("store-is-folder", "out/results.sqlite/", words=("out/results.sqlite is a folder",)),
    out_case("figure-is-folder", "out/configurations.png/", words=("configurations.png is a",)),
    out_case(
        "two-in-the-way",
        "out/logs",
        "out/results.csv/",
        words=("out/logs is a file", "out/results.csv is a folder", "fix them"),
    ),
    out_case(
        "logs-dangling-link",
        "out/",
        "out/logs -> nowhere",
        words=("out/logs is a symbolic link to nowhere, which does not exist",),
    ),
    out_case(
        "csv-dangling-link",
        "out/",
        "out/results.csv -> gone/results.csv",
        words=("out/results.csv is a symbolic link", "does not exist"),
    ),
    out_case(
        "store-link-loop",
        "out/",
        "out/results.sqlite -> results.sqlite",
        words=("out/results.sqlite is a symbolic link in a loop",),
    ),
    out_case(
        "dangling-out",
        "out -> missing",
        words=("--out", "out is a symbolic link to missing, which does not exist"),
    ),
    out_case("out-link-loop", "out -> out", words=("--out", "symbolic link in a loop")),
    out_case(
        "out-two-link-loop", "out -> b", "b -> out", words=("--out", "symbolic link in a loop")
    ),
    out_case(
        "out-below-dangling-link",
        "link -> missing",
        argv=(*STUDY[:3], "{tmp}/link/sub", *STUDY[4:]),
        words=("--out", "link is a symbolic link to missing"),
    ),
    out_case("out-link-to-file", "afile", "out -> afile", words=("--out", "existing file")),
    out_case("solve-dangling-out", "out -> missing", argv=SOLVE, words=("--out", "missing")),
    out_case("run-out-link-loop", "out -> out", argv=RUN, words=("--out", "loop")),
    out_case("simulate-out-link-loop", "out -> out", argv=SIM, words=("--out", "loop")),
    out_case(
        "default-out-dangling",
        "out -> missing",
        argv=("study", f"{{tmp}}/{TABLE2}", "--executor", "serial", "--quiet"),
        words=("default output folder", "out is a symbolic link to missing"),
    ),
    flag(
        "study-yes-still-checks-out",
        (*STUDY, "--yes"),
        "--out",
        "existing file",
        setup=("out",),
    ),
]

# The flags and neighbours a hostile sweep found unchecked (issue 18), and the loop's new
# flags (issue 20): each one line before any work.
SWEEP_CASES = [
    flag("run-deadline-zero", (*RUN, "--deadline", "0"), "--deadline", "> 0"),
    flag("run-deadline-nan", (*RUN, "--deadline", "nan"), "--deadline", "finite"),
    flag("run-deadline-inf", (*RUN, "--deadline", "inf"), "--deadline", "finite"),
    flag("run-deadline-negative", (*RUN, "--deadline", "-0.1"), "--deadline", "> 0"),
    flag("run-N-zero", (*RUN, "--N", "0"), "--N", ">= 1"),
    flag("run-N-huge", (*RUN, "--N", "100000"), "--N", "at most 5000"),
    flag("run-delay-unknown", (*RUN, "--delay", "later"), "--delay", "invalid choice"),
    flag("run-mode-unknown", (*RUN, "--mode", "fast"), "--mode", "invalid choice"),
    flag(
        "run-rti-with-pounce",
        (*RUN, "--mode", "rti", "--solver", "pounce"),
        "--mode rti",
        "needs ipopt or sqp",
    ),
    flag(
        "run-budget-with-uno",
        (*RUN, "--mode", "budget", "--solver", "uno"),
        "--mode budget",
        "needs ipopt or sqp",
    ),
    flag(
        "run-minlp-bonmin", (*RUN, "--solver", "bonmin"), "--solver bonmin", "mixed-integer solver"
    ),
    flag("run-minlp-scip", (*RUN, "--solver", "scip"), "--solver scip", "mixed-integer"),
    flag("run-minlp-mindtpy", (*RUN, "--solver", "mindtpy"), "--solver mindtpy", "NLP solver"),
    flag("run-out-empty", (*RUN[:-2], "--out", ""), "--out", "empty name"),
    flag("solve-out-empty", (*SOLVE[:-2], "--out", ""), "--out", "empty name"),
    flag("solve-out-too-long", (*SOLVE[:-2], "--out", "x" * 300), "--out", "too long"),
    flag(
        "solve-integer-and-relaxed",
        (*SOLVE, "--solver", "bonmin", "--integer", "--relaxed"),
        "--integer",
        "--relaxed",
        "contradict",
    ),
    flag("simulate-u1-above-limit", (*SIM, "--u1", "31"), "--u1", "[-30, 30]"),
    flag("simulate-u2-below-limit", (*SIM, "--u2", "-100"), "--u2", "torque limit"),
    flag("simulate-u1-huge", (*SIM, "--u1", "1e308"), "--u1", "torque limit"),
    _case(
        "cli-simulate-problem-file",
        ("simulate", "{tmp}/cart.py", "--out", OUT),
        words=("scenario file (.toml)", "wmr-ocp run FILE.py"),
        setup=("cart.py",),
    ),
    flag(
        "study-address-no-port",
        (*STUDY, "--executor", "dask", "--address", "tcp://127.0.0.1"),
        "--address",
        "port is missing",
    ),
    flag(
        "study-address-words",
        (*STUDY, "--executor", "dask", "--address", "not a url"),
        "--address",
        "protocol://host:port",
    ),
    flag(
        "study-address-http",
        (*STUDY, "--executor", "dask", "--address", "http://h:8786"),
        "--address",
        "tcp",
    ),
    flag(
        "study-address-bad-port",
        (*STUDY, "--executor", "dask", "--address", "tcp://h:x"),
        "--address",
        "protocol://host:port",
    ),
    flag(
        "study-address-path",
        (*STUDY, "--executor", "dask", "--address", "tcp://h:8786/a"),
        "--address",
        "nothing after the port",
    ),
]

ALL_CASES = (
    ROBOT_CASES + SCENARIO_CASES + SOLVER_CASES + STUDY_CASES + CLI_CASES + STUDY_OUT_CASES
    + SWEEP_CASES
)  # fmt: skip


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """Copies of the shipped input files; the current folder is the copy's root (so that
    default output folders and ``solvers_cfg/<name>.toml`` lookups stay inside it)."""
    for folder in ("models", "solvers_cfg", "studies"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def no_work(monkeypatch):
    """Make every entry point of real work fail loudly: a case that gets past the
    validation is a bug of the validation (and would make the corpus slow)."""
    import wmr_ocp.hilare.controller
    import wmr_ocp.hilare.mpc
    import wmr_ocp.hilare.plant
    import wmr_ocp.hilare.study

    def refuse(*args, **kwargs):
        raise AssertionError("the bad input got past the validation: real work started")

    for module, name in (
        (wmr_ocp.hilare.plant, "simulate"),
        (wmr_ocp.hilare.controller, "build_wmr_model"),
        (wmr_ocp.hilare.mpc, "run_mpc"),
        (wmr_ocp.hilare.study, "run_study"),
    ):
        monkeypatch.setattr(module, name, refuse)


def _make(tree: Path, rel: str) -> None:
    """Make one path of :attr:`Case.setup` (a file, a folder or a symbolic link)."""
    rel, _, target = rel.partition(" -> ")
    path = tree / rel.rstrip("/")
    path.parent.mkdir(parents=True, exist_ok=True)
    if target:
        path.symlink_to(target)
    elif rel.endswith("/"):
        path.mkdir()
    else:
        path.write_text("not a folder\n")


def run_main(argv: list[str]) -> int:
    """``cli.main(argv)``; argparse's errors exit (SystemExit) with the status instead."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code


def assert_one_error_line(code, out: str, err: str, *fragments: str) -> str:
    """Status 2, one ``wmr-ocp: error:`` line holding every fragment, no traceback."""
    assert "Traceback" not in out + err, err
    assert code == 2, (code, err)
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    line = err.rstrip("\n")
    assert line.startswith("wmr-ocp: error: ") and len(line) > len("wmr-ocp: error: ")
    for fragment in fragments:
        assert fragment in line, f"{fragment!r} not in {line!r}"
    return line


@pytest.mark.parametrize("case", ALL_CASES)
def test_malformed_input_is_one_clear_line(case: Case, tree: Path, no_work, capsys):
    if case.edit is not None:
        rel, old, new, count = (*case.edit, 1)[:4]
        path = tree / rel
        new = new if isinstance(new, bytes) else new.encode()
        if old is None:  # the whole file
            path.write_bytes(new)
        else:
            data = path.read_bytes()
            assert old.encode() in data, f"{old!r} not in {rel}"
            path.write_bytes(data.replace(old.encode(), new, count))
    for rel in case.setup:  # files standing where a folder is wanted, and so on
        _make(tree, rel)
    out_dir = tree / "out"
    existed = out_dir.exists()
    argv = [a.format(tmp=tree) for a in case.argv]
    code = run_main(argv)
    out, err = capsys.readouterr()
    fragments = [*case.words]
    if case.file:
        fragments.append(case.file)
    if case.key:
        fragments.append(f"key '{case.key}'")
    if case.flag:
        fragments.append(case.flag)
    assert_one_error_line(code, out, err, *fragments)
    assert out == ""  # nothing started: not even the "solving ..." line
    if not existed:
        assert not out_dir.exists(), "a failed command wrote its output folder"


def test_corpus_size():
    """The corpus covers every kind of input with many cases (issue 10 asks for 100+)."""
    kinds = {
        "robot": ROBOT_CASES,
        "scenario": SCENARIO_CASES,
        "solver": SOLVER_CASES,
        "study": STUDY_CASES,
        "cli": CLI_CASES,
    }
    assert all(len(v) >= 20 for v in kinds.values()), {k: len(v) for k, v in kinds.items()}
    assert len(ALL_CASES) >= 100
    ids = [p.id for p in ALL_CASES]
    assert len(set(ids)) == len(ids), "case ids must be unique"


def test_out_folder_without_write_permission(tree, no_work, capsys, monkeypatch):
    """A folder the user may not write in is said before the work, naming --out (faked
    through os.access: the tests may run as root, who may write anywhere)."""
    (tree / "locked").mkdir()
    monkeypatch.setattr(cli.os, "access", lambda path, mode: Path(path).name != "locked")
    code = run_main([a.format(tmp=tree) for a in SIM[:3]] + ["--out", str(tree / "locked/sim")])
    out, err = capsys.readouterr()
    assert_one_error_line(code, out, err, "--out", "no permission", "locked")


class _Reached(Exception):
    """run_study was called: every check before it passed."""


@pytest.mark.parametrize(
    ("text", "flags", "said"),
    [
        pytest.param(_study_text(range(1, 11), 1000), (), "10000 runs", id="10000-exactly"),
        pytest.param(_study_text(range(1, 74), 137), ("--yes",), "10001 runs", id="10001-with-yes"),
        pytest.param(
            _study_text(range(1, 3001), 1000), ("--yes",), "3000000 runs", id="3-million-yes"
        ),
        pytest.param(
            _study_text(range(1, 201), 100, EMBEDDED + "N_max = 100\n"),
            (),
            "10000 runs (the product of N: 200, schemes: 1, state_equations: 1, warm_start: "
            "1, repetitions: 100 and 1 method, less 10000 above the methods' N_max)",
            id="N_max-brings-it-to-10000",
        ),
    ],
)
def test_study_size_is_said_before_its_runs_are_listed(
    tree, no_work, capsys, monkeypatch, text, flags, said
):
    """Up to the limit (or with --yes) the study starts, after one line with its size and
    a rough time; the count is arithmetic on the axes, the runs are not listed for it."""
    import wmr_ocp.hilare.study
    from wmr_ocp.hilare.study.spec import StudySpec

    def reached(*args, **kwargs):
        raise _Reached

    monkeypatch.setattr(wmr_ocp.hilare.study, "run_study", reached)
    monkeypatch.setattr(StudySpec, "runs", lambda self: pytest.fail("runs listed to count"))
    (tree / TABLE2).write_text(text)
    with pytest.raises(_Reached):
        run_main([a.format(tmp=tree) for a in (*STUDY, *flags)])
    out, err = capsys.readouterr()
    assert err == "" and out.count("\n") == 1, (out, err)
    assert out.startswith("study minlp_vs_embedding: ") and said in out
    assert "rough guess" in out and "on 1 worker" in out  # the serial executor


def test_report_folder_is_no_obstacle_without_a_report(tree, no_work, monkeypatch, capsys):
    """--no-report writes no report.md: a folder of that name is not in the way."""
    import wmr_ocp.hilare.study

    monkeypatch.setattr(wmr_ocp.hilare.study, "run_study", lambda *a, **k: _raise(_Reached))
    (tree / "out/report.md").mkdir(parents=True)
    with pytest.raises(_Reached):
        run_main([a.format(tmp=tree) for a in (*STUDY, "--no-report")])
    assert capsys.readouterr().err == ""


def _raise(exc):
    raise exc


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("results.sqlite", "out/results.sqlite is read-only"),
        ("results.csv", "out/results.csv is read-only"),
        ("report.md", "out/report.md is read-only"),
        ("logs", "no permission to write in the folder"),
    ],
)
def test_read_only_study_outputs_are_said_before_any_run(
    tree, no_work, capsys, monkeypatch, name, words
):
    """A read-only store used to be found after the first run was computed (and lost),
    as a traceback. Faked through os.access: the tests may run as root."""
    import os

    out = tree / "out"
    out.mkdir()
    target = out / name
    if name == "logs":
        target.mkdir()
    else:
        target.write_text("")
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != target and real(p, mode))
    code = run_main([a.format(tmp=tree) for a in STUDY])
    out_text, err = capsys.readouterr()
    assert_one_error_line(code, out_text, err, words, "--out")


@pytest.mark.parametrize(
    "edit",
    [
        None,
        ("repetitions = 1", "repetitions = 3"),
        ('solver = "ipopt"\n', 'solver = "ipopt"\nN_max = 12\n', 1),
        (
            'formulation = "sur"\nsolver = "ipopt"',
            'formulation = "sur"\nsolver = "ipopt"\nN_max = 4',
        ),
    ],
    ids=["shipped", "repetitions", "N_max-12", "N_max-4"],
)
def test_study_size_counts_what_runs_lists(tree, edit):
    """The count from the axes is the length of the list of runs (N_max respected)."""
    from wmr_ocp.hilare.study import load_study
    from wmr_ocp.hilare.study.size import study_size

    shutil.copytree(ROOT / "examples", tree / "examples")  # the gallery study's problem
    for rel in (TABLE2, COMPARISON, "studies/gallery_lotka_volterra.toml"):
        path = tree / rel
        if edit is not None:
            path.write_text(path.read_text().replace(edit[0], edit[1], *edit[2:]))
        study = load_study(path)
        size = study_size(study)
        runs = len(study.runs())
        full = len(study.N) * len(study.schemes) * len(study.state_equations)
        full *= len(study.warm_start) * study.repetitions * len(study.methods)
        assert (size.runs, size.left_out) == (runs, full - runs), rel
        assert size.seconds > 0


def test_utf8_with_byte_order_mark_is_read(tree, capsys):
    """Windows editors may start a UTF-8 file with a byte order mark: that is not bad
    input, and the file loads."""
    from wmr_ocp import load_scenario

    path = tree / CASE1
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert load_scenario(path).name == "case1"


# -- end to end: the real interpreter, its exit status and its stderr ----------------------
SUBPROCESS_CASES = [
    pytest.param(
        ("simulate", "{models}/case1.toml", "--u1", "nan", "--no-plot"),
        "--u1",
        id="simulate-u1-nan",
    ),
    pytest.param(
        ("solve", "{models}/case1.toml", "--N", "10000000", "--no-plot"), "--N", id="solve-N-huge"
    ),
    pytest.param(("simulate", "{tmp}/bad.toml"), "not UTF-8", id="non-utf8-scenario"),
    pytest.param(
        ("solve", "{models}/case1.toml", "--solver", "{tmp}/ipopt.toml"),
        "options.linear_solver",
        id="solver-ma57",
    ),
    pytest.param(("solve", "{models}/case1.toml", "--N", "x"), "--N", id="argparse-N-word"),
]


@pytest.mark.parametrize(("argv", "fragment"), SUBPROCESS_CASES)
def test_cli_end_to_end_exit_status_and_no_traceback(tmp_path, argv, fragment):
    (tmp_path / "bad.toml").write_bytes((ROOT / CASE1).read_bytes() + b"\n# \xff\xfe\n")
    (tmp_path / "ipopt.toml").write_text((ROOT / IPOPT).read_text() + 'linear_solver = "ma57"\n')
    args = [a.format(models=ROOT / "models", tmp=tmp_path) for a in argv]
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_ocp.cli", *args, "--out", str(tmp_path / "out")]
        if args[0] != "simulate" or len(args) > 2
        else [sys.executable, "-m", "wmr_ocp.cli", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=120,
    )
    assert_one_error_line(proc.returncode, proc.stdout, proc.stderr, fragment)
    assert proc.stdout == ""
    assert not (tmp_path / "out").exists()


def _env() -> dict:
    """This checkout first on the path (the installed package may be another copy)."""
    import os

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return env


# -- issue 18: errors in the user's own problem file -----------------------------------------
# A problem file whose own code fails is the user's error, said as such: one line that
# names the file, the function (problem, vector_field, running_cost, path_cost, declare,
# terminal_cost) and the exception (type and message), and the user's own line, the
# innermost frame in the file (not the toolkit's or Pyomo's). A function that returns
# what is not a value is named with the line where it is defined. Each case edits one
# line of a small valid file; "# HERE" marks the line the error must name.
USER_FILE = """\
import math
import sys

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.switched import Mode, SwitchedOCP


def helper(x):
    return x  # HELPER


def vector_field(m, k, t, z, u):
    return [helper(z["v"]), u["u"] if k == "up" else -z["v"]]  # FIELD


def running_cost(m, k, t, z, u):
    return u["u"] ** 2 if k == "up" else 0.0  # COST


def declare(m):
    m.gain = pyo.Param(initialize=1.0, mutable=True)  # DECLARE


def problem():  # SIGNATURE
    states = ("x", "v")  # PROBLEM
    return SwitchedOCP(
        states=states,
        modes=(Mode("up", {"u": (-1.0, 1.0)}), Mode("brake")),
        vector_field=vector_field,
        running_cost=running_cost,
        declare=declare,
        z0=(0.0, 0.0),
        T=2.0,
        target=(0.5, 0.0),  # EXTRA
    )


META = {"N": 4}  # META
"""

SOLVE_FILE = ("solve", "{file}", "--start", "linear", "--no-plot", "--out", OUT)
RUN_FILE = ("run", "{file}", "--start", "linear", "--no-plot", "--quiet", "--out", OUT)


@dataclass(frozen=True)
class UserCase:
    """One broken line of :data:`USER_FILE` and what the error line must say."""

    marker: str  # the line to replace: the one that ends in "# <marker>"
    line: str  # its new text (the marker comment is kept)
    words: tuple[str, ...]
    at: str | None = None  # the marker of the line named "(at FILE:LINE)"
    defined: str | None = None  # or the function named "(defined at FILE:LINE)"
    argv: tuple[str, ...] = SOLVE_FILE
    started: bool = False  # the error comes after the solve started (stdout has a line)


def user(id_, marker, line, *words, at=None, defined=None, argv=SOLVE_FILE, started=False):
    return pytest.param(
        UserCase(marker, line, tuple(words), at, defined, argv, started), id=f"user-{id_}"
    )


def field(id_, line, *words, **kw):
    """A vector field whose body is ``line`` (the error names the field and its line)."""
    kw.setdefault("at", "FIELD")
    return user(id_, "FIELD", line, "SwitchedOCP.vector_field", *words, **kw)


def field_returns(id_, value, *words, **kw):
    """A vector field that returns ``value`` (the error names where it is defined)."""
    return user(
        id_,
        "FIELD",
        f"return {value}",
        "SwitchedOCP.vector_field",
        *words,
        defined="def vector_field",
        **kw,
    )


VF = "mode 'up' at t = 0"
USER_CASES = [
    # the vector field raises
    field("field-raises", 'raise ValueError("boom")', VF, "raised ValueError: boom"),
    field(
        "field-math-sqrt",
        'return [math.sqrt(z["v"]), 0.0]',
        "raised TypeError: Implicit conversion of Pyomo numeric value",
        "pyo.sqrt",
    ),
    field(
        "field-math-exp-of-control",
        'return [z["v"], math.exp(u["u"]) if k == "up" else 0.0]',
        "raised TypeError: Implicit conversion",
        "not math's",
    ),
    field(
        "field-if-on-state",
        'return [z["v"], 1.0 if z["x"] > 0 else -1.0]',
        "raised PyomoException: Cannot convert non-constant Pyomo expression",
        "pyo.Expr_if",
    ),
    field(
        "field-numpy-sqrt",
        'return [np.sqrt(z["v"]), 0.0]',
        "raised",
        "Error",
    ),
    field(
        "field-key-error-state",
        'return [z["speed"], 0.0]',
        "raised KeyError: 'speed'",
        "z has the keys 'x', 'v'",
    ),
    field(
        "field-key-error-control",
        'return [z["v"], u["torque"] if k == "up" else 0.0]',
        "raised KeyError: 'torque'",
        "u has 'u'",
    ),
    field(
        "field-control-of-another-mode",
        'return [z["v"], u["u"]]',
        "mode 'brake' at t = 0",
        "raised KeyError: 'u'",
        "u is empty in this mode",
    ),
    field("field-zero-division", "return [z['v'], 1 / 0]", "raised ZeroDivisionError"),
    field(
        "field-attribute-error",
        'return [z["v"], m.no_such_param]',
        "raised AttributeError",
        "no_such_param",
    ),
    field("field-name-error", "return [z['v'], undefined_name]", "raised NameError"),
    field("field-sys-exit", "sys.exit(3)", "called sys.exit(3)"),
    field("field-multiline-message", 'raise ValueError("one\\ntwo\\n three")', "one two three"),
    user(
        "field-helper-raises",
        "HELPER",
        'raise RuntimeError("deep inside")',
        "SwitchedOCP.vector_field",
        "raised RuntimeError: deep inside",
        at="HELPER",
    ),
    field(
        "field-error-at-an-inner-point",
        'return [z["v"], 1 / (t - 1.0)]',
        "mode 'up' at t = 1",
        "raised ZeroDivisionError",
        started=True,
    ),
    # the vector field returns what is not a list of values
    field_returns("field-returns-none", "None", VF, "returned None", "a list of 2 entries"),
    field_returns("field-returns-string", '"fast"', "returned 'fast' (a str)"),
    field_returns("field-returns-dict", '{"x": 1.0, "v": 0.0}', "(a dict)", "in the order"),
    field_returns("field-returns-number", "1.0", "returned 1.0 (a float)"),
    field_returns("field-returns-short-list", '[z["v"]]', "returned 1 entries for 2 states"),
    field_returns("field-returns-long-list", '[z["v"], 0.0, 1.0]', "returned 3 entries"),
    field_returns("field-returns-none-entry", "[None, 0.0]", "returned None as dx/dt"),
    field_returns("field-returns-string-entry", '[z["v"], "a"]', "'a' (a str) as dv/dt"),
    field_returns("field-returns-comparison", '[z["v"] >= 0, 0.0]', "a comparison"),
    field_returns("field-returns-nan", '[float("nan"), 0.0]', "nan, not a finite number"),
    field_returns("field-returns-bool", "[True, 0.0]", "True (a bool)"),
    field_returns("field-returns-indexed-var", "[m.z, 0.0]", "the whole indexed component z"),
    field_returns("field-returns-generator", '(e for e in [z["v"], 0.0])', "returned a generator"),
    # the running cost, path cost, terminal cost, declare
    user(
        "cost-returns-none",
        "COST",
        "return None",
        "SwitchedOCP.running_cost",
        VF,
        "returned None",
        "a number or a Pyomo expression",
        defined="def running_cost",
    ),
    user(
        "cost-returns-string",
        "COST",
        'return "cheap"',
        "SwitchedOCP.running_cost",
        "'cheap' (a str)",
        defined="def running_cost",
    ),
    user(
        "cost-returns-list",
        "COST",
        "return [1.0]",
        "SwitchedOCP.running_cost",
        "[1.0] (a list)",
        defined="def running_cost",
    ),
    user(
        "cost-raises",
        "COST",
        'raise ArithmeticError("no cost")',
        "SwitchedOCP.running_cost",
        VF,
        "raised ArithmeticError: no cost",
        at="COST",
    ),
    user(
        "cost-math-exp",
        "COST",
        'return math.exp(u["u"]) if k == "up" else 0.0',
        "SwitchedOCP.running_cost",
        "raised TypeError: Implicit conversion",
        at="COST",
    ),
    user(
        "path-cost-raises",
        "EXTRA",
        'target=(0.5, 0.0), path_cost=lambda m, t, z: z["speed"] ** 2,',
        "SwitchedOCP.path_cost",
        "at t = 0",
        "raised KeyError: 'speed'",
        at="EXTRA",
    ),
    user(
        "path-cost-returns-none",
        "EXTRA",
        "target=(0.5, 0.0), path_cost=lambda m, t, z: None,",
        "SwitchedOCP.path_cost",
        "returned None",
        defined="EXTRA",
    ),
    user(
        "terminal-cost-returns-string",
        "EXTRA",
        'target=(0.5, 0.0), terminal_cost=lambda m, z: "far",',
        "SwitchedOCP.terminal_cost",
        "returned 'far' (a str)",
        defined="EXTRA",
    ),
    user(
        "terminal-cost-raises",
        "EXTRA",
        "target=(0.5, 0.0), terminal_cost=lambda m, z: z[0],",
        "SwitchedOCP.terminal_cost",
        "raised KeyError: 0",
        "z has the keys 'x', 'v'",
        at="EXTRA",
    ),
    user(
        "declare-raises",
        "DECLARE",
        "m.gain = pyo.Param(initialize=undefined_value)",
        "SwitchedOCP.declare",
        "raised NameError",
        "undefined_value",
        at="DECLARE",
    ),
    user(
        "declare-takes-a-builder-name",
        "DECLARE",
        "m.f = pyo.Param(initialize=1.0)",
        "SwitchedOCP.declare",
        "adds m.f",
        "a name the builder or the discretization uses later",
        defined="def declare",
    ),
    user(
        "declare-replaces-a-builder-component",
        "DECLARE",
        "m.z0 = pyo.Param(initialize=1.0)",
        "SwitchedOCP.declare",
        "replaces m.z0",
        defined="def declare",
    ),
    # problem() itself
    user(
        "problem-raises",
        "PROBLEM",
        'raise LookupError("no such case")',
        "problem() raised LookupError: no such case",
        at="PROBLEM",
    ),
    user(
        "problem-sys-exit", "PROBLEM", "sys.exit(0)", "problem() called sys.exit(0)", at="PROBLEM"
    ),
    user(
        "problem-bad-declaration",
        "PROBLEM",
        'states = ("x", "x")',
        "SwitchedOCP.states: names must be unique; repeated: x",
        "(at {file}:",  # the SwitchedOCP(...) call in problem(), not the dataclass's code
    ),
    user(
        "problem-state-named-t",
        "PROBLEM",
        'states = ("t", "v")',
        "SwitchedOCP.states: the state 't' collides with the column 't' of solution.csv",
    ),
    user(
        "problem-needs-an-argument",
        "SIGNATURE",
        "def problem(case):",
        "key 'problem'",
        "must take no arguments",
        "problem(case)",
        defined="def problem",
    ),
    # the import
    user(
        "import-sys-exit-0",
        "META",
        'META = {"N": 4}\nsys.exit(0)',
        "calls sys.exit(0) on import",
        "defines problem() and META",
    ),
    user(
        "import-raises",
        "META",
        'META = {"N": 4}\nraise RuntimeError("not\\nnow")',
        "fails on import: RuntimeError: not now",
    ),
    user("import-syntax-error", "META", "META = {'N': 4", "fails on import: SyntaxError"),
    # the closed loop's plant: a field that changes with t in Python code
    field(
        "run-field-branches-on-t",
        'return [z["v"], 1.0 if t < 1.0 else -1.0]',
        "mode 'up' changes with t",
        "cannot evaluate it at its own time",
        "raised PyomoException",
        argv=RUN_FILE,
    ),
    field(
        "run-field-math-sin-of-t",
        'return [z["v"], math.sin(t)]',
        "changes with t",
        "raised TypeError: Implicit conversion",
        argv=RUN_FILE,
    ),
    user(
        "run-field-reads-the-value-of-t",
        "FIELD",
        'return [z["v"], pyo.value(t)]',
        "changes with t",
        "other values than with t a number",
        argv=RUN_FILE,
    ),
    field("run-field-raises", 'raise ValueError("boom")', "raised ValueError: boom", argv=RUN_FILE),
]


def _user_file(case: UserCase) -> tuple[str, dict[str, int]]:
    """The edited file and the line numbers of its markers (and of its ``def`` lines)."""
    lines = USER_FILE.splitlines()
    (i,) = [n for n, text in enumerate(lines) if text.endswith(f"# {case.marker}")]
    indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
    new = [indent + part if part else part for part in case.line.split("\n")]
    new[-1] += f"  # {case.marker}"
    lines[i : i + 1] = new
    where = {}
    for n, text in enumerate(lines, start=1):
        if "  # " in text:
            where.setdefault(text.rsplit("  # ", 1)[1], n)
        if text.startswith("def "):
            where[text.split("(")[0]] = n
    return "\n".join(lines) + "\n", where


@pytest.mark.parametrize("case", USER_CASES)
def test_problem_file_error_is_the_users(case: UserCase, tmp_path, monkeypatch, capsys):
    if not case.started:
        from wmr_ocp.switched.files import commands

        def refuse(*args, **kwargs):
            raise AssertionError("the broken problem file got as far as solving")

        monkeypatch.setattr(commands, "solve_problem", refuse)
        monkeypatch.setattr(commands, "run_problem", refuse)
    monkeypatch.chdir(tmp_path)
    text, where = _user_file(case)
    path = tmp_path / "user_problem.py"
    path.write_text(text)
    argv = [a.format(file=path, tmp=tmp_path) for a in case.argv]
    code = run_main(argv)
    out, err = capsys.readouterr()
    fragments = [str(path), *(w.format(file=path) for w in case.words)]
    if case.at:
        fragments.append(f"(at {path}:{where[case.at]})")
    if case.defined:
        fragments.append(f"(defined at {path}:{where[case.defined]})")
    assert_one_error_line(code, out, err, *fragments)
    if not case.started:
        assert out == "" and not (tmp_path / "out").exists()


def test_problem_file_corpus_size():
    """Issue 18 asks for at least 40 cases of user code and its neighbours."""
    assert len(USER_CASES) >= 40
    ids = [p.id for p in USER_CASES]
    assert len(set(ids)) == len(ids), "case ids must be unique"


def test_keyboard_interrupt_in_a_problem_file_stays_an_interrupt(tmp_path, capsys):
    """A KeyboardInterrupt raised while the file is imported cannot be told from a Ctrl-C
    during the import: it stays one (exit 130, one line), as everywhere else."""
    path = tmp_path / "interrupts.py"
    path.write_text("raise KeyboardInterrupt\n")
    code = run_main(["solve", str(path), "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 130 and out == "" and "Traceback" not in err
    assert err == "wmr-ocp: interrupted; nothing was written\n"


def test_study_of_a_broken_problem_file_is_the_users(tmp_path, capsys):
    """A study names the problem file; the file's own error names its function and line."""
    case = UserCase("FIELD", 'raise ValueError("boom")', ())
    text, where = _user_file(case)
    (tmp_path / "p.py").write_text(text)
    study = tmp_path / "s.toml"
    study.write_text(f'problem = "p.py"\nN = [4]\n{EMBEDDED}')
    code = run_main(["study", str(study), "--out", str(tmp_path / "out"), "--quiet"])
    out, err = capsys.readouterr()
    assert_one_error_line(
        code,
        out,
        err,
        str(tmp_path / "p.py"),
        "SwitchedOCP.vector_field",
        "raised ValueError: boom",
        f"(at {tmp_path / 'p.py'}:{where['FIELD']})",
    )


# --------------------------------------------------------------------------------------
# Sweep 3: the Python front door (wmr_ocp.switched) misused, and what the new command-line
# surfaces (run --realization cia, solve --rounding/--switch-times) must not lose.

LOTKA = str(ROOT / "examples" / "lotka_volterra_fishing.py")


@pytest.fixture(scope="module")
def lotka():
    from wmr_ocp.switched import load_problem

    return load_problem(LOTKA)


def _plant(ocp, **kw):
    from wmr_ocp.switched import VectorFieldPlant

    return VectorFieldPlant(ocp, **kw)


def _loop(pf, **kw):
    from wmr_ocp.switched import ClosedLoop, make_policy, solver_config

    policy = kw.pop("policy", None) or make_policy("converged", solver_config("ipopt"))
    kw.setdefault("start", "linear")
    return ClosedLoop(pf.build(4), _plant(pf.declaration()), policy, **kw)


def _solve(pf, solver="cfg", model="m", **kw):
    from wmr_ocp.switched import solve, solver_config

    m = {"m": lambda: pf.build(4), "none": lambda: None, "ocp": pf.declaration}[model]()
    cfg = solver_config("ipopt") if solver == "cfg" else solver
    return solve(m, cfg, kw.pop("start", "linear"), **kw)


def _cia(*args, **kw):
    from wmr_ocp.switched import cia

    return cia(*args, **kw)


def _cia_c(**c):
    from wmr_ocp.switched import CIAConstraints

    return CIAConstraints(**c)


def _violations(*args):
    from wmr_ocp.switched.solving.cia import schedule_violations

    return schedule_violations(*args)


def _running(*args):
    from wmr_ocp.switched.solving.cia import RunningCIA

    return RunningCIA(*args)


def _sur(*args):
    from wmr_ocp.switched import sum_up_rounding

    return sum_up_rounding(*args)


def _pieces(*args):
    from wmr_ocp.switched import duty_cycle_pieces

    return duty_cycle_pieces(*args)


def _policy(*args, **kw):
    from wmr_ocp.switched import make_policy

    return make_policy(*args, **kw)


def _run_loop(pf, solver, **kw):
    from wmr_ocp.switched import run_closed_loop

    return run_closed_loop(pf.build(4), solver, _plant(pf.declaration()), steps=1, **kw)


def _cfg():
    from wmr_ocp.switched import solver_config

    return solver_config("ipopt")


A6 = [[0.3, 0.7], [0.5, 0.5], [1.0, 0.0], [0.3, 0.7], [0.5, 0.5], [1.0, 0.0]]
NAN = float("nan")

# (id, call(pf) -> raises, fragments of the message). Each was a traceback (AttributeError,
# TypeError, ValueError from numpy or scipy) or silently accepted nonsense before sweep 3.
API_CASES = [
    ("plant-ocp-none", lambda pf: _plant(None), ("SwitchedOCP", "NoneType")),
    ("plant-ocp-path", lambda pf: _plant(LOTKA), ("SwitchedOCP", "str")),
    ("plant-z0-nan", lambda pf: _plant(pf.declaration(), z0=[NAN, 1.0]), ("z0", "finite")),
    ("plant-z0-text", lambda pf: _plant(pf.declaration(), z0="ab"), ("z0", "numbers")),
    ("plant-rtol-negative", lambda pf: _plant(pf.declaration(), rtol=-1.0), ("rtol", "> 0")),
    ("plant-rtol-nan", lambda pf: _plant(pf.declaration(), rtol=NAN), ("rtol", "finite")),
    ("plant-atol-bool", lambda pf: _plant(pf.declaration(), atol=True), ("atol",)),
    (
        "plant-pieces-not-a-list",
        lambda pf: _plant(pf.declaration()).apply(5),
        ("in a list of pieces", "got int"),
    ),
    (
        "plant-piece-bool-times",
        lambda pf: _plant(pf.declaration()).apply([("idle", False, True, {})]),
        ("numbers t0", "t1"),
    ),
    (
        "plant-unknown-control",
        lambda pf: _plant(pf.declaration()).apply([("idle", 0.0, 1.0, {"u": 1.0})]),
        ("mode idle has no control 'u'", "none"),
    ),
    ("policy-solver-name", lambda pf: _policy("budget", "ipopt"), ("SolverConfig", "str")),
    ("policy-solver-none", lambda pf: _policy("converged", None), ("SolverConfig", "NoneType")),
    (
        "policy-step-options-dict",
        lambda pf: _policy("converged", _cfg(), step_options={"max_iter": 3}),
        ("step_options", "function", "dict"),
    ),
    (
        "loop-policy-name",
        lambda pf: _loop(pf, policy="converged"),
        ("StepPolicy", "make_policy", "str"),
    ),
    ("loop-window-bool", lambda pf: _loop(pf, window=True), ("window", ">= 1")),
    ("loop-deadline-bool", lambda pf: _loop(pf, deadline=True), ("deadline", "> 0")),
    (
        "loop-penalty-no-weights",
        lambda pf: _loop(pf, formulation="penalty", penalty_weights=[]),
        ("penalty_weights", "non-empty"),
    ),
    ("run-loop-solver-name", lambda pf: _run_loop(pf, "ipopt"), ("SolverConfig", "str")),
    ("run-loop-solver-none", lambda pf: _run_loop(pf, None), ("SolverConfig", "NoneType")),
    (
        "run-loop-unknown-option",
        lambda pf: _run_loop(pf, _cfg(), windw=3),
        ("unknown option 'windw'", "window"),
    ),
    ("solve-model-none", lambda pf: _solve(pf, model="none"), ("not discretized",)),
    ("solve-declaration", lambda pf: _solve(pf, model="ocp"), ("not discretized",)),
    ("solve-solver-name", lambda pf: _solve(pf, solver="ipopt"), ("SolverConfig", "str")),
    (
        "solve-workers-zero",
        lambda pf: _solve(pf, start="multistart:2", workers=0),
        ("workers", ">= 1", "0"),
    ),
    ("solve-workers-text", lambda pf: _solve(pf, workers="2"), ("workers", "'2'")),
    (
        "solve-penalty-no-weights",
        lambda pf: _solve(pf, formulation="penalty", penalty_weights=()),
        ("penalty_weights", "non-empty"),
    ),
    ("cia-alpha-text", lambda pf: _cia("ab", 1.0), ("alpha must be numbers",)),
    ("cia-h-text", lambda pf: _cia(A6, "1"), ("h must be numbers", "string")),
    (
        "cia-constraints-dict",
        lambda pf: _cia(A6, 1.0, {"max_switches": 1}),
        ("CIAConstraints", "dict"),
    ),
    ("cia-time-limit-zero", lambda pf: _cia(A6, 1.0, time_limit=0), ("time_limit", "> 0")),
    ("cia-time-limit-nan", lambda pf: _cia(A6, 1.0, time_limit=NAN), ("time_limit", "nan")),
    (
        "cia-milp-time-limit-negative",
        lambda pf: _cia(A6, 1.0, method="milp", time_limit=-1.0),
        ("time_limit", "> 0"),
    ),
    (
        "cia-forbidden-not-a-pair",
        lambda pf: _cia(A6, 1.0, _cia_c(forbidden=[0])),
        ("forbidden", "pairs of mode indices"),
    ),
    ("cia-unknown-option", lambda pf: _cia(A6, 1.0, foo=1), ("unknown option 'foo'", "node_limit")),
    (
        "cia-milp-option-of-bnb",
        lambda pf: _cia(A6, 1.0, method="milp", incumbent=None),
        ("'incumbent'", "mip_rel_gap"),
    ),
    ("running-cia-no-modes", lambda pf: _running([1.0, 1.0], 0), ("n_modes", ">= 1")),
    ("running-cia-h-nan", lambda pf: _running([1.0, NAN], 2), ("h must be",)),
    ("violations-empty", lambda pf: _violations([], 1.0, None), ("at least one interval",)),
    (
        "violations-h-nan",
        lambda pf: _violations([0, 1, 0], NAN, _cia_c(min_dwell=1.0)),
        ("h must be", "> 0"),
    ),
    ("sur-nan", lambda pf: _sur([[NAN, 1.0], [0.5, 0.5]]), ("not finite",)),
    ("sur-one-row", lambda pf: _sur([0.5, 0.5]), ("(N, K)", "(2,)")),
    ("sur-text", lambda pf: _sur("ab"), ("must be numbers",)),
    ("sur-h-negative", lambda pf: _sur(A6, -1.0), ("h must be", "> 0")),
    ("sur-h-wrong-size", lambda pf: _sur(A6, [1.0, 2.0]), ("one per row of alpha (6)",)),
    ("duty-cycle-nan", lambda pf: _pieces([NAN, 1.0], 0.0, 1.0), ("finite numbers",)),
    ("duty-cycle-reversed", lambda pf: _pieces([0.5, 0.5], 1.0, 0.0), ("t0 < t1",)),
]


@pytest.mark.parametrize(("call", "words"), [pytest.param(c, w, id=i) for i, c, w in API_CASES])
def test_front_door_misuse_is_a_clear_error(call, words, lotka):
    from wmr_ocp.errors import WmrOcpError

    with pytest.raises(WmrOcpError) as info:
        call(lotka)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_run_steps_above_N_run_them_all_for_a_scenario(tree, monkeypatch, capsys):
    """``--steps`` stops after that many steps: above N it runs all N, for a scenario as for
    a problem file (it was an error naming ``steps``, not the flag, after the model was
    built)."""
    import wmr_ocp.hilare.mpc

    seen = {}

    def record(sc, cfg, **kw):
        seen["steps"] = kw["steps"]
        raise KeyboardInterrupt

    monkeypatch.setattr(wmr_ocp.hilare.mpc, "run_mpc", record)
    code = run_main(["run", CASE1, "--N", "2", "--steps", "3", "--quiet", "--no-plot"])
    assert code == 130 and seen == {"steps": 2}


def test_interrupted_rounding_keeps_the_relaxed_solve(tmp_path, monkeypatch, capsys):
    """A Ctrl-C during the rounding or the switching times (``--rounding cia
    --switch-times``, which may take long) keeps the relaxed solve's ``summary.json`` and
    says so (it said "nothing was written" beside solution.csv, and lost the summary)."""
    import json

    from wmr_ocp.switched.files import commands

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(commands, "switched_schedule", interrupted)
    out = tmp_path / "out"
    argv = ["solve", LOTKA, "--N", "4", "--start", "linear", "--no-plot", "--out", str(out)]
    code = run_main([*argv, "--rounding", "cia", "--max-switches", "1", "--switch-times"])
    _, err = capsys.readouterr()
    assert code == 130 and "Traceback" not in err
    assert err == (
        f"wmr-ocp: interrupted; kept {out}/solution.csv and {out}/summary.json (the relaxed "
        "solve)\n"
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] and "rounding" not in summary


def test_a_failed_resolve_says_its_status():
    from wmr_ocp.hilare.cli_problem import _num

    assert _num(None, "internalSolverError") == "failed (internalSolverError)"
    assert _num(None) == "failed" and _num(1.5, "x") == "1.5"


def test_median_step_is_of_the_steps_after_the_first():
    """The real-time figures are the steps after the first (a cold first plan): the median
    with it could exceed the p95 without it (``median 0.315 s, p95 0.302 s``)."""
    from wmr_ocp.switched import ClosedLoopRun

    rows = [
        {"solve_time_s": t, "fallback": False, "solve": "step", "late": False}
        for t in (5.0, 0.1, 0.2, 0.3)
    ]
    s = ClosedLoopRun(plant=None, steps=rows).summary()
    assert s["median_step_s"] == pytest.approx(0.2)
    assert s["median_step_s"] <= s["p95_step_s"] <= s["max_step_after_first_s"]
    one = ClosedLoopRun(plant=None, steps=rows[:1]).summary()
    assert one["median_step_s"] == 5.0


def test_ctrl_c_during_the_imports_is_an_interrupt(monkeypatch, capsys):
    """The command's imports take seconds: a Ctrl-C in them ends in the interrupt's one
    line and 130, not a KeyboardInterrupt traceback."""
    import importlib.abc

    import wmr_ocp.cli

    class Interrupted(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "wmr_ocp.hilare.cli":
                raise KeyboardInterrupt
            return None

    monkeypatch.delitem(sys.modules, "wmr_ocp.hilare.cli")
    monkeypatch.setattr(sys, "meta_path", [Interrupted(), *sys.meta_path])
    assert wmr_ocp.cli.main(["solve", CASE1]) == 130
    assert capsys.readouterr().err == "wmr-ocp: interrupted; nothing was written\n"


def test_a_missing_step_time_is_not_printed_as_zero():
    """A one-step run has no steps after the first: its line says so, not ``0.000 s``."""
    from wmr_ocp.hilare.cli_args import seconds_text

    assert seconds_text(None) == "none" and seconds_text(0.0125) == "0.013 s"


def test_pyomo_error_lines_of_an_interrupt_are_dropped():
    """An interrupt inside Pyomo's ``value()`` made it log ``ERROR: evaluating object as
    numeric value: ...`` beside the interrupt's own line; other errors stay."""
    import logging

    from wmr_ocp import interrupts

    seen = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append(record.getMessage())

    log = logging.getLogger("pyomo.common.numeric_types")
    handler = Keep()
    log.addHandler(handler)
    try:
        with interrupts.handled():
            interrupts._pending.append(2)  # as the handler records a SIGINT
            log.error("evaluating object as numeric value: defect[x0,4.8]")
            interrupts._pending.clear()
            log.error("a real error")
    finally:
        log.removeHandler(handler)
    assert seen == ["a real error"]


def test_switching_times_on_another_scheme_say_their_rule(tmp_path, capsys):
    """The switching-time problem is discretized by the midpoint rule whatever --scheme:
    beside a backward-Euler schedule its value looked like a worsening (0.32 -> 3.77)."""
    out = tmp_path / "out"
    argv = ["solve", LOTKA, "--N", "4", "--start", "linear", "--no-plot", "--out", str(out)]
    code = run_main([*argv, "--scheme", "backward_euler", "--switch-times"])
    said = capsys.readouterr().out.strip().splitlines()[-1]
    assert code == 0 and "switching times optimized: " in said
    assert "(midpoint rule, not backward_euler)" in said
