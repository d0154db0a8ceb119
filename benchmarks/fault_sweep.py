"""Fault sweep (issue 28): bad input, failing writes, interrupts and odd results, each
case in a process of its own, judged against what the command should do.

The bar: 0 tracebacks, 0 silent wrong results, 0 hangs. Each case runs ``wmr-ocp ...``
(or a short ``python -c`` snippet of the API) in its own temporary folder (outputs go to
``$TMP/out``, never into the repository), with a wall-clock timeout (a timeout is a
HANG), optional resource limits (``RLIMIT_AS``, ``RLIMIT_FSIZE``, set in ``preexec_fn``)
and signals (SIGINT to its process group, as a terminal's Ctrl-C is; SIGTERM to the
command's process, as ``kill PID``), and one expectation:

* ``error``: a non-zero exit with a short message (no traceback) of which one line
  names the offending thing (the file, key, flag or value; substrings given per case);
* ``ok``: exit 0, no traceback, and a check of the outputs passes (``summary.json``
  values, CSV files present, whole and consistent);
* ``honest``: either outcome, if nothing it says is false (exit 0 only with a summary
  that says ``target_reached: false`` where the target cannot be reached; a write that
  failed must fail the command; ...);
* ``interrupt``: SIGINT (or SIGTERM) after a delay: exit 130 with a one-line message and
  no traceback or other lines (``Process SpawnProcess-2:``, ``Exception ignored``); exit
  0 is fine only if the command had ended before the signal.

Every case is classified:

=============  ==================================================================
PASS           as expected
TRACEBACK      "Traceback" in its output
HANG           no end within the timeout, or processes of its group left running
SILENT_WRONG   exit 0 where an error was due, or a check of the outputs failed
WRONG_ERROR    a non-zero exit whose message does not name the thing (or an error
               where success was due)
NOISE          as expected, but solver chatter that should not reach the user
               (``W1002``, ``Setting Var``, ``overconstrained``; CasADi's
               ``WARNING("KeyboardInterruptException")`` after a Ctrl-C): not a
               failure of the bar
SETUP_ERROR    the sweep itself could not prepare the case
=============  ==================================================================

The cases cover (``--list`` names them; their group is the first part of the name):
targets a horizon cannot reach, ``Solution.from_model`` of a model never solved, plants
that return NaN, inf or a state of the wrong length or raise, unusual names, huge ``T``
and ``N`` under a 3 GiB address space, writes that fail (read-only folders, ``/dev/full``,
file-size limits), logs cut mid-run, corrupt rows of a study's store, Ctrl-C at various
delays, every solver with every start strategy against its ``--start linear``, bad input
on the newer flags, META keys and TOML keys, and solver noise.

Run it from the repository (about 10 minutes with ``--jobs 2`` on 2 cores)::

    python benchmarks/fault_sweep.py --jobs 2                # everything
    python benchmarks/fault_sweep.py --only 06-writes,07-cut # a subset (substrings of names)
    python benchmarks/fault_sweep.py --list                  # the cases, not run
    python benchmarks/fault_sweep.py --show 04-names-emoji   # one case's command in full
    python benchmarks/fault_sweep.py --out /tmp/sweep --keep # keep every case's folder

It prints a table of classes by group, the totals, and for every case that did not pass
its command, outcome and the first lines of its output; ``fault_sweep.csv`` (case, class,
expectation, outcome, seconds, first line of stderr, ...) goes into ``--out`` (a
temporary folder by default); with ``--keep`` each case's folder (``--out``/cases/) keeps
its outputs and ``stdout.txt``, ``stderr.txt``. Problem files of the cases are
``benchmarks/fault_cases/spec_problem.py`` (a small cart whose declaration and META are
set by the JSON in ``WMR_FAULT_SPEC``, shown in each command) and the gallery's; studies
are ``benchmarks/fault_cases/*.toml``. Read-only folders are made with ``chattr +i``
(the sweep runs as root, whom permissions do not stop). The plan and translation caches
go to ``--out``/cache (``WMR_OCP_CACHE``), not to ``~/.cache``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import itertools
import json
import math
import os
import re
import resource
import shlex
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIX = REPO / "benchmarks" / "fault_cases"
SPEC = str(FIX / "spec_problem.py")
FISH = str(REPO / "examples" / "lotka_volterra_fishing.py")
MULTI = str(REPO / "examples" / "lotka_volterra_multimode.py")
CATALYST = str(REPO / "examples" / "catalyst_mixing.py")
ROCKET = str(REPO / "examples" / "rocket_car.py")
REFRACTION = str(REPO / "examples" / "refraction.py")
SLIDING = str(REPO / "examples" / "filippov_sliding.py")
CASE1 = str(REPO / "models" / "case1.toml")
TINY_STUDY = str(FIX / "tiny_study.toml")
SLOW_STUDY = str(FIX / "slow_study.toml")
WMR = shutil.which("wmr-ocp") or "wmr-ocp"
GIB = 2**30

CLASSES = (
    "PASS",
    "TRACEBACK",
    "HANG",
    "SILENT_WRONG",
    "WRONG_ERROR",
    "NOISE",
    "SETUP_ERROR",
)


# --------------------------------------------------------------------------- the cases


@dataclass
class Case:
    """One fault: a command, how to prepare it, what it must do.

    ``argv`` and ``env`` values may hold ``{tmp}``, the case's folder (its cwd).
    ``names``: one line of the output must contain every entry (each entry: alternatives
    separated by ``|``). ``check(outcome)`` returns what is wrong, or None.
    """

    name: str
    argv: list[str]
    expect: str  # error | ok | honest | interrupt
    names: tuple[str, ...] = ()
    check: Callable[[Outcome], str | None] | None = None
    spec: dict | None = None  # WMR_FAULT_SPEC of benchmarks/fault_cases/spec_problem.py
    env: dict[str, str] = field(default_factory=dict)
    setup: Callable[[Path], None] | None = None
    about: str = ""  # what setup does / why, for the report
    timeout: float = 120.0
    mem_gib: float | None = None  # RLIMIT_AS
    fsize: int | None = None  # RLIMIT_FSIZE [bytes]
    signals: tuple[tuple[float, int], ...] = ()  # (seconds after start, signal)
    noise: tuple[str, ...] = ()
    stdout_to: str | None = None  # a path for stdout instead of a pipe (/dev/full)

    @property
    def group(self) -> str:
        return "-".join(self.name.split("-")[:2])


@dataclass
class Outcome:
    """What a case's process did."""

    case: Case
    tmp: Path
    rc: int | None
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool = False
    signalled: list[float] = field(default_factory=list)
    leftover: int = 0

    @property
    def out(self) -> Path:
        return self.tmp / "out"

    @property
    def text(self) -> str:
        return self.stdout + "\n" + self.stderr

    @property
    def lines(self) -> list[str]:
        return significant(self.stdout) + significant(self.stderr)


@dataclass
class Result:
    case: Case
    klass: str
    outcome: str
    seconds: float
    first_line: str
    detail: str
    lines: list[str]


_TQDM = re.compile(r"\d+%\||\|\s*\d+/\d+ \[|\d+/\d+ \[\d")


def significant(text: str) -> list[str]:
    """The lines of an output, progress bars left out."""
    return [s.strip() for s in re.split(r"[\r\n]", text) if s.strip() and not _TQDM.search(s)]


def spec_env(spec: dict) -> str:
    return json.dumps(spec, ensure_ascii=False)


# --------------------------------------------------------------------------- checks


def read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def summary(o: Outcome) -> dict | None:
    s = read_json(o.out / "summary.json")
    return s if isinstance(s, dict) else None


def read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path.name} is empty")
    return rows[0], rows[1:]


def table_problem(path: Path) -> str | None:
    """Why a CSV file is not a whole table with unique columns, or None."""
    try:
        header, rows = read_table(path)
    except (OSError, ValueError, csv.Error) as exc:
        return f"{path.name} unreadable: {exc}"
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        return f"{path.name} has duplicate columns {dup}"
    bad = [i for i, r in enumerate(rows) if len(r) != len(header)]
    if bad:
        return f"{path.name} row {bad[0] + 1} has {len(rows[bad[0]])} fields for {len(header)}"
    return None


def tables_ok(o: Outcome) -> str | None:
    for p in sorted(o.out.glob("*.csv")):
        if problem := table_problem(p):
            return problem
    return None


def first(*checks: Callable[[Outcome], str | None]) -> Callable[[Outcome], str | None]:
    """The first problem of several checks."""

    def run(o: Outcome) -> str | None:
        for c in checks:
            if (problem := c(o)) is not None:
                return problem
        return None

    return run


def when_ok(check: Callable[[Outcome], str | None]) -> Callable[[Outcome], str | None]:
    """A check of the outputs of a command that exited 0 (a failure is judged by names)."""
    return lambda o: check(o) if o.rc == 0 else None


def solve_outputs(plot: bool = True) -> Callable[[Outcome], str | None]:
    def run(o: Outcome) -> str | None:
        s = summary(o)
        if s is None:
            return "no readable summary.json"
        if not (o.out / "solution.csv").is_file():
            return "no solution.csv"
        if plot and not (o.out / "plan.png").is_file():
            return "no plan.png"
        if o.rc == 0 and s.get("success") is False:
            return f"exit 0 but summary success false ({s.get('status')})"
        return tables_ok(o)

    return run


def run_outputs(o: Outcome) -> str | None:
    s = summary(o)
    if s is None:
        return "no readable summary.json"
    for f in ("steps.csv", "trajectory.csv"):
        if not (o.out / f).is_file():
            return f"no {f}"
    if problem := tables_ok(o):
        return problem
    _, rows = read_table(o.out / "steps.csv")
    if len(rows) != s.get("steps"):
        return f"steps.csv has {len(rows)} rows, summary.json says {s.get('steps')} steps"
    return logs_agree(o)


def logs_agree(o: Outcome) -> str | None:
    """steps.csv and trajectory.csv end at the same step: the plant's last sample lies in
    the last step's interval (after its start, at most at its end)."""
    sp, tp = o.out / "steps.csv", o.out / "trajectory.csv"
    if not sp.exists() and not tp.exists():
        return None
    if sp.exists() != tp.exists():
        return f"only {'steps.csv' if sp.exists() else 'trajectory.csv'} exists"
    try:
        sh, srows = read_table(sp)
        th, trows = read_table(tp) if tp.stat().st_size else ([], [])
        ts = [float(r[sh.index("t")]) for r in srows]
        tt = [float(r[th.index("t")]) for r in trows] if th else []
    except (OSError, ValueError, csv.Error, IndexError) as exc:
        return f"unreadable log: {exc}"
    reach = max(tt, default=None)
    if not ts:
        if reach:
            return f"steps.csv has no step but trajectory.csv reaches t = {reach:g}"
        return None
    t_last = ts[-1]
    if reach is None:
        return f"steps.csv has {len(ts)} steps (to t = {t_last:g}), trajectory.csv no sample"
    steps = [b - a for a, b in itertools.pairwise(ts)]
    h = max(steps, default=abs(t_last) or 1.0)  # (free final time: the steps differ)
    tol = 1e-9 * max(abs(t_last), h)
    if reach <= t_last + tol:
        return (
            f"steps.csv has {len(ts)} steps (the last from t = {t_last:g}), trajectory.csv "
            f"ends at t = {reach:g}: the plant's log lacks the last step"
        )
    if steps and reach > t_last + 2 * h:
        return (
            f"trajectory.csv reaches t = {reach:g}, past the end (about {t_last + h:g}) of "
            f"the last step in steps.csv ({len(ts)} steps)"
        )
    return None


def target_missed_said(o: Outcome) -> str | None:
    """An unreachable target: a summary (if exit 0) with target_reached false, and said."""
    if o.rc != 0:
        return None
    s = summary(o)
    if s is None:
        return "exit 0 without a readable summary.json"
    if s.get("target_reached") is not False:
        return f"target_reached is {s.get('target_reached')!r} (error {s.get('target_error')})"
    if "target is missed" not in o.text:
        return "no line says the target is missed"
    return None


def target_reached(o: Outcome) -> str | None:
    s = summary(o)
    if s is None:
        return "no readable summary.json"
    if s.get("target_reached") is not True:
        return f"target_reached is {s.get('target_reached')!r} (error {s.get('target_error')})"
    return None


def summary_has(**want) -> Callable[[Outcome], str | None]:
    """summary.json values: ``key=value`` or ``key=callable(value) -> bool``; dotted keys
    as ``a__b``."""

    def run(o: Outcome) -> str | None:
        s = summary(o)
        if s is None:
            return "no readable summary.json"
        for key, expected in want.items():
            v = s
            for part in key.split("__"):
                v = v.get(part) if isinstance(v, dict) else None
            good = expected(v) if callable(expected) else v == expected
            if not good:
                return f"summary.json {key.replace('__', '.')} = {v!r}"
        return None

    return run


def result_line(o: Outcome) -> dict | None:
    for line in o.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    return None


def api_result(test: Callable[[dict], str | None]) -> Callable[[Outcome], str | None]:
    def run(o: Outcome) -> str | None:
        if o.rc != 0:
            return None
        r = result_line(o)
        return "no RESULT line" if r is None else test(r)

    return run


def interrupt_problem(o: Outcome) -> str | None:
    """After a signal: exit 130, a line that says so, no junk."""
    junk = ("Exception ignored", "leaked", "Error in atexit", "Process SpawnProcess")
    if not o.signalled:
        return None if o.rc == 0 else f"ended before the signal with exit {o.rc}"
    if o.rc == 0:
        # The signal can land after the command's last line (its work done, its files
        # whole), while the process ends: exit 0 is then right.
        done = [ln for ln in o.stdout.splitlines() if ln.strip()][-1:]
        return None if done and "wrote " in done[0] else "exit 0 after the signal"
    if o.rc != 130:
        return f"exit {o.rc} after the signal (130 expected)"
    if not any("interrupted" in line for line in significant(o.stderr)):
        return "no line says it was interrupted"
    if bad := [j for j in junk if j in o.text]:
        return f"output has {bad[0]!r}"
    # (CasADi's WARNING("KeyboardInterruptException") line is solver noise: NOISE)
    if bad := [s for s in o.lines if "KeyboardInterrupt" in s and "Exception" not in s]:
        return f"output has {bad[0][:80]!r}"
    return None


def not_in_out(*files: str) -> Callable[[Outcome], str | None]:
    def run(o: Outcome) -> str | None:
        left = [f for f in files if (o.out / f).exists()]
        return f"{', '.join(left)} of the earlier run left in --out" if left else None

    return run


# --------------------------------------------------------------------------- set-ups


def immutable(path: Path) -> None:
    """Read-only even for root: ``chattr +i``."""
    subprocess.run(["chattr", "+i", str(path)], check=True, capture_output=True)


def make_out(tmp: Path) -> Path:
    out = tmp / "out"
    out.mkdir(exist_ok=True)
    return out


def copy_scenario(tmp: Path, edit_case=None, edit_robot=None, name="case1.toml") -> None:
    """case1.toml and hilare.toml copied into the case's folder, edited by regex
    substitutions ``[(pattern, replacement)]`` (raw bytes allowed)."""
    for src, edits, dst in (
        (REPO / "models" / name, edit_case, name),
        (REPO / "models" / "hilare.toml", edit_robot, "hilare.toml"),
    ):
        data = src.read_bytes()
        for pattern, repl in edits or ():
            new = re.sub(pattern, repl, data, count=1, flags=re.M)
            if new == data:
                raise RuntimeError(f"edit {pattern!r} changed nothing in {src.name}")
            data = new
        (tmp / dst).write_bytes(data)


_shared_lock = threading.Lock()
_shared: dict[str, object] = {}
_key_locks: dict[str, threading.Lock] = {}
WORK: Path = Path(tempfile.gettempdir())  # set in main()
BASE_ENV: dict[str, str] = {}


def shared(key: str, make: Callable[[], object]):
    """A value made once per sweep (a baseline), by whichever case needs it first."""
    with _shared_lock:
        lock = _key_locks.setdefault(key, threading.Lock())
    with lock:
        if key not in _shared:
            _shared[key] = make()
        return _shared[key]


def _study_base() -> Path:
    base = WORK / "shared" / "study_base"
    if base.exists():
        shutil.rmtree(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        cmd(f"study {{tiny_study}} --out {base} --executor serial --quiet"),
        capture_output=True,
        text=True,
        env=BASE_ENV,
        timeout=300,
    )
    if r.returncode != 0:
        raise RuntimeError(f"the baseline study failed: {r.stderr[-500:]}")
    return base


def study_copy(tmp: Path) -> sqlite3.Connection:
    base = shared("study_base", _study_base)
    shutil.copytree(base, tmp / "out")
    return sqlite3.connect(tmp / "out" / "results.sqlite")


def corrupt_rows(texts: list[str]) -> Callable[[Path], None]:
    """Replace the stored rows (in hash order) by these texts."""

    def setup(tmp: Path) -> None:
        db = study_copy(tmp)
        hashes = sorted(h for (h,) in db.execute("SELECT config_hash FROM runs"))
        for h, text in zip(hashes, texts, strict=False):
            db.execute(
                "UPDATE runs SET row = ? WHERE config_hash = ?",
                (text.replace("{hash}", h), h),
            )
        db.commit()
        db.close()

    return setup


def study_rerun(count: int, warn: bool = True) -> Callable[[Outcome], str | None]:
    """A study started again on a store with ``count`` unusable rows: said, run again,
    the table whole."""

    def run(o: Outcome) -> str | None:
        if warn and not any(
            "results.sqlite" in line and "run again" in line for line in significant(o.stderr)
        ):
            return "no line reports the corrupt rows"
        m = re.search(r"(\d+) runs now", o.stdout)
        if not m or int(m.group(1)) != count:
            return f"{m.group(1) if m else 'no'} runs re-run, {count} expected"
        return study_table_whole(o)

    return run


def study_table_whole(o: Outcome, runs: int = 4) -> str | None:
    p = o.out / "results.csv"
    if problem := table_problem(p):
        return problem
    header, rows = read_table(p)
    if len(rows) != runs:
        return f"results.csv has {len(rows)} rows, {runs} runs expected"
    for col in ("status", "objective", "config_hash", "method"):
        if col not in header:
            return f"results.csv has no column {col}"
        empty = [r for r in rows if not r[header.index(col)]]
        if empty:
            said = sorted({(r[header.index("method")], r[header.index("status")]) for r in empty})
            return f"results.csv has {len(empty)} rows with an empty {col} (method, status: {said})"
    db = sqlite3.connect(o.out / "results.sqlite")
    try:
        stored = {h: json.loads(t) for h, t in db.execute("SELECT config_hash, row FROM runs")}
    finally:
        db.close()
    for h, row in stored.items():
        if not isinstance(row, dict) or row.get("config_hash") != h:
            return f"stored row {h} is {str(row)[:60]!r} after the study"
    return None


# --------------------------------------------------------------------------- groups

PATHS = {
    "spec": SPEC,
    "fish": FISH,
    "multi": MULTI,
    "catalyst": CATALYST,
    "rocket": ROCKET,
    "refraction": REFRACTION,
    "sliding": SLIDING,
    "case1": CASE1,
    "tiny_study": TINY_STUDY,
    "slow_study": SLOW_STUDY,
}
MACROS = {"{out}": "--out {tmp}/out", "{q}": "--quiet --no-plot"}


def cmd(text: str) -> list[str]:
    """``wmr-ocp`` and a command line: ``{spec}``, ``{fish}``, ... name the fixtures
    (:data:`PATHS`), ``{out}`` is ``--out {tmp}/out``, ``{q}`` is ``--quiet --no-plot``;
    ``{tmp}`` (the case's folder) is filled in when the case runs."""
    for macro, expansion in MACROS.items():
        text = text.replace(macro, expansion)
    argv = [WMR]
    for token in shlex.split(text):
        for key, path in PATHS.items():
            token = token.replace("{" + key + "}", path)
        argv.append(token)
    return argv


def g01_targets() -> list[Case]:
    """A horizon too short for the target: a soft target missed is said in summary.json
    and in a line; a hard one fails the command."""
    short, hard = {"T": 0.05}, {"T": 0.05, "terminal": "hard"}
    said = ("target|nfeasib|failed",)
    c = []
    for name, line, spec in (
        ("soft-solve", "solve {spec} {out} {q}", short),
        ("soft-solve-w1e6", "solve {spec} {out} {q}", {**short, "terminal_weight": 1e6}),
        ("soft-solve-integer", "solve {spec} {out} {q} --integer --solver bonmin", short),
        ("soft-solve-cia-sto", "solve {spec} {out} {q} --rounding cia --max-switches 1 "
         "--switch-times", short),
        ("soft-solve-sqp", "solve {spec} {out} {q} --solver sqp", short),
        ("soft-partial-free", "solve {spec} {out} {q}", {**short, "target": [1.0, None]}),
        ("soft-run", "run {spec} {out} {q}", short),
        ("soft-run-sqp-rti", "run {spec} {out} {q} --solver sqp --mode rti", short),
        ("hard-run", "run {spec} {out} {q}", hard),
    ):  # fmt: skip
        c.append(Case(f"01-target-{name}", cmd(line), "honest", said, target_missed_said, spec))
    for name, line, spec in (
        ("hard-solve", "solve {spec} {out} {q}", hard),
        ("hard-solve-multistart", "solve {spec} {out} {q} --start multistart:3", hard),
        ("hard-solve-sqp", "solve {spec} {out} {q} --solver sqp", hard),
        ("hard-solve-sto", "solve {spec} {out} {q} --rounding cia --max-switches 1 "
         "--switch-times", hard),
        ("hard-free-time", "solve {spec} {out} {q}",
         {"T": 0.04, "terminal": "hard", "free_time": [0.01, 0.05]}),
    ):  # fmt: skip
        c.append(Case(f"01-target-{name}", cmd(line), "error", said, spec=spec))
    c += [
        Case("01-target-reachable-soft", cmd("solve {spec} {out} {q}"), "ok",
             check=target_reached, spec={}),
        Case("01-target-reachable-hard", cmd("solve {spec} {out} {q}"), "ok",
             check=target_reached, spec={"terminal": "hard"}),
        Case("01-target-reachable-hard-run", cmd("run {spec} {out} {q}"), "ok",
             check=run_outputs, spec={"terminal": "hard"}),
    ]  # fmt: skip
    return c


API_PRELUDE = '''
import json, math, sys
import numpy as np
import pyomo.environ as pyo
from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched import (Mode, Solution, SwitchedOCP, VectorFieldPlant, build_model,
    discretize, initialize_linear, run_closed_loop, solve, solver_config)


def cart():
    return SwitchedOCP(
        states=("x", "v"),
        modes=(Mode("push", {"u": (-1.0, 1.0)}), Mode("coast")),
        vector_field=lambda m, k, t, z, u: [z["v"], u["u"] if k == "push" else -0.1 * z["v"]],
        running_cost=lambda m, k, t, z, u: 0.1 * u["u"] ** 2 if k == "push" else 0.0,
        z0=(0.0, 0.0), T=3.0, target=(1.0, 0.0), terminal_weight=100.0)


def model(N=8, discretized=True, init=True):
    m = build_model(cart())
    if discretized:
        discretize(m, N)
        if init:
            initialize_linear(m)
    return m


class FaultPlant:
    """A VectorFieldPlant of the cart that goes wrong at the measurement of step `at`."""

    def __init__(self, fault, at):
        self.inner, self.fault, self.at, self.applied = VectorFieldPlant(cart()), fault, at, 0

    @property
    def t(self):
        return self.inner.t

    def state(self):
        z = self.inner.state()
        if self.applied < self.at:
            return z
        f = self.fault
        if f == "nan":
            z[0] = math.nan
        elif f == "inf":
            z[1] = math.inf
        elif f == "-inf":
            z[0] = -math.inf
        elif f == "short":
            return z[:1]
        elif f == "long":
            return np.append(z, 0.0)
        elif f == "empty":
            return []
        elif f == "none":
            return None
        elif f == "text":
            return "x=0, v=0"
        elif f == "complex":
            return z + 1j
        elif f == "huge":
            return z + 1e300
        elif f == "nested":
            return [list(z)]
        elif f == "state_raises":
            raise RuntimeError("sensor failure")
        return z

    def apply(self, pieces):
        if self.fault == "apply_raises" and self.applied + 1 >= self.at:
            raise RuntimeError("actuator failure")
        self.inner.apply(pieces)
        self.applied += 1
        if self.fault == "apply_nan" and self.applied == self.at:
            self.inner.z[:] = math.nan

    def frame(self):
        f = self.inner.frame()
        if self.applied >= self.at and self.fault == "frame_raises":
            raise RuntimeError("log failure")
        if self.applied >= self.at and self.fault == "frame_no_t":
            return f.drop(columns=["t"])
        return f


def loop(fault, at, out_dir="out"):
    run = run_closed_loop(model(), solver_config("ipopt", warm_start=True),
                          FaultPlant(fault, at), policy="budget", start="linear",
                          out_dir=out_dir)
    final = [float(v) for v in np.ravel(run.plant.inner.state())]
    print("RESULT", json.dumps({"steps": len(run.steps), "final": final}))


def solved():
    m = model()
    return m, solve(m, solver_config("ipopt"), "linear")


def report(m, out):
    sol = Solution.from_model(m)
    print("RESULT", json.dumps({"J_solution": sol.objective, "J_solve": out.result.objective}))


def guard(fn):
    try:
        fn()
    except (WmrOcpError, ValueError) as exc:
        print(f"ERROR: {type(exc).__name__}: {exc}", file=sys.stderr)
        sys.exit(1)
'''


def api(name: str, body: str, expect: str, names=(), check=None, about="") -> Case:
    """A case that runs ``body`` (Python, using :data:`API_PRELUDE`) in ``python -c``; a
    WmrOcpError or ValueError is printed as one line (exit 1), anything else is a
    traceback."""
    code = API_PRELUDE + "\n\ndef go():\n" + textwrap.indent(body.strip(), "    ")
    code += "\n\n\nguard(go)\n"
    return Case(name, [sys.executable, "-c", code], expect, names, check, about=about)


def same_objective(r: dict) -> str | None:
    a, b = r.get("J_solution"), r.get("J_solve")
    if a is None or b is None or not math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9):
        return f"Solution.objective {a} but the solve's {b}"
    return None


def g02_from_model() -> list[Case]:
    """``Solution.from_model`` of a model no solver has loaded a point into: a ValueError,
    never start values read as a solution."""
    named, same = ("from_model",), api_result(same_objective)
    return [
        api("02-from_model-never-solved", "Solution.from_model(model(init=False))", "error", named),
        api("02-from_model-initialized", "Solution.from_model(model())", "error", named),
        api("02-from_model-not-discretized", "Solution.from_model(model(discretized=False))",
            "error", named),
        api("02-from_model-none", "Solution.from_model(None)", "error", named),
        api("02-from_model-empty-model", "Solution.from_model(pyo.ConcreteModel())", "error",
            named),
        api("02-from_model-other-model", "solved()\nSolution.from_model(model())", "error",
            named, about="a model solved, then from_model of a fresh one of the same declaration"),
        api("02-from_model-after-solve", "report(*solved())", "ok", check=same),
        api("02-from_model-clone", "m, out = solved()\nreport(m.clone(), out)", "ok", check=same),
        api("02-from_model-reset-after-solve", "m, out = solved()\ninitialize_linear(m)\n"
            "report(m, out)", "honest", named, same,
            about="solved, then initialize_linear(m) puts start values back: from_model must "
            "not return them as the solution (debatable: the user reset the values)"),
        api("02-from_model-failed-solve", "m = model()\n"
            "out = solve(m, solver_config('ipopt', {'max_iter': 1}), 'linear')\nreport(m, out)",
            "honest", named, same,
            about="a solve stopped at max_iter = 1: if from_model returns, then that point"),
    ]  # fmt: skip


def g03_plants() -> list[Case]:
    """Plants that go wrong in the closed loop (the API): an error naming the plant and
    the step."""
    c = []
    faults = (
        ("nan", 3), ("nan", 0), ("inf", 2), ("-inf", 5), ("short", 2), ("long", 4), ("empty", 1),
        ("none", 2), ("text", 3), ("complex", 2), ("state_raises", 3), ("apply_raises", 3),
        ("apply_nan", 4), ("frame_raises", 2), ("frame_no_t", 2),
    )  # fmt: skip
    for fault, at in faults:
        # (apply and frame count their calls from 1; the loop's steps count from 0)
        step = at - 1 if fault in ("apply_raises", "frame_raises", "frame_no_t") else at
        c.append(api(f"03-plant-{fault}-at-{at}", f"loop({fault!r}, {at})", "error",
                     ("FaultPlant", f"step {step}"),
                     about=f"a plant with the fault {fault!r} from step {at} on: the error "
                     "names the plant (FaultPlant) and the step"))  # fmt: skip
    c += [
        api("03-plant-huge-state", "loop('huge', 2)", "honest", ("FaultPlant|step",),
            about="a finite state of 1e300: any end without a traceback"),
        api("03-plant-nested-list", "loop('nested', 2)", "ok",
            check=api_result(lambda r: None if r["steps"] == 8 else f"{r['steps']} steps"),
            about="[[x, v]]: the two numbers, nested; taken as the state"),
        Case("03-plant-file-blowup", cmd("run {spec} {out} {q}"), "honest",
             ("spec_problem.py|plant|step",), when_ok(run_outputs),
             {"field": "blowup", "z0": [1.0, 0.0], "target": [2.0, 0.0]},
             about="x' = v + x^2 from x = 1: the plant's state leaves every bound"),
        Case("03-plant-file-sqrt", cmd("run {spec} {out} {q}"), "honest",
             ("spec_problem.py|plant|step",), when_ok(run_outputs),
             {"field": "sqrt", "target": [-1.0, 0.0]},
             about="v' = u - sqrt(x), driven to x < 0: not a number there"),
    ]  # fmt: skip
    return c


def names_check(o: Outcome) -> str | None:
    """A name that works must work end to end: whole tables with unique columns, the
    states and weights as columns, the figure."""
    if o.rc != 0:
        return None
    if problem := tables_ok(o):
        return problem
    if summary(o) is None:
        return "no readable summary.json"
    spec = o.case.spec or {}
    states = spec.get("states", ["x", "v"])
    modes = spec.get("modes", ["push", "coast"])
    which = "solution.csv" if (o.out / "solution.csv").exists() else "trajectory.csv"
    header, _ = read_table(o.out / which)
    missing = [s for s in states if s not in header]
    missing += [f"alpha_{k}" for k in modes if f"alpha_{k}" not in header]
    if missing:
        return f"{which} lacks the columns {[m[:40] for m in missing]}"
    fig = "plan.png" if which == "solution.csv" else "closed_loop.png"
    if "--no-plot" not in o.case.argv and not (o.out / fig).is_file():
        return f"no {fig}"
    return None


NAMES = {
    "states-space": {"states": ["x position", "v"]},
    "states-unicode": {"states": ["α", "ü"]},
    "states-emoji": {"states": ["🚀", "v"]},
    "states-quotes": {"states": ["x'", 'v"']},
    "states-dollar": {"states": ["$x$", "v"]},
    "states-bad-mathtext": {"states": ["$\\frac$", "v"]},
    "states-percent": {"states": ["x%", "v%s"]},
    "states-braces": {"states": ["{x}", "v{}"]},
    "states-brackets": {"states": ["[x]", "v[0]"]},
    "states-comma": {"states": ["x,y", "v"]},
    "states-newline": {"states": ["x\ny", "v"]},
    "states-empty": {"states": ["", "v"]},
    "states-long": {"states": ["x" * 5000, "v"]},
    "states-leading-digit": {"states": ["1x", "2v"]},
    "states-t": {"states": ["t", "v"]},
    "states-alpha_push": {"states": ["alpha_push", "v"]},
    "states-duplicate": {"states": ["x", "x"]},
    "states-mode": {"states": ["x", "mode"]},
    "states-line-separator": {"states": ["x\u2028y", "v"]},
    "states-tab": {"states": ["x\ty", "v"]},
    "states-nul": {"states": ["x\x00", "v"]},
    "states-normalization": {"states": ["é", "e\u0301"]},
    "states-spaces-around": {"states": [" x", "x "]},
    "states-formula": {"states": ["=1+1", "v"]},
    "states-not-string": {"states": [1, "v"]},
    "modes-space": {"modes": ["push it", "coast"]},
    "modes-greek": {"modes": ["α", "β"]},
    "modes-emoji": {"modes": ["🚀", "🛑"]},
    "modes-dollar": {"modes": ["a$b$", "c"]},
    "modes-format": {"modes": ["{0}", "%s"]},
    "modes-empty": {"modes": ["", "coast"]},
    "modes-comma": {"modes": ["p,q", "coast"]},
    "modes-long": {"modes": ["m" * 3000, "coast"]},
    "modes-duplicate": {"modes": ["push", "push"]},
    "modes-digits": {"modes": ["1", "2"]},
    "modes-t": {"modes": ["t", "coast"]},
    "controls-unicode": {"controls": {"push": ["ω"], "coast": []}},
    "controls-space": {"controls": {"push": ["u v"], "coast": []}},
    "controls-empty": {"controls": {"push": [""], "coast": []}},
    "controls-alpha": {"controls": {"push": ["alpha"], "coast": []}},
    "controls-collide": {"modes": ["a_b", "b"], "controls": {"a_b": ["u"], "b": ["u_a"]}},
    "controls-solve-time": {"modes": ["time_s", "coast"], "controls": {"time_s": ["solve"]}},
    "controls-t_start": {"modes": ["start", "coast"], "controls": {"start": ["t"]}},
    "controls-t_end": {"modes": ["end", "coast"], "controls": {"end": ["t"]}},
    "controls-mode_x": {"modes": ["x", "coast"], "controls": {"x": ["mode"]}},
}
"""Declarations of spec_problem.py with unusual names (``WMR_FAULT_SPEC``)."""

NAMES_RUN = ("states-unicode", "states-emoji", "states-quotes", "modes-dollar",
             "states-bad-mathtext", "states-long", "controls-t_start", "controls-mode_x",
             "states-normalization")  # fmt: skip


def g04_names() -> list[Case]:
    """Unusual names: they work end to end (solve and run write whole tables and the
    figure), or they are refused in one line naming the field."""
    refused = ("SwitchedOCP.|spec_problem.py",)
    c = [
        Case(f"04-names-{key}", cmd("solve {spec} {out} --quiet"), "honest", refused,
             names_check, spec)
        for key, spec in NAMES.items()
    ]  # fmt: skip
    c += [
        Case(f"04-names-run-{key}", cmd("run {spec} {out} --quiet"), "honest", refused,
             first(names_check, when_ok(run_outputs)), NAMES[key])
        for key in NAMES_RUN
    ]  # fmt: skip
    return c


def g05_huge() -> list[Case]:
    """Huge T and N under a 3 GiB address space: an end (an error or a result) before the
    timeout (N = 5000, the limit, builds and solves in 30-65 s, so a whole closed loop of
    5000 steps, about an hour, is not a case)."""
    solved, ran = when_ok(solve_outputs(False)), when_ok(run_outputs)
    named = ("spec_problem.py|T|N",)

    def h(name, line, expect="honest", names=named, check=None, spec=None, setup=None):
        return Case(f"05-huge-{name}", cmd(line), expect, names, check, spec, setup=setup,
                    mem_gib=3)  # fmt: skip

    def study_N(tmp):
        text = Path(TINY_STUDY).read_text().replace("N = [10, 20]", "N = [10000000]")
        (tmp / "s.toml").write_text(text.replace("../../examples", str(REPO / "examples")))

    scenario = "run {tmp}/case1.toml {out} {q}"
    return [
        h("solve-N-1e7", "solve {spec} {out} {q} --N 10000000", "error", ("--N",)),
        h("run-N-1e7", "run {spec} {out} {q} --N 10000000", "error", ("--N",)),
        h("run-N-float", "run {spec} {out} {q} --N 1e7", "error", ("--N",)),
        h("run-N-5000-steps-2", "run {spec} {out} {q} --N 5000 --steps 2", check=ran),
        h("solve-T-1e9", "solve {spec} {out} {q}", check=solved, spec={"T": 1e9}),
        h("run-T-1e9", "run {spec} {out} {q}", check=ran, spec={"T": 1e9}),
        h("run-T-1e300", "run {spec} {out} {q}", check=ran, spec={"T": 1e300}),
        h("run-T-1e-300", "run {spec} {out} {q}", check=ran,
          spec={"T": 1e-300, "target": [None, None]}),
        h("solve-T-1e-300", "solve {spec} {out} {q}", check=solved,
          spec={"T": 1e-300, "target": [None, None]}),
        h("meta-N-1e9", "solve {spec} {out} {q}", "error", ("META.N",),
          spec={"meta": {"N": 10**9}}),
        h("scenario-T-1e9", scenario, "error", ("horizon.T",),
          setup=lambda tmp: copy_scenario(tmp, [(rb"^T = 8\.0", b"T = 1e9")])),
        h("scenario-N-1e7", scenario, "error", ("horizon.N",),
          setup=lambda tmp: copy_scenario(tmp, [(rb"^N = 80", b"N = 10000000")])),
        h("simulate-duration-1e9", "simulate {case1} --duration 1e9 {out} --no-plot", "error",
          ("--duration",)),
        h("run-steps-1e9", "run {spec} {out} {q} --steps 1000000000", "ok", check=run_outputs),
        h("run-window-1e9", "run {spec} {out} {q} --window 1000000000", check=ran),
        h("solve-multistart-1e8", "solve {spec} {out} {q} --start multistart:100000000",
          names=("--start",), check=solved),
        h("solve-auto-1e8", "solve {spec} {out} {q} --start auto:100000000",
          names=("--start",), check=solved),
        h("solve-grid-60", "solve {spec} {out} {q} --start grid:60", names=("--start|grid",),
          check=solved),
        h("solve-max-switches-1e18", "solve {spec} {out} {q} --rounding cia --max-switches "
          "1000000000000000000", check=solved),
        h("study-N-1e7", "study {tmp}/s.toml {out} --quiet", "error", ("N",), setup=study_N),
    ]  # fmt: skip


def g06_writes() -> list[Case]:
    """Writes that fail: read-only folders (chattr +i), /dev/full, file-size limits. A
    write that failed fails the command, with a line naming the file."""
    cannot = ("cannot write|could not write|cannot store|cannot be written|No space|too large",)
    whole = when_ok(solve_outputs(False))

    def ro_out(tmp):
        immutable(make_out(tmp))

    def ro_parent(tmp):
        (tmp / "ro").mkdir()
        immutable(tmp / "ro")

    def link(name, target="/dev/full"):
        return lambda tmp: os.symlink(target, make_out(tmp) / name)

    def ro_file(name):
        def setup(tmp):
            p = make_out(tmp) / name
            p.write_text("{}\n")
            immutable(p)

        return setup

    def folder(name):
        return lambda tmp: (make_out(tmp) / name).mkdir()

    def study_logs_full(tmp):
        study_copy(tmp).close()
        (tmp / "out" / "results.sqlite").unlink()
        for log in (tmp / "out" / "logs").iterdir():
            log.unlink()
            os.symlink("/dev/full", log)

    def ro_cache(tmp):
        (tmp / "cache").mkdir()
        immutable(tmp / "cache")

    def earlier_solve(tmp):
        env = {**BASE_ENV, "WMR_FAULT_SPEC": "{}"}
        r = subprocess.run(cmd(f"solve {{spec}} --out {tmp}/out {{q}}"), env=env,
                           capture_output=True, timeout=120)  # fmt: skip
        if r.returncode != 0 or not (tmp / "out" / "schedule.csv").exists():
            raise RuntimeError("the earlier solve did not write schedule.csv")

    def w(name, line, expect, names=cannot, check=None, setup=None, about="", **kw):
        return Case(f"06-writes-{name}", cmd(line), expect, names, check, setup=setup,
                    about=about, **kw)  # fmt: skip

    solve, run = "solve {spec} {out} {q}", "run {spec} {out} {q}"
    study = "study {tiny_study} {out} --quiet"
    return [
        w("solve-ro-out", solve, "error", ("out",), setup=ro_out, about="--out is chattr +i"),
        w("run-ro-out", run, "error", ("out",), setup=ro_out, about="--out is chattr +i"),
        w("simulate-ro-out", "simulate {case1} {out} --no-plot", "error", ("out",), setup=ro_out),
        w("study-ro-out", study, "error", ("out",), setup=ro_out, about="--out is chattr +i"),
        w("solve-ro-parent", "solve {spec} --out {tmp}/ro/out {q}", "error", ("ro",),
          setup=ro_parent, about="--out to be made in a chattr +i folder"),
        w("solve-out-dev-full", "solve {spec} --out /dev/full {q}", "error", ("/dev/full",)),
        w("solve-summary-link", solve, "honest", check=whole, setup=link("summary.json"),
          about="out/summary.json -> /dev/full"),
        w("solve-summary-tmp-link", solve, "honest", check=whole,
          setup=link("summary.tmp.json"), about="out/summary.tmp.json -> /dev/full"),
        w("solve-solution-tmp-link", solve, "honest", check=whole,
          setup=link("solution.tmp.csv"), about="out/solution.tmp.csv -> /dev/full"),
        w("solve-schedule-link", solve, "honest",
          check=when_ok(first(whole, lambda o: table_problem(o.out / "schedule.csv"))),
          setup=link("schedule.csv"), about="out/schedule.csv -> /dev/full"),
        w("solve-schedule-tmp-link", solve, "honest",
          check=when_ok(first(whole, lambda o: table_problem(o.out / "schedule.csv"))),
          setup=link("schedule.tmp.csv"),
          about="out/schedule.tmp.csv (the temporary file of schedule.csv) -> /dev/full"),
        w("run-steps-link", run, "honest", check=when_ok(run_outputs), setup=link("steps.csv"),
          about="out/steps.csv -> /dev/full"),
        w("solve-summary-immutable", solve, "error", ("summary.json",),
          setup=ro_file("summary.json"),
          about="an earlier out/summary.json that cannot be removed (chattr +i)"),
        w("run-trajectory-immutable", run, "error", ("trajectory.csv",),
          setup=ro_file("trajectory.csv"),
          about="an earlier out/trajectory.csv that cannot be removed (chattr +i)"),
        w("solve-lock-is-folder", solve, "error", (".lock",), setup=folder(".lock")),
        w("run-steps-is-folder", run, "error", ("steps.csv",), setup=folder("steps.csv")),
        w("solve-stale-schedule", solve, "error", ("target|nfeasib|failed",),
          not_in_out("schedule.csv"), earlier_solve, spec={"T": 0.05, "terminal": "hard"},
          about="a solve that writes schedule.csv, then a failing one into the same --out: "
          "the first one's schedule.csv must not stay beside the second's summary.json"),
        w("solve-fsize-500", solve, "error", fsize=500),
        w("solve-fsize-20k-plot", "solve {spec} {out} --quiet", "error", fsize=20_000,
          about="the data fit, plan.png does not"),
        w("run-fsize-4k", run, "error", check=logs_agree, fsize=4000),
        w("simulate-fsize-50k", "simulate {case1} {out} --no-plot", "error", fsize=50_000),
        w("study-fsize-20k", study, "error", fsize=20_000),
        w("study-fsize-3k", study, "error", ("results.sqlite",), fsize=3000),
        w("study-results-csv-link", study, "error", ("results.csv",), setup=link("results.csv"),
          about="out/results.csv -> /dev/full"),
        w("study-logs-dev-full", "study {tiny_study} {out} --executor serial --quiet", "error",
          ("logs",), setup=study_logs_full,
          about="a finished study's folder without its store, each logs/<hash>.log a link "
          "to /dev/full: the runs again, their logs cannot be written"),
        w("solve-stdout-dev-full", solve, "error", (), stdout_to="/dev/full",
          about="stdout is /dev/full: the command must not exit 0"),
        w("run-stdout-dev-full", run, "error", (), stdout_to="/dev/full",
          about="stdout is /dev/full: the command must not exit 0"),
        w("solve-cache-dev-full", solve, "honest", ("WMR_OCP_CACHE|cache",), whole,
          env={"WMR_OCP_CACHE": "/dev/full"}),
        w("run-cache-immutable", run, "honest", ("WMR_OCP_CACHE|cache",), when_ok(run_outputs),
          ro_cache, env={"WMR_OCP_CACHE": "{tmp}/cache"}),
    ]  # fmt: skip


def g07_cut_run() -> list[Case]:
    """A run cut by a file-size limit: steps.csv and trajectory.csv end at the same step,
    and the command fails naming the file."""
    runs = (
        ("fishing-N60", "run {fish} --N 60 --start linear", (20_000, 80_000)),
        ("fishing-N60-rti", "run {fish} --N 60 --start linear --mode rti", (50_000,)),
        ("spec-N30", "run {spec} --N 30", (30_000, 90_000)),
        ("case1-N40", "run {case1} --N 40 --start linear", (60_000, 150_000)),
        ("case1-N40-converged", "run {case1} --N 40 --start linear --mode converged "
         "--delay none", (100_000,)),
    )  # fmt: skip
    return [
        Case(f"07-cut-{key}-fsize-{limit // 1000}k", cmd(line + " {out} {q}"), "honest",
             ("cannot write|could not write",), first(logs_agree, when_ok(run_outputs)),
             timeout=180, fsize=limit, about="the files of a run cut by a file-size limit")
        for key, line, limits in runs
        for limit in limits
    ]  # fmt: skip


def g08_store() -> list[Case]:
    """Corrupt rows of a study's store (a finished tiny study, its rows replaced, started
    again): a line reports them, and they are run again."""
    rerun = "study {tiny_study} {out} --executor serial --quiet"

    def truncate(n):
        def setup(tmp):
            study_copy(tmp).close()
            p = tmp / "out" / "results.sqlite"
            p.write_bytes(p.read_bytes()[:n])

        return setup

    def garbage(tmp):
        study_copy(tmp).close()
        (tmp / "out" / "results.sqlite").write_bytes(os.urandom(8192))

    def sql(*statements):
        def setup(tmp):
            db = study_copy(tmp)
            for s in statements:
                db.execute(s)
            db.commit()
            db.close()

        return setup

    c = []
    for name, texts in (
        ("not-json", ["not json"]), ("array", ["[]"]), ("number", ["42"]), ("null", ["null"]),
        ("string", ['"done"']), ("truncated-json", ['{"study": "fault_tiny", "stat']),
        ("empty-text", [""]), ("empty-object", ["{}"]),
        ("hash-only", ['{"config_hash": "{hash}", "study": "fault_tiny"}']),
        ("wrong-types", ['{"config_hash": "{hash}", "study": "fault_tiny", "N": "ten", '
                         '"objective": "low", "status": 5, "method": null, '
                         '"normalized": "optimal", "wall_time_s": "x"}']),
        ("mismatched-hash", ['{"config_hash": "0000000000000000", "study": "fault_tiny"}']),
        ("two-rows", ["not json", "[1, 2]"]), ("all-rows", ["x", "y", "z", "[]"]),
    ):  # fmt: skip
        about = f"{len(texts)} stored row(s) replaced by {texts[0][:60]!r}"
        c.append(Case(f"08-store-{name}", cmd(rerun), "ok", (), study_rerun(len(texts)),
                      setup=corrupt_rows(texts), about=about))  # fmt: skip
    whole = when_ok(study_table_whole)
    c += [
        Case("08-store-process-executor", cmd("study {tiny_study} {out} --quiet"), "ok", (),
             study_rerun(1), setup=corrupt_rows(["not json"]),
             about="one row 'not json', the default executor"),
        Case("08-store-retry-failed", cmd(rerun + " --retry-failed"), "ok", (), study_rerun(1),
             setup=corrupt_rows(["not json"]), about="one row 'not json', --retry-failed"),
        Case("08-store-truncated-file", cmd(rerun), "honest", ("results.sqlite",), whole,
             setup=truncate(3000), about="results.sqlite cut to 3000 bytes"),
        Case("08-store-garbage-file", cmd(rerun), "honest", ("results.sqlite",), whole,
             setup=garbage, about="results.sqlite overwritten by 8 kB of random bytes"),
        Case("08-store-empty-file", cmd(rerun), "ok", (), study_rerun(4, warn=False),
             setup=truncate(0), about="results.sqlite of 0 bytes: a new store, every run again"),
        Case("08-store-wrong-table", cmd(rerun), "honest", ("results.sqlite",), whole,
             setup=sql("DROP TABLE runs", "CREATE TABLE runs (x INTEGER)"),
             about="the runs table replaced by one of other columns"),
        Case("08-store-dropped-table", cmd(rerun), "ok", (), study_rerun(4, warn=False),
             setup=sql("DROP TABLE runs"), about="the runs table dropped: every run again"),
    ]  # fmt: skip
    return c


def g09_sigint() -> list[Case]:
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) and SIGTERM (to the
    command's process) at various delays: exit 130, one line, no traceback."""
    INT, TERM = signal.SIGINT, signal.SIGTERM
    casadi = ("KeyboardInterruptException",)  # CasADi's WARNING line after a Ctrl-C
    study = "study {slow_study} {out} --quiet"
    solve = "solve {fish} --start multistart:4 {out} --quiet"
    sto = "solve {fish} --rounding cia --max-switches 2 --switch-times {out} --quiet"
    run = "run {fish} --N 100 --start linear {out} --quiet"
    robot = "run {case1} --N 40 --start linear {out} --quiet"

    def i(name, line, sigs, check=None, timeout=120.0, about=""):
        return Case(f"09-sigint-{name}", cmd(line), "interrupt", (), check, signals=sigs,
                    timeout=timeout, about=about, noise=casadi)  # fmt: skip

    c = [i(f"study-{d:g}s", study, ((d, INT),)) for d in (0.2, 0.5, 1, 2, 5)]
    c += [i(f"solve-{d:g}s", solve, ((d, INT),)) for d in (0.2, 0.5, 1, 2, 4)]
    c += [i(f"solve-sto-{d:g}s", sto, ((d, INT),)) for d in (2.5, 3, 3.5, 4, 5)]
    c += [i(f"run-{d:g}s", run, ((d, INT),), logs_agree) for d in (0.5, 1.5, 3, 4)]
    c += [i(f"run-robot-{d:g}s", robot, ((d, INT),), logs_agree) for d in (2, 5)]
    c += [
        i("study-serial-3s", study + " --executor serial", ((3, INT),)),
        i("study-twice", study, ((2, INT), (2.1, INT)), about="Ctrl-C pressed twice"),
        i("study-sigterm-3s", study, ((3, TERM),)),
        i("study-dask-8s", study + " --executor dask", ((8, INT),), timeout=180),
        i("solve-sigterm-2s", solve, ((2, TERM),)),
        i("run-twice", run, ((2, INT), (2.05, INT)), logs_agree, about="Ctrl-C pressed twice"),
    ]  # fmt: skip

    def interrupted_study(tmp):
        p = subprocess.Popen([a.replace("{tmp}", str(tmp)) for a in cmd(study)], env=BASE_ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)  # fmt: skip
        time.sleep(8)
        os.killpg(p.pid, signal.SIGINT)
        p.wait(timeout=60)

    c.append(Case("09-sigint-study-resume", cmd(study), "ok", (),
                  lambda o: study_table_whole(o, runs=9), setup=interrupted_study, timeout=180,
                  about="the slow study interrupted after 8 s, then started again: it ends "
                  "with every run"))  # fmt: skip
    return c


NLP_SOLVERS = ("ipopt", "sqp", "uno", "fatrop", "pounce", "ripopt", "blocksqp")
STARTS = ("linear", "penalty", "grid", "multistart:3", "auto")


def _baseline(problem: str, n: str, solver: str) -> dict | None:
    out = WORK / "shared" / f"linear-{Path(problem).stem}-{n}-{solver}"
    shutil.rmtree(out, ignore_errors=True)
    line = f"solve {problem} --N {n} --solver {solver} --start linear --out {out} {{q}}"
    r = subprocess.run(cmd(line), env=BASE_ENV, capture_output=True, timeout=300)
    s = read_json(out / "summary.json")
    return s if r.returncode == 0 and isinstance(s, dict) and s.get("success") else None


def no_worse(problem: str, n: str, solver: str) -> Callable[[Outcome], str | None]:
    """Exit 0: a success no worse than the same solver's ``--start linear`` (1e-6
    relative); a failure is judged by the line that says it."""

    def run(o: Outcome) -> str | None:
        if o.rc != 0:
            return None
        s = summary(o)
        if s is None or not s.get("success"):
            return f"exit 0 but summary success {None if s is None else s.get('success')!r}"
        base = shared(f"linear:{problem}:{n}:{solver}", lambda: _baseline(problem, n, solver))
        if base is None:
            return None  # the linear start failed: nothing to be worse than
        j, j0 = s["objective"], base["objective"]
        if j > j0 + 1e-6 * abs(j0) + 1e-12:
            return f"objective {j:.9g} above --start linear's {j0:.9g} ({(j - j0) / abs(j0):.2e})"
        return None

    return run


def g10_starts() -> list[Case]:
    """Every NLP solver with every start strategy: no worse than its --start linear, or
    it says it failed."""
    said = ("fail|Fail|error|nfeasib|Maximum|limit|not|status",)
    return [
        Case(f"10-starts-{Path(problem).stem}-{solver}-{start}",
             cmd(f"solve {problem} --N {n} --solver {solver} --start {start} {{out}} {{q}}"),
             "honest", said, no_worse(problem, n, solver),
             about=f"{solver} from {start}: no worse than from linear, or failed")
        for problem, n, solvers in ((FISH, "16", NLP_SOLVERS),
                                    (ROCKET, "20", ("ipopt", "sqp", "fatrop")),
                                    (SPEC, "12", ("ipopt", "sqp")))
        for solver in solvers
        for start in STARTS
    ]  # fmt: skip


def g11_bad_input() -> list[Case]:
    """Bad input on the newer surfaces: one line naming the flag, or the file and key."""
    c = []

    def e(name, line, names, spec=None, setup=None, expect="error", check=None, about=""):
        c.append(Case(f"11-input-{name}", cmd(line), expect, names, check, spec, setup=setup,
                      about=about))  # fmt: skip

    run, solve = "run {spec} {out} {q}", "solve {spec} {out} {q}"
    ran = when_ok(run_outputs)
    for name, line, names in (
        # --time and deadlines
        ("time-bogus", run + " --time hours", "--time"),
        ("time-abstract-robot", "run {case1} --time abstract {out} {q}", "--time"),
        ("deadline-abstract", run + " --deadline 0.5", "deadline"),
        ("delay-measured-abstract", run + " --delay measured", "measured|delay"),
        ("deadline-nan", run + " --time seconds --deadline nan", "--deadline"),
        ("deadline-negative", run + " --time seconds --deadline -1", "--deadline"),
        ("deadline-zero", run + " --time seconds --deadline 0", "--deadline"),
        ("strict-deadlines-late", run + " --time seconds --deadline 1e-9 --strict-deadlines",
         "late"),
        # rounding, switching times, realization
        ("switch-times-robot", "solve {case1} --switch-times {out} {q}", "--switch-times"),
        ("max-switches-without-cia", solve + " --max-switches 2", "--max-switches"),
        ("max-switches-negative", solve + " --rounding cia --max-switches -1", "--max-switches"),
        ("min-dwell-zero", solve + " --rounding cia --min-dwell 0", "--min-dwell"),
        ("min-dwell-nan", solve + " --rounding cia --min-dwell nan", "--min-dwell"),
        ("switch-times-integer", solve + " --switch-times --integer --solver bonmin",
         "--switch-times|--integer"),
        ("rounding-sur-max-switches", solve + " --rounding sur --max-switches 1",
         "--max-switches"),
        ("realization-bogus", run + " --realization round", "--realization"),
        ("realization-sur-max-switches", run + " --realization sur --max-switches 2",
         "--max-switches"),
        ("run-max-switches-alone", run + " --max-switches 3", "--max-switches"),
        ("realization-cia-free-time", "run {rocket} --N 20 --realization cia {out} {q}",
         "free|cia"),
        ("window-zero", run + " --window 0", "--window"),
        ("steps-zero", run + " --steps 0", "--steps"),
        # counts, start strategies, solvers
        ("N-zero", solve + " --N 0", "--N"), ("N-negative", solve + " --N -5", "--N"),
        ("N-float", solve + " --N 2.5", "--N"), ("N-text", solve + " --N abc", "--N"),
        ("seed-negative", solve + " --seed -1", "--seed"),
        ("workers-zero", solve + " --workers 0", "--workers"),
        ("workers-1000", solve + " --workers 1000", "--workers"),
        ("time-limit-negative", solve + " --time-limit -1", "--time-limit"),
        ("time-limit-nan", solve + " --time-limit nan", "--time-limit"),
        ("start-nosuch", solve + " --start nosuch", "--start"),
        ("start-multistart-0", solve + " --start multistart:0", "--start"),
        ("start-grid-0", solve + " --start grid:0", "--start"),
        ("start-auto-negative", solve + " --start auto:-1", "--start"),
        ("start-multistart-x", solve + " --start multistart:x", "--start"),
        ("start-linear-3", solve + " --start linear:3", "--start"),
        ("run-start-grid", run + " --start grid", "--start"),
        ("scheme-nosuch", solve + " --scheme nosuch", "--scheme"),
        ("eps-without-regimes", solve + " --eps 0.1", "--eps"),
        ("solver-nosuch", solve + " --solver nosuch", "nosuch"),
        ("solver-bonmin-relaxed", solve + " --solver bonmin", "--integer|--relaxed"),
        ("integer-ipopt", solve + " --integer", "--integer|ipopt"),
        ("run-solver-bonmin", run + " --solver bonmin", "bonmin"),
        ("solver-file-missing", solve + " --solver {tmp}/none.toml", "none.toml"),
    ):  # fmt: skip
        e(name, line, (names,))
    for name, line, names, check, about in (
        ("strict-deadlines-abstract", run + " --strict-deadlines", "--strict-deadlines|abstract",
         ran, "--strict-deadlines in abstract time, which has no deadline (debatable: "
         "accepted as it is, or refused)"),
        ("min-dwell-above-T", solve + " --rounding cia --min-dwell 100", "--min-dwell|dwell",
         when_ok(solve_outputs(False)), "a dwell time longer than the horizon"),
        ("cia-zero-switches-sto", solve + " --rounding cia --max-switches 0 --switch-times",
         "switch", when_ok(summary_has(rounding__switches=0)), ""),
        ("switch-times-regimes", "solve {sliding} --N 30 --switch-times {out} {q}",
         "--switch-times|regimes", when_ok(solve_outputs(False)), ""),
        ("realization-sur-free-time", "run {rocket} --N 20 --realization sur {out} {q}", "sur",
         ran, ""),
        ("mode-rti-uno", run + " --solver uno --mode rti", "--mode|rti", ran, ""),
    ):  # fmt: skip
        e(name, line, (names,), expect="honest", check=check, about=about)

    def at_most(k):
        return lambda v: v is not None and v <= k

    for name, line, check, spec in (
        ("strict-deadlines-met", run + " --time seconds --deadline 100 --strict-deadlines",
         first(run_outputs, summary_has(time_base="seconds", late_steps=0)), None),
        ("time-seconds-measured", run + " --time seconds --delay measured",
         first(run_outputs, summary_has(time_base="seconds")), None),
        ("meta-time-seconds", run, first(run_outputs, summary_has(time_base="seconds")),
         {"meta": {"time": "seconds"}}),
        ("cia-zero-switches", solve + " --rounding cia --max-switches 0",
         summary_has(rounding__switches=0), None),
        ("rocket-cia-1-sto", "solve {rocket} --N 20 --rounding cia --max-switches 1 "
         "--switch-times {out} {q}", summary_has(rounding__switches=at_most(1)), None),
        ("realization-cia-0", run + " --realization cia --max-switches 0",
         first(run_outputs, summary_has(applied_switches=0)), None),
        ("realization-cia-2", run + " --realization cia --max-switches 2",
         first(run_outputs, summary_has(applied_switches=at_most(2))), None),
    ):  # fmt: skip
        e(name, line, (), spec, expect="ok", check=check)
    for name, text, key in (
        ("unknown-name", 'solver = "nosuch"\n', "nosuch"),
        ("negative-tol", 'solver = "ipopt"\n[options]\ntol = -1.0\n', "tol"),
        ("unknown-option", 'solver = "ipopt"\n[options]\nnosuch_option = 1\n', "nosuch_option"),
        ("string-max-iter", 'solver = "ipopt"\n[options]\nmax_iter = "x"\n', "max_iter"),
        ("bad-toml", 'solver = "ipopt\n', "s.toml"),
    ):  # fmt: skip
        e(f"solver-file-{name}", solve + " --solver {tmp}/s.toml", (key,),
          setup=lambda tmp, t=text: (tmp / "s.toml").write_text(t))  # fmt: skip
    # META keys and the declaration of spec_problem.py
    for name, spec, key in (
        ("meta-N-zero", {"meta": {"N": 0}}, "META.N"),
        ("meta-N-negative", {"meta": {"N": -3}}, "META.N"),
        ("meta-N-float", {"meta": {"N": 2.5}}, "META.N"),
        ("meta-N-string", {"meta": {"N": "10"}}, "META.N"),
        ("meta-N-bool", {"meta": {"N": True}}, "META.N"),
        ("meta-N-null", {"meta": {"N": None}}, "META.N"),
        ("meta-unknown-key", {"meta": {"Nn": 10}}, "META.Nn"),
        ("meta-scheme", {"meta": {"scheme": "nosuch"}}, "META.scheme"),
        ("meta-time", {"meta": {"time": "hours"}}, "META.time"),
        ("meta-rtol-negative", {"meta": {"rtol": -1}}, "META.rtol"),
        ("meta-rtol-string", {"meta": {"rtol": "x"}}, "META.rtol"),
        ("meta-published-list", {"meta": {"published": [1]}}, "META.published"),
        ("meta-published-string", {"meta": {"published": {"relaxed": "a"}}},
         "META.published.relaxed"),
        ("meta-name-empty", {"meta": {"name": ""}}, "META.name"),
        ("meta-name-int", {"meta": {"name": 5}}, "META.name"),
        ("meta-source-int", {"meta": {"source": 5}}, "META.source"),
        ("meta-switch-times-string", {"meta": {"switch_times": "x"}}, "META.switch_times"),
        ("meta-switch-times-nan", {"meta": {"switch_times": [math.nan]}}, "META.switch_times"),
        ("meta-list", {"meta_raw": [1, 2]}, "META"),
        ("meta-none", {"meta_raw": None}, "META"),
        ("decl-T-negative", {"T": -1}, "SwitchedOCP.T"),
        ("decl-T-zero", {"T": 0}, "SwitchedOCP.T"),
        ("decl-T-nan", {"T": math.nan}, "SwitchedOCP.T"),
        ("decl-T-string", {"T": "3"}, "SwitchedOCP.T"),
        ("decl-z0-short", {"z0": [0]}, "SwitchedOCP.z0"),
        ("decl-z0-nan", {"z0": [math.nan, 0]}, "SwitchedOCP.z0"),
        ("decl-target-short", {"target": [1]}, "SwitchedOCP.target"),
        ("decl-terminal", {"terminal": "hardish"}, "SwitchedOCP.terminal"),
        ("decl-terminal-weight", {"terminal_weight": -1}, "terminal_weight"),
        ("decl-free-time-inverted", {"free_time": [10, 1]}, "free_time"),
        ("decl-free-time-zero", {"free_time": [0, 5]}, "free_time"),
        ("decl-free-time-excludes-T", {"free_time": [1, 2]}, "SwitchedOCP.T"),
        ("decl-free-time-weight", {"free_time": [1, 5, -1]}, "free_time.weight"),
        ("decl-bounds-inverted", {"bounds": [1, -1]}, "controls"),
    ):  # fmt: skip
        e(name, solve, (key,), spec)
    # TOML keys of a scenario: copies of models/case1.toml and hilare.toml, edited
    for name, case_edits, robot_edits, key in (
        ("mass-negative", None, [(rb"^m_b = 1\.0", b"m_b = -1.0")], "robot.m_b"),
        ("mu_d-equal", None, [(rb"^mu_d = 0\.6", b"mu_d = 0.7")], "surface.mu_d"),
        ("mu_d-above", None, [(rb"^mu_d = 0\.6", b"mu_d = 0.9")], "surface.mu_d"),
        ("inertia-zero", None, [(rb"^I_w = 4\.0", b"I_w = 0.0")], "inertia.I_w"),
        ("horizon-N-zero", [(rb"^N = 80", b"N = 0")], None, "horizon.N"),
        ("horizon-N-float", [(rb"^N = 80", b"N = 2.5")], None, "horizon.N"),
        ("horizon-N-string", [(rb"^N = 80", b'N = "80"')], None, "horizon.N"),
        ("horizon-T-zero", [(rb"^T = 8\.0", b"T = 0.0")], None, "horizon.T"),
        ("horizon-T-negative", [(rb"^T = 8\.0", b"T = -8.0")], None, "horizon.T"),
        ("horizon-T-nan", [(rb"^T = 8\.0", b"T = nan")], None, "horizon.T"),
        ("horizon-unknown-key", [(rb"^N = 80", b"N = 80\nM = 3")], None, "horizon.M"),
        ("unknown-table", [(rb"^\[horizon\]", b"[foo]\nx = 1\n\n[horizon]")], None, "foo"),
        ("z0-short", [(rb"^z0 = \[0\.0, ", b"z0 = [")], None, "initial.z0"),
        ("z0-nan", [(rb"^z0 = \[0\.0, ", b"z0 = [nan, ")], None, "initial.z0"),
        ("free-unknown", [(rb"^free = \[\]", b'free = ["q"]')], None, "target.free"),
        ("scheme-nosuch", [(rb'^scheme = "midpoint"', b'scheme = "nosuch"')], None,
         "formulation.scheme"),
        ("c4-decreasing", [(rb"^c4 = \[[^\]]*\]", b"c4 = [10.0, 1.0]")], None,
         "formulation.c4"),
        ("cost-negative", [(rb"^c0 = 1e3", b"c0 = -1.0")], None, "cost.c0"),
        ("robot-missing", [(rb'^robot = "hilare.toml"', b'robot = "none.toml"')], None, "robot"),
        ("name-slash", [(rb'^name = "case1"', b'name = "a/b"')], None, "name"),
        ("syntax-error", [(rb"^N = 80", b"N = = 80")], None, "case1.toml"),
        ("not-utf8", [(rb"^# Case 1", b"# \xff\xfe Case 1")], None, "case1.toml"),
        ("robot-not-utf8", None, [(rb"^# The Hilare", b"# \xff The Hilare")], "hilare.toml"),
    ):  # fmt: skip
        e(f"toml-{name}", "solve {tmp}/case1.toml {out} --start linear {q}", (key,),
          setup=lambda tmp, a=case_edits, b=robot_edits: copy_scenario(tmp, a, b))  # fmt: skip
    e(
        "toml-run-radau",
        "run {tmp}/case1.toml {out} {q}",
        ("formulation.scheme",),
        setup=lambda tmp: copy_scenario(tmp, [(rb'^scheme = "midpoint"', b'scheme = "radau2"')]),
    )
    e(
        "toml-patch-radii",
        "solve {tmp}/case2.toml {out} {q}",
        ("r1",),
        setup=lambda tmp: copy_scenario(tmp, [(rb"^r1 = 2\.0", b"r1 = 3.0")], name="case2.toml"),
    )
    # study files: copies of fault_cases/tiny_study.toml, edited
    base = Path(TINY_STUDY).read_text().replace("../../examples", str(REPO / "examples"))
    for name, old, new, key in (
        ("solver-nosuch", 'solver = "ipopt"', 'solver = "nosuch"', "nosuch"),
        ("N-zero", "N = [10, 20]", "N = [0]", "N"),
        ("N-duplicate", "N = [10, 20]", "N = [10, 10]", "N"),
        ("unknown-key", "start = ", "colour = 1\nstart = ", "colour"),
        ("formulation", 'formulation = "sur"', 'formulation = "bogus"', "formulation"),
        ("sur-max-switches", 'formulation = "sur"', 'formulation = "sur"\nmax_switches = 2',
         "max_switches"),
        ("problem-missing", str(REPO / "examples" / "lotka_volterra_fishing.py"), "none.py",
         "none.py"),
    ):  # fmt: skip
        edited = base.replace(old, new)
        e(f"study-{name}", "study {tmp}/s.toml {out} --quiet", (key,),
          setup=lambda tmp, t=edited: (tmp / "s.toml").write_text(t))  # fmt: skip
    return c


def g12_noise() -> list[Case]:
    """Solver chatter that should not reach the user: W1002 and "Setting Var" of a
    switching-time solve, "overconstrained" of a hard terminal constraint."""
    sto, hard = ("W1002", "Setting Var"), ("overconstrained",)
    cia = " --rounding cia --switch-times --max-switches "
    cases = (
        ("fishing-cia2-sto-N40", "solve {fish} --N 40" + cia + "2", sto, None),
        ("fishing-cia1-sto-N20", "solve {fish} --N 20" + cia + "1", sto, None),
        ("fishing-cia4-sto-N60", "solve {fish} --N 60" + cia + "4", sto, None),
        ("multimode-cia2-sto-N30", "solve {multi} --N 30" + cia + "2", sto, None),
        ("catalyst-cia2-sto-N20", "solve {catalyst} --N 20" + cia + "2", sto, None),
        ("rocket-solve", "solve {rocket}", hard, None),
        ("rocket-cia1-sto-N20", "solve {rocket} --N 20" + cia + "1", (*hard, *sto), None),
        ("rocket-run-N20", "run {rocket} --N 20", hard, None),
        ("spec-hard-solve", "solve {spec}", hard, {"terminal": "hard"}),
        ("spec-hard-run", "run {spec}", hard, {"terminal": "hard"}),
        ("refraction-solve-N20", "solve {refraction} --N 20", hard, None),
    )
    return [
        Case(f"12-noise-{name}", cmd(line + " {out} --no-plot"), "ok", (),
             run_outputs if line.startswith("run") else solve_outputs(False), spec,
             noise=markers)
        for name, line, markers, spec in cases
    ]  # fmt: skip


def all_cases() -> list[Case]:
    cases = [
        *g01_targets(),
        *g02_from_model(),
        *g03_plants(),
        *g04_names(),
        *g05_huge(),
        *g06_writes(),
        *g07_cut_run(),
        *g08_store(),
        *g09_sigint(),
        *g10_starts(),
        *g11_bad_input(),
        *g12_noise(),
    ]
    names = [c.name for c in cases]
    dup = sorted({n for n in names if names.count(n) > 1})
    assert not dup, f"duplicate case names {dup}"
    return cases


# --------------------------------------------------------------------------- the runner

_fork_lock = threading.Lock()


def _limits(case: Case):
    mem = None if case.mem_gib is None else int(case.mem_gib * GIB)
    fsize = case.fsize
    if mem is None and fsize is None:
        return None

    def apply() -> None:  # in the child, before exec
        if mem is not None:
            resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return apply


def group_members(pgid: int) -> int:
    """Live processes (not zombies) of a process group."""
    n = 0
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 2 and int(fields[2]) == pgid and fields[0] not in "ZX":
            n += 1
    return n


def _drain(stream, sink: list[bytes]) -> None:
    for chunk in iter(lambda: stream.read(65536), b""):
        sink.append(chunk)


def execute(case: Case, tmp: Path) -> Outcome:
    argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
    env = dict(BASE_ENV)
    env.update({k: v.replace("{tmp}", str(tmp)) for k, v in case.env.items()})
    if case.spec is not None:
        env["WMR_FAULT_SPEC"] = spec_env(case.spec)
    stdout_file = open(case.stdout_to, "wb") if case.stdout_to else None
    out_buf: list[bytes] = []
    err_buf: list[bytes] = []
    with _fork_lock:
        proc = subprocess.Popen(
            argv,
            cwd=tmp,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=stdout_file or subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,
            preexec_fn=_limits(case),
        )
    t0 = time.monotonic()
    readers = [threading.Thread(target=_drain, args=(proc.stderr, err_buf), daemon=True)]
    if stdout_file is None:
        readers.append(threading.Thread(target=_drain, args=(proc.stdout, out_buf), daemon=True))
    for r in readers:
        r.start()
    sent, timed_out = [], False
    for delay, sig in sorted(case.signals):
        try:
            proc.wait(timeout=max(0.0, t0 + delay - time.monotonic()))
            break
        except subprocess.TimeoutExpired:
            if sig == signal.SIGINT:  # a terminal's Ctrl-C reaches the whole group
                os.killpg(proc.pid, sig)
            else:  # kill PID
                os.kill(proc.pid, sig)
            sent.append(delay)
    try:
        rc = proc.wait(timeout=max(0.0, t0 + case.timeout - time.monotonic()))
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, signal.SIGKILL)
        rc = proc.wait()
    seconds = time.monotonic() - t0
    leftover = 0
    for _ in range(30):  # workers may take a moment to follow their parent
        leftover = group_members(proc.pid)
        if not leftover:
            break
        time.sleep(0.1)
    if leftover:
        os.killpg(proc.pid, signal.SIGKILL)
    for r in readers:
        r.join(timeout=10)
    if stdout_file is not None:
        stdout_file.close()
    return Outcome(
        case,
        tmp,
        rc,
        b"".join(out_buf).decode(errors="replace"),
        b"".join(err_buf).decode(errors="replace"),
        seconds,
        timed_out,
        sent,
        leftover,
    )


def names_line(o: Outcome) -> bool:
    """One line of the output contains every entry of the case's names."""
    want = [n.split("|") for n in o.case.names]
    return any(all(any(a in line for a in alts) for alts in want) for line in o.lines)


def classify(o: Outcome) -> tuple[str, str]:
    """The class of an outcome, and why."""
    case = o.case
    if o.timed_out:
        return "HANG", f"no end within {case.timeout:g} s"
    if "Traceback (most recent call last)" in o.text:
        last = [s for s in o.lines if re.match(r"^[\w.]+(Error|Exception|Interrupt)\b", s)]
        return "TRACEBACK", last[-1][:200] if last else "a traceback"
    if o.leftover:
        return "HANG", f"{o.leftover} processes of its group still running after it ended"
    if case.expect == "interrupt":
        if wrong := interrupt_problem(o):
            return ("SILENT_WRONG" if o.rc == 0 else "WRONG_ERROR"), wrong
    elif case.expect == "error":
        if o.rc == 0:
            return "SILENT_WRONG", "exit 0 where an error was due"
        if not names_line(o):
            return "WRONG_ERROR", f"exit {o.rc}; no line names {' and '.join(case.names)}"
    elif case.expect == "ok":
        if o.rc != 0:
            return "WRONG_ERROR", f"exit {o.rc} where success was due"
    elif o.rc != 0 and case.names and not names_line(o):  # honest
        return "WRONG_ERROR", f"exit {o.rc}; no line names {' or '.join(case.names)}"
    if case.check is not None and (problem := case.check(o)):
        return "SILENT_WRONG", problem
    if found := [n for n in case.noise if n in o.text]:
        return "NOISE", f"prints {', '.join(repr(f) for f in found)}"
    return "PASS", "ended before the signal" if case.signals and not o.signalled else ""


def outcome_text(o: Outcome) -> str:
    if o.timed_out:
        return "timeout"
    text = f"exit {o.rc}"
    if o.signalled:
        text += f" (signal at {', '.join(f'{d:g}' for d in o.signalled)} s)"
    return text


def run_case(case: Case, keep: bool) -> Result:
    tmp = Path(tempfile.mkdtemp(prefix=f"{case.name[:60]}-", dir=WORK / "cases"))
    try:
        try:
            if case.setup is not None:
                case.setup(tmp)
        except Exception as exc:
            return Result(case, "SETUP_ERROR", "not run", 0.0, "", f"setup: {exc!r}", [])
        o = execute(case, tmp)
        (tmp / "stdout.txt").write_text(o.stdout)
        (tmp / "stderr.txt").write_text(o.stderr)
        klass, detail = classify(o)
        err = significant(o.stderr)
        return Result(
            case,
            klass,
            outcome_text(o),
            o.seconds,
            err[0][:300] if err else "",
            detail,
            (err if len(err) <= 7 else [*err[:2], "...", *err[-4:]])
            + [f"[stdout] {s}" for s in significant(o.stdout)[-3:]],
        )
    finally:
        if not keep:
            subprocess.run(["chattr", "-R", "-i", str(tmp)], capture_output=True)
            shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- the report


def command_text(case: Case) -> str:
    """The case's command as a shell line ($TMP: its folder, the cwd)."""
    parts = []
    if case.spec is not None:
        parts.append(f"WMR_FAULT_SPEC={shlex.quote(spec_env(case.spec))}")
    parts += [f"{k}={shlex.quote(v.replace('{tmp}', '$TMP'))}" for k, v in case.env.items()]
    if case.argv[0] == sys.executable:
        parts.append("python -c '<API snippet: --show " + case.name + ">'")
    else:
        argv = ["wmr-ocp", *case.argv[1:]]
        parts.append(" ".join(shlex.quote(a).replace("{tmp}", "$TMP") for a in argv))
    text = " ".join(parts).replace(str(REPO) + "/", "")
    extra = []
    if case.mem_gib:
        extra.append(f"RLIMIT_AS {case.mem_gib:g} GiB")
    if case.fsize is not None:
        extra.append(f"RLIMIT_FSIZE {case.fsize} B")
    if case.signals:
        extra.append(", ".join(f"{signal.Signals(s).name} after {d:g} s" for d, s in case.signals))
    if case.stdout_to:
        extra.append(f"stdout > {case.stdout_to}")
    if case.about:
        extra.append(case.about)
    return text + (f"   [{'; '.join(extra)}]" if extra else "")


def report(results: list[Result], wall: float) -> None:
    groups = sorted({r.case.group for r in results})
    shown = [k for k in CLASSES if any(r.klass == k for r in results) or k == "PASS"]
    width = max(len(g) for g in groups) + 2
    print("\n" + "group".ljust(width) + "".join(k[:12].rjust(13) for k in shown) + "total".rjust(7))
    for g in groups:
        counts = Counter(r.klass for r in results if r.case.group == g)
        print(
            g.ljust(width)
            + "".join(str(counts.get(k, "")).rjust(13) for k in shown)
            + str(sum(counts.values())).rjust(7)
        )
    total = Counter(r.klass for r in results)
    print(
        "total".ljust(width)
        + "".join(str(total.get(k, 0)).rjust(13) for k in shown)
        + str(len(results)).rjust(7)
    )
    by_expect = Counter((r.case.expect, r.klass) for r in results)
    print(
        "\nby expectation: " + ", ".join(f"{e}/{k}: {n}" for (e, k), n in sorted(by_expect.items()))
    )
    print(f"{len(results)} cases in {wall:.0f} s wall")
    bad = [r for r in results if r.klass != "PASS"]
    if bad:
        print(f"\n{len(bad)} cases did not pass:")
    for r in bad:
        print(f"\n[{r.klass}] {r.case.name} ({r.case.expect}; {r.outcome}, {r.seconds:.1f} s)")
        print(f"  why: {r.detail}")
        print(f"  cmd: {command_text(r.case)}")
        for line in r.lines:
            print(f"  | {line[:240]}")


def write_csv(results: list[Result], path: Path) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "case",
                "class",
                "expectation",
                "outcome",
                "seconds",
                "stderr_first_line",
                "group",
                "detail",
                "command",
            ]
        )
        for r in results:
            w.writerow(
                [
                    r.case.name,
                    r.klass,
                    r.case.expect,
                    r.outcome,
                    f"{r.seconds:.2f}",
                    r.first_line,
                    r.case.group,
                    r.detail,
                    command_text(r.case),
                ]
            )


def show(case: Case) -> None:
    print(f"{case.name}: expect {case.expect}; names {case.names}; timeout {case.timeout:g} s")
    print(command_text(case))
    if case.argv[0] == sys.executable:
        print("\n# the snippet (python -c):\n" + case.argv[2])


def main(argv: list[str] | None = None) -> int:
    global WORK, BASE_ENV
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", help="the cases whose name contains this (or one of a,b,...)")
    p.add_argument("--jobs", type=int, default=2, help="cases at a time (default 2)")
    p.add_argument("--list", action="store_true", help="list the cases and stop")
    p.add_argument("--show", metavar="CASE", help="print one case's command in full and stop")
    p.add_argument("--out", help="folder of fault_sweep.csv and the work (default: a temp dir)")
    p.add_argument("--keep", action="store_true", help="keep every case's folder")
    args = p.parse_args(argv)
    cases = all_cases()
    if args.show:
        for c in cases:
            if c.name == args.show:
                show(c)
                return 0
        print(f"no case {args.show!r}", file=sys.stderr)
        return 2
    if args.only:
        wanted = args.only.split(",")
        cases = [c for c in cases if any(w in c.name for w in wanted)]
    if args.list:
        for c in cases:
            print(f"{c.name:60s} {c.expect}")
        print(f"{len(cases)} cases")
        return 0
    if args.jobs < 1:
        p.error("--jobs must be >= 1")
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="fault_sweep-"))
    out.mkdir(parents=True, exist_ok=True)
    WORK = out.resolve()
    (WORK / "cases").mkdir(exist_ok=True)
    BASE_ENV = {**os.environ, "WMR_OCP_CACHE": str(WORK / "cache"), "COLUMNS": "100"}
    BASE_ENV.pop("WMR_FAULT_SPEC", None)
    print(f"{len(cases)} cases, {args.jobs} at a time; work in {WORK}", flush=True)
    t0 = time.monotonic()
    results: list[Result] = []
    # The slow ones first, so that the pool ends together.
    slow = ("05-huge-run-N-5000", "05-huge-solve-N-5000", "09-", "07-", "08-")
    order = sorted(cases, key=lambda c: not c.name.startswith(slow))
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(run_case, c, args.keep): c for c in order}
        for i, f in enumerate(concurrent.futures.as_completed(futures), 1):
            r = f.result()
            results.append(r)
            print(
                f"[{i:3d}/{len(cases)}] {r.klass:12s} {r.seconds:6.1f} s  {r.case.name}"
                + (f"  ({r.detail[:90]})" if r.klass != "PASS" else ""),
                flush=True,
            )
    rank = {c.name: i for i, c in enumerate(cases)}
    results.sort(key=lambda r: rank[r.case.name])
    report(results, time.monotonic() - t0)
    write_csv(results, WORK / "fault_sweep.csv")
    print(f"\nwrote {WORK / 'fault_sweep.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
