"""Faults never become results: interrupts, killed processes, failed solves, sentinels.

The interrupt tests start the real command line in a subprocess and send it real
signals; they take a few seconds each and are marked ``slow`` (they run in CI).
"""

from __future__ import annotations

import errno
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyomo.environ as pyo
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.cli import main
from wmr_ocp.hilare.study import load_study, run_study
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.backends.result import SolveResult, finite_number, row_failed
from wmr_ocp.switched.study.store import folder_lock

from .conftest import MODELS

EXAMPLES = MODELS.parent / "examples"

INTERRUPTED_WORDS = ("nonipopt_exception", "userinterrupt", "interrupt", "keyboard")


def _study(tmp_path, N, methods: str, extra: str = "", name: str = "faults") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(
        f'study = "{name}"\nscenario = "{(MODELS / "case1.toml").as_posix()}"\n'
        f"N = {list(N)}\n{extra}\n" + methods
    )
    return path


EMBEDDED = """
[[method]]
name = "embedded"
formulation = "embedded"
solver = "ipopt"
"""


# -- sentinel values and the one notion of failure -----------------------------------------
def test_sentinel_objective_is_nan_with_a_failed_status():
    """Bonmin says "no solution" with f = 1.797693e+308: that is not an objective."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(0, 1))
    m.b = pyo.Var(domain=pyo.Binary)
    m.c = pyo.Constraint(expr=m.x + m.b >= 3)  # infeasible
    m.o = pyo.Objective(expr=m.x**2 + m.b)
    res = solver_config("bonmin").backend().solve(m)
    assert math.isnan(res.objective) and not res.success
    assert res.normalized == "infeasible" and "1.79769e+308" in res.message
    # Whatever the backend: a sentinel or non-finite objective never reads as a success.
    for bad in (1.797693e308, -1.797693e308, math.inf, math.nan):
        r = SolveResult("x", "Solve_Succeeded", "optimal", objective=bad, bound=1e308)
        assert math.isnan(r.objective) and r.normalized == "error" and not r.success
        assert r.bound is None
        assert "NaN" not in r.to_json() and "Infinity" not in r.to_json()
    assert finite_number(1.797693e308) is None and finite_number(2.5) == 2.5


def test_failed_runs_are_counted_and_retried_by_their_normalized_status(tmp_path):
    """A study whose runs all hit an iteration limit used to report "0 with status
    error", and --retry-failed retried none of them."""
    path = _study(
        tmp_path,
        [2, 3],
        EMBEDDED.replace('solver = "ipopt"', 'solver = "ipopt"\noptions = { max_iter = 1 }'),
        extra='start = "linear"',
    )
    study = load_study(path)
    first = run_study(study, tmp_path / "out", workers=1, executor="serial")
    assert first.failed == 2
    assert all(r["normalized"] == "iteration_limit" and row_failed(r) for r in first.rows)
    again = run_study(study, tmp_path / "out", workers=1, executor="serial", retry_failed=True)
    assert again.executed == 2 and again.skipped == 0
    report = (tmp_path / "out").joinpath("results.csv")
    assert len(pd.read_csv(report)) == 2


def test_second_study_on_one_folder_is_a_clear_error(tmp_path, capsys):
    path = _study(tmp_path, [2], EMBEDDED)
    out = tmp_path / "out"
    with folder_lock(out):
        with pytest.raises(WmrOcpError, match="another command is running on"):
            run_study(load_study(path), out, workers=1, executor="serial")
        assert main(["study", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another command is running on" in err[0]
    # Released with the block: the study runs now.
    assert run_study(load_study(path), out, workers=1, executor="serial").executed == 1


def test_corrupt_store_is_a_clear_error(tmp_path, capsys):
    path = _study(tmp_path, [2], EMBEDDED)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.sqlite").write_bytes(b"this is not a database" * 100)
    assert main(["study", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "results.sqlite is not a readable study store" in err[0]


# -- real processes, real signals ------------------------------------------------------------
def _default_signals(ignored: tuple[int, ...] = ()):
    """A preexec function: the stop signals at their defaults, whatever this process
    inherited (a shell's background job starts with SIGINT ignored, and the command keeps
    an inherited SIG_IGN), except those in ``ignored`` (as ``nohup`` ignores SIGHUP)."""

    def apply():
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(s, signal.SIG_IGN if s in ignored else signal.SIG_DFL)

    return apply


def _cli(*args: str, cwd: Path, ignored: tuple[int, ...] = ()) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "wmr_ocp.cli", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_signals(ignored),
    )


def _wait_for(cond, timeout: float, proc: subprocess.Popen | None = None) -> None:
    t0 = time.time()
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended early: {proc.communicate()}")
        if time.time() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.05)


def _rows(path: Path) -> int:
    try:
        return len(pd.read_csv(path))
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_mpc_run_exits_130_and_keeps_what_it_applied(tmp_path, sig):
    out = tmp_path / "run"
    proc = _cli(
        "run",
        str(MODELS / "case1.toml"),
        "--steps",
        "60",
        "--start",
        "linear",
        "--out",
        str(out),
        "--quiet",
        "--no-plot",
        "--mode",
        # Converged steps (slower than the budget's and the default's, which have
        # finished all 60 steps between two polls of a CI run): the signal comes mid-run.
        "converged",
        cwd=tmp_path,
    )
    _wait_for(lambda: _rows(out / "steps.csv") >= 3, 120, proc)
    t_sig = time.time()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert time.time() - t_sig < 3.0  # ends within about 2 s
    assert "interrupted; kept" in err and "Traceback" not in err
    steps = pd.read_csv(out / "steps.csv")
    assert 3 <= len(steps) < 60
    assert not steps["fallback"].any()  # the interrupted solve was never applied
    assert not any(w in str(s).lower() for s in steps["status"] for w in INTERRUPTED_WORDS)
    traj = pd.read_csv(out / "trajectory.csv")  # the plant up to where it stopped
    h = 0.1
    # ... which is where the next step was measured: at most half an interval before its
    # instant (the measured delay's lead), at it without the delay.
    end = len(steps) * h
    assert end - 0.5 * h - 1e-9 <= traj["t"].max() <= end + 1e-9
    assert set(traj["solve_status"]) <= set(steps["status"])


@pytest.mark.slow
def test_interrupted_serial_study_stores_no_interrupted_run_and_resumes(tmp_path):
    methods = EMBEDDED + '\n[[method]]\nname = "sur"\nformulation = "sur"\nsolver = "ipopt"\n'
    path = _study(tmp_path, [6, 10, 14, 18, 22, 26], methods, extra='start = "multistart:2"')
    out = tmp_path / "out"
    proc = _cli(
        "study", str(path), "--out", str(out), "--executor", "serial", "--quiet", cwd=tmp_path
    )

    def stored() -> int:
        try:
            with sqlite3.connect(out / "results.sqlite") as db:
                return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        except sqlite3.Error:
            return 0

    _wait_for(lambda: stored() >= 2, 180, proc)
    time.sleep(0.3)  # inside the next run's solve
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    with sqlite3.connect(out / "results.sqlite") as db:
        rows = [json.loads(r) for (r,) in db.execute("SELECT row FROM runs")]
    kept = {r["config_hash"] for r in rows}
    assert 2 <= len(rows) < 12
    for r in rows:  # every stored run is a finished one
        assert r["success"], r
        assert not any(w in str(r["status"]).lower() for w in INTERRUPTED_WORDS)
    study = load_study(path)
    again = run_study(study, out, workers=2)
    assert again.skipped == len(kept) and again.executed == 12 - len(kept)
    assert again.failed == 0


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has ended


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_sigkill_of_the_study_leaves_no_worker_alive(tmp_path):
    path = _study(tmp_path, [40, 60, 80], EMBEDDED)
    out = tmp_path / "out"
    proc = _cli("study", str(path), "--out", str(out), "--workers", "2", "--quiet", cwd=tmp_path)
    _wait_for(lambda: len(_children(proc.pid)) >= 2, 60, proc)
    time.sleep(3.0)  # the workers are busy solving
    workers = _children(proc.pid)
    assert len(workers) >= 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=10)
    time.sleep(10.0)
    assert [w for w in workers if _alive(w)] == []


# -- issue 18: honest success, whole output folders, disk faults ----------------------------
def _solver_file(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'solver = "{name}"\n[options]\n{body}\n')
    return path


def _error_line(err: str, *fragments: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wmr-ocp: error: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


@pytest.mark.parametrize(
    ("solver", "options"), [("sqp", "max_iter = 1"), ("ipopt", "max_iter = 2")]
)
def test_a_capped_solve_is_a_failure(tmp_path, capsys, solver, options):
    """sqp's capped solve used to be reported as "acceptable", success true, exit 0."""
    cfg = _solver_file(tmp_path, solver, options)
    out = tmp_path / "out"
    argv = ["solve", str(MODELS / "case1.toml"), "--N", "4", "--start", "linear"]
    code = main([*argv, "--solver", str(cfg), "--out", str(out), "--no-plot"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 1 and summary["status"] == "Maximum_Iterations_Exceeded"
    assert summary["normalized"] == "iteration_limit" and summary["success"] is False
    assert "Maximum_Iterations_Exceeded" in capsys.readouterr().out


def test_a_capped_solve_of_a_problem_file_is_a_failure(tmp_path, capsys):
    cfg = _solver_file(tmp_path, "sqp", "max_iter = 1")
    out = tmp_path / "out"
    lv = MODELS.parent / "examples" / "lotka_volterra_fishing.py"
    code = main(["solve", str(lv), "--N", "20", "--solver", str(cfg), "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 1 and summary["success"] is False and "relative_error" not in summary
    assert summary["normalized"] == "iteration_limit"
    assert "switched_objective" not in summary  # no rounding of a failed solve


def test_a_capped_step_is_accepted_only_where_the_loop_asks_for_one():
    from dataclasses import replace

    from .conftest import one_third

    cfg = solver_config("sqp", {"max_iter": 1})
    m = one_third(10)
    plain = cfg.backend().solve(m)
    assert plain.normalized == "iteration_limit" and not plain.success
    m = one_third(10)
    capped = replace(cfg, capped_step=True).backend().solve(m)
    assert capped.status == "Maximum_Iterations_Exceeded"
    assert capped.normalized in ("acceptable", "error")  # judged by its step
    assert "real-time iteration" in capped.message or "violat" in capped.message


def test_a_study_stores_a_capped_solve_as_failed_and_retries_it(tmp_path):
    methods = EMBEDDED.replace('solver = "ipopt"', 'solver = "sqp"\noptions = { max_iter = 1 }')
    path = _study(tmp_path, [3], methods, extra='start = "linear"')
    first = run_study(load_study(path), tmp_path / "out", workers=1, executor="serial")
    assert first.failed == 1 and first.rows[0]["normalized"] == "iteration_limit"
    again = run_study(
        load_study(path), tmp_path / "out", workers=1, executor="serial", retry_failed=True
    )
    assert again.executed == 1


STALE = ("summary.json", "solution.csv", "plan.png", "steps.csv", "trajectory.csv")


@pytest.mark.parametrize("command", ["solve", "simulate"])
def test_a_command_leaves_only_its_own_files(tmp_path, command):
    """An earlier run's files are removed first; files that are not outputs stay."""
    out = tmp_path / "out"
    out.mkdir()
    for name in (*STALE, "closed_loop.gif", "summary.tmp.json", "events.csv"):
        (out / name).write_text("stale\n")
    (out / "notes.txt").write_text("mine\n")
    argv = {
        "solve": ["solve", str(MODELS / "case1.toml"), "--N", "3", "--start", "linear"],
        "simulate": ["simulate", str(MODELS / "case1.toml"), "--duration", "0.2"],
    }[command]
    assert main([*argv, "--out", str(out), "--no-plot"]) == 0
    left = {p.name for p in out.iterdir()} - {".lock"}
    expected = {
        "solve": {"summary.json", "solution.csv"},
        "simulate": {"summary.json", "trajectory.csv", "events.csv"},
    }[command]
    assert left == expected | {"notes.txt"}
    assert (out / "notes.txt").read_text() == "mine\n"
    assert json.loads((out / "summary.json").read_text())  # the new, whole one


@pytest.mark.parametrize("command", ["solve", "run", "simulate"])
def test_a_second_command_on_one_folder_is_a_clear_error(tmp_path, capsys, command):
    from wmr_ocp.outdir import folder_lock

    out = tmp_path / "out"
    argv = [command, str(MODELS / "case1.toml"), "--out", str(out), "--no-plot"]
    with folder_lock(out, "wmr-ocp run"):
        assert main(argv) == 2
    _error_line(capsys.readouterr().err, "another command is running on", "wmr-ocp run (pid")


@pytest.mark.parametrize("name", ["summary.json", "steps.csv"])
def test_an_output_file_that_is_a_folder_is_a_clear_error(tmp_path, capsys, name):
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    argv = ["solve", str(MODELS / "case1.toml"), "--N", "2", "--out", str(out)]
    assert main(argv) == 2
    _error_line(capsys.readouterr().err, f"{out / name} is a folder")


@pytest.mark.parametrize("kind", ["dangling", "loop"])
@pytest.mark.parametrize("command", ["solve", "run", "simulate"])
def test_a_broken_out_symlink_is_a_clear_error(tmp_path, capsys, kind, command):
    out = tmp_path / "out"
    if kind == "dangling":
        out.symlink_to(tmp_path / "nowhere")
    else:
        out.symlink_to(tmp_path / "out2")
        (tmp_path / "out2").symlink_to(out)
    argv = [command, str(MODELS / "case1.toml"), "--out", str(out), "--no-plot"]
    assert main(argv) == 2
    _error_line(capsys.readouterr().err, str(out))
    assert not (tmp_path / "nowhere").exists()


def test_atomic_files_leave_nothing_half_written(tmp_path, monkeypatch):
    """A write that fails (disk full) leaves the old file whole and no temporary."""
    import errno

    from wmr_ocp.outdir import OutputError, write_text

    path = tmp_path / "summary.json"
    write_text(path, '{"old": 1}\n')

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OutputError, match=r"cannot write .*summary\.json: No space left"):
        write_text(path, '{"new": 2}\n')
    monkeypatch.undo()
    assert path.read_text() == '{"old": 1}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_line_log_is_cut_back_to_its_last_whole_line(tmp_path, monkeypatch):
    import errno

    from wmr_ocp import outdir

    log = outdir.LineLog(tmp_path / "steps.csv")
    log.write("a,b\n1,2\n")
    real = os.write

    def half_then_full(fd, data):
        if len(data) > 4:
            return real(fd, data[:4])  # a partial write, as a filling disk gives
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outdir.os, "write", half_then_full)
    with pytest.raises(outdir.OutputError, match="No space left on device"):
        log.write("3,4,5,6,7\n")
    monkeypatch.undo()
    log.write("8,9\n")
    log.close()
    assert (tmp_path / "steps.csv").read_text() == "a,b\n1,2\n8,9\n"


def _limited(limit_bytes: int):
    """A preexec function: a file-size limit (writes past it fail with EFBIG)."""
    import resource

    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return apply


@pytest.mark.slow
@pytest.mark.parametrize("command", ["run", "solve"])
def test_a_file_size_limit_is_one_line_and_leaves_whole_lines(tmp_path, command):
    out = tmp_path / "out"
    argv = {
        "run": ["run", str(MODELS / "case1.toml"), "--steps", "12", "--quiet"],
        "solve": ["solve", str(MODELS / "case1.toml"), "--N", "40"],
    }[command]
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_ocp.cli", *argv, "--start", "linear", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
        preexec_fn=_limited(12_000),
    )
    assert proc.returncode == 1, proc.stderr
    _error_line(proc.stderr, "cannot write", "File too large")
    assert not (out / "summary.json").exists()  # the run did not finish
    for csv_file in out.glob("*.csv"):
        text = csv_file.read_text()
        assert text == "" or text.endswith("\n"), csv_file  # whole lines only
        if text:
            pd.read_csv(csv_file)
    assert not list(out.glob("*.tmp.*"))


@pytest.mark.slow
def test_a_killed_solve_leaves_no_summary_of_an_earlier_run(tmp_path):
    out = tmp_path / "out"
    argv = ["solve", str(MODELS / "case1.toml"), "--start", "linear", "--out", str(out)]
    assert main([*argv[:2], "--N", "4", *argv[2:], "--no-plot"]) == 0
    assert json.loads((out / "summary.json").read_text())["N"] == 4
    proc = _cli(*argv, "--N", "80", cwd=tmp_path)
    _wait_for(lambda: not (out / "summary.json").exists(), 60, proc)
    time.sleep(1.0)  # inside the solve
    proc.kill()
    proc.communicate(timeout=10)
    assert not (out / "summary.json").exists()  # not the N = 4 one beside new files


def test_the_solve_summary_keeps_both_switch_counts(tmp_path):
    from wmr_ocp.switched.files.commands import solve_problem
    from wmr_ocp.switched.files.problemfile import load_problem

    pf = load_problem(MODELS.parent / "examples" / "lotka_volterra_fishing.py")
    s = solve_problem(pf, solver_config("ipopt"), tmp_path, N=40, plot=False)
    assert s["success"] and isinstance(s["switches"], int)
    assert isinstance(s["switched_switches"], int) and s["switched_switches"] >= s["switches"]


@pytest.mark.slow
def test_the_plant_benchmark_runs():
    proc = subprocess.run(
        [sys.executable, str(MODELS.parent / "benchmarks" / "bench_plant.py")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    # It runs and says its figures; whether they meet its target is the benchmark's word
    # (speed is not a test's: these machines are noisy).
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "regime events" in proc.stdout and "energy balance residual" in proc.stdout


# -- issue 18: study-layer faults ----------------------------------------------------------
# A file that cannot be written (a full disk, a file-size limit) after the runs, a store
# that cannot be written, rows that are not runs, a worker that dies: one line on stderr,
# the documented exit status, and every finished run kept in results.sqlite. The solves
# are real (N = 2 and 3, IPOPT from the straight line, in this process).
def _cli_study(path: Path, out: Path, *flags: str, report: bool = False) -> int:
    """The study command, serial; without the report (its figures take most of the time)
    unless the test is about the report."""
    flags = (*flags, *(() if report else ("--no-report",)))
    return main(["study", str(path), "--out", str(out), "--executor", "serial", "--quiet", *flags])


def _stored_rows(out: Path) -> dict[str, object]:
    with sqlite3.connect(out / "results.sqlite") as db:
        return {h: json.loads(r) for h, r in db.execute("SELECT config_hash, row FROM runs")}


def _one_line(err: str, start: str = "wmr-ocp: error: ") -> str:
    assert "Traceback" not in err, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    assert err.startswith(start), err
    return err.rstrip("\n")


def _disk_error(code: int) -> OSError:
    return OSError(code, os.strerror(code))  # as write() raises it: no file name


def _named(path, name_ends: str) -> bool:
    """Whether ``path`` is the file ``name_ends`` or its temporary (files are written
    atomically: ``report.tmp.md`` first, then renamed)."""
    from wmr_ocp.outdir import temporary

    name = Path(str(path)).name
    return name.endswith(name_ends) or temporary(Path(name_ends)).name == name


def _fail_write_text(monkeypatch, name_ends: str, code: int) -> None:
    real = Path.write_text

    def write_text(self, *args, **kwargs):
        if _named(self, name_ends):
            raise _disk_error(code)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", write_text)


def _fail_table(monkeypatch, code: int = errno.ENOSPC) -> None:
    real = pd.DataFrame.to_csv

    def to_csv(self, path=None, *args, **kwargs):
        if path is not None and _named(path, "results.csv"):
            raise _disk_error(code)
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_csv", to_csv)


LINEAR = 'start = "linear"'


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG], ids=["ENOSPC", "EFBIG"])
def test_logs_that_cannot_be_written_keep_every_run(tmp_path, capsys, monkeypatch, code):
    """A log that cannot be written used to lose its run (every run, when logs/ was a
    file): now the run is stored without its log and the line names the logs."""
    _fail_write_text(monkeypatch, ".log", code)
    path, out = _study(tmp_path, [2, 3], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 1
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert "could not write the logs of 2 runs" in line and os.strerror(code) in line
    assert f"{out}/logs/" in line and f"the 2 finished runs are kept in {out}" in line
    rows = _stored_rows(out)
    assert len(rows) == 2 and all(r["success"] and r["log"] is None for r in rows.values())
    assert not any("write_error" in r for r in rows.values())  # not a column of the store
    assert len(pd.read_csv(out / "results.csv")) == 2
    assert f"Wrote {out}/results.csv" in captured.out


def test_one_log_that_cannot_be_written_is_named(tmp_path, capsys, monkeypatch):
    _fail_write_text(monkeypatch, ".log", errno.ENOSPC)
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 1
    line = _one_line(capsys.readouterr().err)
    (h,) = _stored_rows(out)
    assert f"could not write {out}/logs/{h}.log (No space left on device)" in line
    assert "writes its table and report" not in line  # they were written


def test_log_failure_is_in_the_outcome_of_run_study(tmp_path, monkeypatch):
    _fail_write_text(monkeypatch, ".log", errno.EFBIG)
    study = load_study(_study(tmp_path, [2], EMBEDDED, LINEAR))
    outcome = run_study(study, tmp_path / "out", executor="serial")
    assert outcome.executed == 1 and outcome.failed == 0
    assert len(outcome.unwritten) == 1 and "File too large" in outcome.unwritten[0]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG], ids=["ENOSPC", "EFBIG"])
def test_table_that_cannot_be_written_keeps_the_runs(tmp_path, capsys, monkeypatch, code):
    path, out = _study(tmp_path, [2, 3], EMBEDDED, LINEAR), tmp_path / "out"
    with monkeypatch.context() as mp:
        _fail_table(mp, code)
        assert _cli_study(path, out) == 1
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert f"could not write {out}/results.csv ({os.strerror(code)})" in line
    assert "the 2 finished runs are kept" in line and "without running them again" in line
    assert len(_stored_rows(out)) == 2 and not (out / "results.csv").exists()
    assert "Wrote" not in captured.out
    # Started again with room on the disk: nothing runs, the table is written.
    assert _cli_study(path, out) == 0
    assert "0 runs now, 2 stored before" in capsys.readouterr().out
    assert len(pd.read_csv(out / "results.csv")) == 2


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG], ids=["ENOSPC", "EFBIG"])
def test_report_that_cannot_be_written_keeps_the_runs(tmp_path, capsys, monkeypatch, code):
    _fail_write_text(monkeypatch, "report.md", code)
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out, report=True) == 1
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert f"could not write {out}/report.md ({os.strerror(code)})" in line
    assert len(_stored_rows(out)) == 1 and len(pd.read_csv(out / "results.csv")) == 1
    assert f"Wrote {out}/results.csv" in captured.out and "report.md" not in captured.out


def test_figure_that_cannot_be_written_is_named(tmp_path, capsys, monkeypatch):
    from matplotlib.figure import Figure

    def savefig(self, path, *args, **kwargs):
        raise _disk_error(errno.ENOSPC)

    monkeypatch.setattr(Figure, "savefig", savefig)
    path, out = _study(tmp_path, [2, 3], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out, report=True) == 1
    line = _one_line(capsys.readouterr().err)
    assert f"could not write {out}/time_vs_N.png (No space left on device)" in line
    assert len(_stored_rows(out)) == 2


def test_table_and_report_that_cannot_be_written_are_one_line(tmp_path, capsys, monkeypatch):
    _fail_table(monkeypatch)
    _fail_write_text(monkeypatch, "report.md", errno.EFBIG)
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out, report=True) == 1
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert f"{out}/results.csv (No space left on device) and {out}/report.md (File too" in line
    assert "Wrote" not in captured.out and len(_stored_rows(out)) == 1


class _FullDisk:
    """A sqlite3 connection whose inserts after the first fail as on a full disk."""

    def __init__(self, db):
        self._db, self._inserts = db, 0

    def execute(self, sql, *args):
        if sql.lstrip().startswith("INSERT"):
            self._inserts += 1
            if self._inserts > 1:
                raise sqlite3.OperationalError("database or disk is full")
        return self._db.execute(sql, *args)

    def __getattr__(self, name):
        return getattr(self._db, name)


def test_store_that_fills_up_mid_study_keeps_the_runs_before(tmp_path, capsys, monkeypatch):
    import wmr_ocp.switched.study.store as store

    real = sqlite3.connect
    monkeypatch.setattr(store.sqlite3, "connect", lambda p, *a, **k: _FullDisk(real(p)))
    path, out = _study(tmp_path, [2, 3, 4], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 1
    line = _one_line(capsys.readouterr().err)
    assert f"cannot store a finished run in {out}/results.sqlite (database or disk is" in line
    assert "the runs stored before it are kept" in line
    monkeypatch.undo()
    assert len(_stored_rows(out)) == 1 and len(pd.read_csv(out / "results.csv")) == 1


def test_read_only_store_is_said_before_the_first_run(tmp_path, capsys, monkeypatch):
    """Opened read-only (a sqlite read-only URI: chmod does not bind root), the store
    used to take the first computed run and end in a traceback."""
    import wmr_ocp.switched.study.store as store

    out = tmp_path / "out"
    assert _cli_study(_study(tmp_path, [2], EMBEDDED, LINEAR), out) == 0
    capsys.readouterr()
    real = sqlite3.connect
    monkeypatch.setattr(
        store.sqlite3, "connect", lambda p, *a, **k: real(f"file:{p}?mode=ro", uri=True)
    )
    assert _cli_study(_study(tmp_path, [2, 3], EMBEDDED, LINEAR), out) == 2
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert f"{out}/results.sqlite is read-only" in line and "--out" in line
    assert "runs now" not in captured.out  # no run was computed
    monkeypatch.undo()
    assert len(_stored_rows(out)) == 1


def _replace_row(out: Path, text: str) -> str:
    with sqlite3.connect(out / "results.sqlite") as db:
        (h,) = db.execute("SELECT config_hash FROM runs").fetchone()
        db.execute("UPDATE runs SET row = ? WHERE config_hash = ?", (text, h))
    return h


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("[]", "a JSON array"),
        ("3", "a JSON number"),
        ('"done"', "a JSON string"),
        ("null", "a JSON null"),
        ("{not json", "not JSON"),
        ("{}", "a row whose config_hash is None"),
        ('{"config_hash": "HASH", "normalized": "optimal"}', "a row without objective"),
        (
            '{"config_hash": "HASH", "normalized": "optimal", "objective": 1, "N": "two"}',
            "a row whose N is 'two'",
        ),
    ],
    ids=["array", "number", "string", "null", "not-json", "empty", "no-objective", "N-text"],
)
def test_stored_row_that_is_not_an_object_is_run_again(tmp_path, capsys, text, what):
    """A row ``[]`` used to end in an AttributeError; an object that is not the run's
    (edited by hand, another version's) was taken as finished."""
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 0
    with sqlite3.connect(out / "results.sqlite") as db:
        (h,) = db.execute("SELECT config_hash FROM runs").fetchone()
    _replace_row(out, text.replace("HASH", h))
    capsys.readouterr()
    assert _cli_study(path, out) == 0
    captured = capsys.readouterr()
    line = _one_line(captured.err, "wmr-ocp: warning: ")
    assert f"{out}/results.sqlite: 1 stored row is not a finished run ({what} where" in line
    assert h in line and "it is run again" in line
    assert "1 runs now, 0 stored before" in captured.out
    assert _stored_rows(out)[h]["success"] is True


def test_non_object_row_with_retry_failed(tmp_path, capsys):
    path, out = _study(tmp_path, [2, 3], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 0
    _replace_row(out, "[]")
    capsys.readouterr()
    assert _cli_study(path, out, "--retry-failed") == 0
    captured = capsys.readouterr()
    assert "1 runs now, 1 stored before" in captured.out
    assert "not a finished run" in _one_line(captured.err, "wmr-ocp: warning: ")


def test_non_object_row_is_a_python_warning_in_run_study(tmp_path):
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    run_study(load_study(path), out, executor="serial")
    _replace_row(out, "[]")
    with pytest.warns(RuntimeWarning, match="1 stored row is not a finished run"):
        again = run_study(load_study(path), out, executor="serial")
    assert again.executed == 1 and again.rows[0]["success"]


MAX_ITER_1 = EMBEDDED.replace('solver = "ipopt"', 'solver = "ipopt"\noptions = { max_iter = 1 }')


def test_study_of_which_every_run_failed_exits_1(tmp_path, capsys):
    path, out = _study(tmp_path, [2, 3], MAX_ITER_1, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 1
    captured = capsys.readouterr()
    last = captured.out.strip().splitlines()[-1]
    assert "2 failed (not optimal or acceptable; every run failed)" in last
    assert captured.err == ""  # a failed result, said on the last line as by solve
    assert _cli_study(path, out) == 1  # also when they were stored before
    assert "0 runs now, 2 stored before, 2 failed" in capsys.readouterr().out


def test_study_with_some_failed_runs_exits_0(tmp_path, capsys):
    methods = EMBEDDED + MAX_ITER_1.replace('name = "embedded"', 'name = "capped"')
    path, out = _study(tmp_path, [2], methods, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert "1 failed (not optimal or acceptable)" in last and "every run" not in last


def test_interrupted_study_whose_table_cannot_be_written_exits_130(tmp_path, capsys, monkeypatch):
    import wmr_ocp.hilare.study.run as run_module

    def interrupted(payload, log_dir=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_module, "execute_run", interrupted)
    _fail_table(monkeypatch)
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    assert _cli_study(path, out) == 130
    line = _one_line(capsys.readouterr().err, "wmr-ocp: interrupted; ")
    assert "results.sqlite" in line


def test_run_study_says_what_is_in_the_way_before_any_run(tmp_path):
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    (out / "logs").parent.mkdir()
    (out / "logs").write_text("a file\n")
    (out / "report.md").mkdir()  # not the runner's: only the CLI checks it
    with pytest.raises(WmrOcpError, match=r"out/logs is a file, where a folder is made"):
        run_study(load_study(path), out, executor="serial")
    assert not (out / "results.sqlite").exists()


def test_lock_that_is_a_folder_is_a_clear_error(tmp_path):
    (tmp_path / ".lock").mkdir()
    with pytest.raises(WmrOcpError, match=r"cannot open the lock file .*\.lock: Is a"):
        with folder_lock(tmp_path):
            pass


def _die(*args, **kwargs):
    """A worker that is killed (as by the kernel when memory runs out)."""
    os.kill(os.getpid(), signal.SIGKILL)


@pytest.mark.slow
def test_dead_start_worker_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    """It used to be a BrokenProcessPool traceback."""
    import wmr_ocp.switched.solving.starts.parallel as parallel_starts

    monkeypatch.setattr(parallel_starts, "_start_worker", _die)
    out = tmp_path / "solve"
    argv = ["solve", str(MODELS / "case1.toml"), "--N", "2", "--start", "multistart:6"]
    assert main([*argv, "--workers", "2", "--out", str(out), "--no-plot"]) == 1
    line = _one_line(capsys.readouterr().err)
    assert "a start worker process died" in line and "of 6 starts" in line
    assert "nothing of it was written" in line
    assert {p.name for p in out.iterdir()} <= {".lock"}  # the folder is made first, empty


@pytest.mark.slow
def test_dead_study_worker_is_a_fault_exit_1(tmp_path, capsys, monkeypatch):
    import wmr_ocp.hilare.study.run as run_module

    monkeypatch.setattr(run_module, "execute_run", _die)
    path, out = _study(tmp_path, [2], EMBEDDED, LINEAR), tmp_path / "out"
    code = main(["study", str(path), "--out", str(out), "--workers", "1", "--quiet"])
    assert code == 1
    line = _one_line(capsys.readouterr().err)
    assert "a worker process died" in line and "the finished runs are stored" in line


def test_report_of_a_problem_file_describes_the_problem(tmp_path):
    """The report of a problem file's study used to describe the robot's exact plant."""
    from .conftest import ROOT

    path = tmp_path / "lv.toml"
    path.write_text(
        f'study = "lv"\nproblem = "{(ROOT / "examples/lotka_volterra_fishing.py").as_posix()}"\n'
        'N = [4]\nstart = "linear"\n' + EMBEDDED + '\n[[method]]\nname = "sur"\n'
        'formulation = "sur"\nsolver = "ipopt"\n\n[[method]]\nname = "bonmin"\n'
        'formulation = "minlp"\nsolver = "bonmin"\noptions = { time_limit = 20.0 }\n'
    )
    out = tmp_path / "out"
    assert _cli_study(path, out, report=True) == 0
    report = (out / "report.md").read_text()
    assert "- problem: `Lotka-Volterra fishing (mintOC)`" in report
    assert "`sur`: sum-up rounding" in report
    for robot in ("plant", "friction", "robot", "duty_cycle", "hilare", "(20)-(21)"):
        assert robot not in report, robot
    assert "with the bounds that the problem file declares" in report


def test_report_of_a_scenario_still_describes_the_robot(tmp_path):
    methods = (
        EMBEDDED + '\n[[method]]\nname = "duty_cycle"\nformulation = "duty_cycle"\n'
        'solver = "ipopt"\n\n[[method]]\nname = "sur"\nformulation = "sur"\nsolver = "ipopt"\n'
    )
    path, out = _study(tmp_path, [2], methods, LINEAR), tmp_path / "out"
    assert _cli_study(path, out, report=True) == 0
    report = (out / "report.md").read_text()
    assert "- case: `case1`" in report and "the plant's exact friction" in report
    assert "`sur`: sum-up rounding" in report


@pytest.mark.slow
@pytest.mark.parametrize(
    ("kib", "code", "words"),
    [
        (16, 1, (".png (File too large)", "the 2 finished runs are kept in")),
        (2, 1, ("cannot write the study store", "file-size limit", "no run was started")),
    ],
    ids=["figure", "store"],
)
def test_real_file_size_limit(tmp_path, kib, code, words):
    """A real RLIMIT_FSIZE in the real interpreter (EFBIG; Python ignores SIGXFSZ)."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (kib * 1024, kib * 1024))

    path, out = _study(tmp_path, [2, 3], EMBEDDED, LINEAR), tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    argv = ["study", str(path), "--out", str(out), "--executor", "serial", "--quiet"]
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_ocp.cli", *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        preexec_fn=limit,
        timeout=120,
    )
    assert proc.returncode == code, proc.stderr
    line = _one_line(proc.stderr)
    assert all(w in line for w in words), line
    if kib > 2:
        assert len(_stored_rows(out)) == 2


def _under_address_limit(tmp_path, kib: int, *argv: str) -> subprocess.CompletedProcess:
    """The console script under a real RLIMIT_AS of ``kib`` KiB (``ulimit -v``), with
    the BLAS threads it chooses itself."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (kib * 1024, kib * 1024))

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    return subprocess.run(
        [sys.executable, "-m", "wmr_ocp.cli", *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        preexec_fn=limit,
        timeout=120,
    )


@pytest.mark.slow
def test_an_address_space_limit_does_not_hang_the_solver(tmp_path):
    """Under ``ulimit -v 700000`` CasADi's multi-threaded OpenBLAS used to spin for ever
    inside MUMPS, deaf to SIGTERM; the console script runs it with one thread."""
    argv = ["solve", str(EXAMPLES / "lotka_volterra_fishing.py"), "--N", "40"]
    proc = _under_address_limit(tmp_path, 700_000, *argv, "--start", "linear", "--no-plot")
    assert proc.returncode == 0, proc.stderr


def test_a_too_small_address_space_is_one_line(tmp_path):
    """Under 576 MiB an import fails or OpenBLAS spins: refused before anything loads."""
    proc = _under_address_limit(tmp_path, 400_000, "solve", str(MODELS / "case1.toml"))
    assert proc.returncode == 1, proc.stderr
    assert "ulimit -v" in _one_line(proc.stderr)


# -- issue 18: user code -------------------------------------------------------------------
# A user's problem file at run time: a vector field that reads its time argument, mode
# names the user chose, bounds that keep the states away from 0, horizons of any scale.
# The closed loops and solves here are real (IPOPT through CasADi, a few intervals).
from wmr_ocp import interrupts  # noqa: E402
from wmr_ocp.errors import UserCodeError  # noqa: E402
from wmr_ocp.switched import Mode, SwitchedOCP  # noqa: E402
from wmr_ocp.switched.loop import plants as vfplant_module  # noqa: E402
from wmr_ocp.switched.loop.plants import VectorFieldPlant  # noqa: E402

USER_PROBLEM = """\
import math

import pyomo.environ as pyo

from wmr_ocp.switched import Mode, SwitchedOCP


def problem():
    return SwitchedOCP(
        states={states},
        modes={modes},
        vector_field=lambda m, k, t, z, u: {field},
        running_cost=lambda m, k, t, z, u: {cost},
        z0={z0},
        T={T},
        target={target},
        state_bounds={bounds},
    )


META = {{"N": {N}}}
"""


def _problem_file(tmp_path, name="user", **fields) -> Path:
    """A problem file of one state x by default, with ``dx/dt`` = ``field``."""
    values = {
        "states": '("x",)',
        "modes": '(Mode("a"),)',
        "field": "[t]",
        "cost": "0.0",
        "z0": "(0.0,)",
        "T": "1.0",
        "target": "(None,)",
        "bounds": "None",
        "N": 4,
    } | fields
    path = tmp_path / f"{name}.py"
    path.write_text(USER_PROBLEM.format(**values))
    return path


def _cli_line(argv, capsys) -> tuple[int, str]:
    """Run the command line; its status and its one stderr line."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def _ocp(field, modes=None, **kw) -> SwitchedOCP:
    base = dict(
        states=("x",),
        modes=modes or (Mode("a"),),
        vector_field=field,
        running_cost=lambda m, k, t, z, u: 0.0,
        z0=(0.0,),
        T=1.0,
        target=(None,),
    )
    return SwitchedOCP(**(base | kw))


def test_closed_loop_of_a_time_varying_field_integrates_it_at_the_plants_time(tmp_path, capsys):
    """dx/dt = t from 0 on [0, 1]: x(1) = 0.5. The plant used to evaluate the field at
    t = T for every time and ended at x = 1."""
    path = _problem_file(tmp_path)
    out = tmp_path / "run"
    args = ["run", path, "--start", "linear", "--no-plot", "--quiet", "--out", out]
    code, err = _cli_line(args, capsys)
    assert code == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["final_state"]["x"] == pytest.approx(0.5, abs=1e-6)
    traj = pd.read_csv(out / "trajectory.csv")
    assert traj["x"].to_numpy() == pytest.approx(0.5 * traj["t"].to_numpy() ** 2, abs=1e-6)
    # The open loop agrees (Gauss-Legendre evaluates the field at the intervals' middles).
    out = tmp_path / "solve"
    args = ["solve", path, "--start", "linear", "--no-plot", "--scheme", "legendre1"]
    assert main([str(a) for a in [*args, "--out", out]]) == 0
    x = pd.read_csv(out / "solution.csv")["x"].to_numpy()
    assert x[-1] == pytest.approx(0.5, abs=1e-6)


def test_midpoint_rule_evaluates_a_time_varying_field_at_the_midpoint(tmp_path):
    """dx/dt = t: the midpoint rule is exact for it when the field gets the interval's
    midpoint time (with the interval's end it gave (N + 1) / (2 N), first order)."""
    out = tmp_path / "solve"
    args = ["solve", _problem_file(tmp_path), "--start", "linear", "--no-plot", "--out", out]
    assert main([str(a) for a in args]) == 0
    assert pd.read_csv(out / "solution.csv")["x"].iloc[-1] == pytest.approx(0.5, abs=1e-9)


def test_midpoint_rule_keeps_the_points_of_a_field_that_indexes_by_t():
    """A declaration whose field reads its own components at t (the robot's friction
    Expressions) cannot be given a time between the points: it keeps the labels."""
    from wmr_ocp.switched import build_model, discretize
    from wmr_ocp.switched.model.discretize import discretization

    def declare(m):
        m.gain = pyo.Expression(m.t, rule=lambda m, t: 1.0)

    ocp = _ocp(lambda m, k, t, z, u: [m.gain[t]], declare=declare)
    m = build_model(ocp)
    discretize(m, 4)
    assert discretization(m).field_time == "point"
    m = build_model(_ocp(lambda m, k, t, z, u: [t]))
    discretize(m, 4)
    assert discretization(m).field_time == "midpoint"
    m = build_model(_ocp(lambda m, k, t, z, u: [t]))
    discretize(m, 4, "backward_euler")  # implicit Euler evaluates at the interval's end
    assert discretization(m).field_time == "point"


@pytest.mark.parametrize(
    ("field", "final"),
    [
        (lambda m, k, t, z, u: [pyo.sin(t)], 1 - math.cos(2.0)),
        (lambda m, k, t, z, u: [pyo.Expr_if(t <= 1.0, 1.0, -1.0)], 0.0),
        (lambda m, k, t, z, u: [t * z["x"] + 1.0], None),  # x' = t x + 1, checked below
        (lambda m, k, t, z, u: [-z["x"] + 0 * t], 0.0),  # reads t, does not depend on it
    ],
)
def test_plant_evaluates_a_field_of_t_at_its_own_time(field, final):
    from scipy.integrate import solve_ivp

    plant = VectorFieldPlant(_ocp(field, T=2.0))
    plant.apply([("a", 0.0, 0.7, {}), ("a", 0.7, 2.0, {})])
    if final is None:
        ref = solve_ivp(lambda t, y: t * y + 1.0, (0, 2), [0.0], rtol=1e-11, atol=1e-12)
        final = ref.y[0, -1]
    assert plant.state()[0] == pytest.approx(final, abs=1e-6)
    assert plant.t == 2.0


@pytest.mark.parametrize(
    ("field", "words"),
    [
        (lambda m, k, t, z, u: [1.0 if t < 0.5 else 0.0], "raised PyomoException"),
        (lambda m, k, t, z, u: [math.sin(t)], "raised TypeError: Implicit conversion"),
        (lambda m, k, t, z, u: [pyo.value(t)], "other values than with t a number"),
        (lambda m, k, t, z, u: [t if isinstance(t, int | float) else None], "returned None"),
    ],
)
def test_plant_refuses_a_field_of_t_it_cannot_evaluate_at_its_time(field, words):
    with pytest.raises(UserCodeError) as info:
        VectorFieldPlant(_ocp(field))
    line = str(info.value)
    assert "mode 'a' changes with t" in line and words in line and "\n" not in line


def test_plant_keeps_an_autonomous_field_that_indexes_by_t():
    """A Param over the time set read as m.p[t] cannot take a Param index; its values do
    not change with t, so the field is autonomous and the plant evaluates it as before."""

    def declare(m):
        m.rate = pyo.Param(m.t, initialize=lambda m, t: -2.0, mutable=True)

    plant = VectorFieldPlant(_ocp(lambda m, k, t, z, u: [m.rate[t]], declare=declare))
    plant.apply([("a", 0.0, 1.0, {})])
    assert plant.state()[0] == pytest.approx(-2.0)


@pytest.mark.parametrize("name", ["gear-1", "a b", "a.b", "wheel(left)", "ß", "2nd", "a/b"])
def test_plant_takes_any_mode_name(name):
    """CasADi functions are named by number: a user's mode name is not an identifier."""
    ocp = _ocp(lambda m, k, t, z, u: [u["u"] if k == name else -1.0],
               modes=(Mode(name, {"u": (0.0, 2.0)}), Mode("brake")))  # fmt: skip
    plant = VectorFieldPlant(ocp)
    plant.apply([(name, 0.0, 0.5, {"u": 2.0}), ("brake", 0.5, 1.0, {})])
    assert plant.state()[0] == pytest.approx(0.5)
    assert list(plant.frame()["mode"].iloc[1:].unique()) == [name, "brake"]


def test_closed_loop_with_a_mode_name_casadi_refuses(tmp_path, capsys):
    path = _problem_file(
        tmp_path,
        modes='(Mode("gear-1", {"u": (0.0, 1.0)}), Mode("brake, hard"[:5]))',
        field='[u["u"] if k == "gear-1" else -z["x"]]',
        cost='u["u"] ** 2 if k == "gear-1" else 0.0',
        target="(0.5,)",
    )
    out = tmp_path / "run"
    code, err = _cli_line(
        ["run", path, "--start", "linear", "--no-plot", "--quiet", "--out", out], capsys
    )
    assert code == 0, err
    steps = pd.read_csv(out / "steps.csv")
    assert {"alpha_gear-1", "alpha_brake", "u_gear-1"} <= set(steps.columns)


def test_bounds_away_from_zero_print_no_pyomo_warning(tmp_path, capfd):
    """state_bounds with a lower bound above 0 (and controls that cannot be 0) used to
    flood stderr with W1002 for every point: solve and closed loop say nothing."""
    path = _problem_file(
        tmp_path,
        modes='(Mode("up", {"u": (1.0, 2.0)}), Mode("down"))',
        field='[u["u"] if k == "up" else -z["x"]]',
        z0="(1.5,)",
        target="(2.0,)",
        bounds='{"x": (1.0, 3.0)}',
    )
    capfd.readouterr()
    for cmd, extra in (
        ("solve", ["--start", "multistart:2", "--workers", "1"]),
        ("run", ["--quiet"]),
    ):
        args = [cmd, path, *extra, "--no-plot", "--out", tmp_path / cmd]
        if cmd == "run":
            args += ["--start", "linear"]
        assert main([str(a) for a in args]) == 0
    out, err = capfd.readouterr()
    assert "W1002" not in out + err and err == "", err


def test_plant_samples_the_horizon_whatever_its_scale():
    """The default spacing is T / 2000: T = 1e9 used to ask for 1e11 samples (37 GiB)."""
    for T in (1e-9, 1.0, 1e9):
        plant = VectorFieldPlant(_ocp(lambda m, k, t, z, u, T=T: [1.0 / T], T=T))
        assert plant.sample_dt == T / vfplant_module.SAMPLES_PER_HORIZON
        plant.apply([("a", 0.0, T / 2, {}), ("a", T / 2, T, {})])
        # 2000 samples and the start (one more per piece where T / 2 / dt rounds up)
        assert abs(len(plant.frame()) - vfplant_module.SAMPLES_PER_HORIZON - 1) <= 2
        assert plant.state()[0] == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(
    ("sample_dt", "words"),
    [
        (1e-9, "samples, above the limit of 1000000"),
        (0.0, "sample_dt must be a finite number > 0"),
        (float("nan"), "sample_dt must be a finite number > 0"),
        (-1.0, "sample_dt must be a finite number > 0"),
    ],
)
def test_plant_sample_spacing_is_checked_before_anything_runs(sample_dt, words):
    with pytest.raises(WmrOcpError, match=words):
        VectorFieldPlant(_ocp(lambda m, k, t, z, u: [1.0], T=10.0), sample_dt=sample_dt)


def test_plant_piece_far_past_the_horizon_is_checked():
    plant = VectorFieldPlant(_ocp(lambda m, k, t, z, u: [1.0]))
    with pytest.raises(WmrOcpError, match=r"piece \[0.0, 1000000.0\] of mode a: .* samples"):
        plant.apply([("a", 0.0, 1e6, {})])


@pytest.mark.parametrize(
    ("T", "field", "words"),
    [
        ("1e9", "[1e-9]", {}),  # x(T) = 1
        ("1e-9", "[1e9]", {}),
        ("1e300", '[z["x"]]', {"run": "is no longer finite from t = 70"}),  # e^(1e300)
        (
            "5e-324",
            "[1.0]",
            {"solve": "cannot be cut into N = 4 intervals", "run": "too short to sample"},
        ),
    ],
)
@pytest.mark.parametrize("cmd", ["solve", "run"])
def test_huge_or_tiny_horizon_in_a_problem_file(tmp_path, capsys, T, field, words, cmd):
    """A horizon of any scale is a correct run or one clear line, never a hang."""
    path = _problem_file(tmp_path, T=T, field=field, z0="(1.0,)" if "z" in field else "(0.0,)")
    args = [cmd, path, "--start", "linear", "--no-plot", "--out", tmp_path / "out"]
    args += ["--quiet"] if cmd == "run" else []
    t0 = time.time()
    code, err = _cli_line(args, capsys)
    assert time.time() - t0 < 30
    if cmd in words:
        assert code == 2 and err.count("\n") == 1, err
        assert words[cmd] in err and f"{path.resolve()}: " in err, err
    elif T == "1e300":  # IPOPT on e^(1e300): a failed solve, said so (status 1)
        assert code == 1 and err == ""
    else:
        assert code == 0, err
        if cmd == "run":
            s = json.loads((tmp_path / "out" / "summary.json").read_text())
            assert s["final_state"]["x"] == pytest.approx(1.0, rel=1e-6)
        else:
            x = pd.read_csv(tmp_path / "out" / "solution.csv")["x"]
            assert x.iloc[-1] == pytest.approx(1.0, rel=1e-6)


def test_plant_stops_an_integration_that_would_not_end(monkeypatch):
    """An oscillator over a horizon 1e7 times its period used to creep for hours."""
    monkeypatch.setattr(vfplant_module, "MAX_EVALUATIONS", 2000)
    ocp = SwitchedOCP(
        states=("x", "v"),
        modes=(Mode("a"),),
        vector_field=lambda m, k, t, z, u: [z["v"], -z["x"]],
        running_cost=lambda m, k, t, z, u: 0.0,
        z0=(1.0, 0.0),
        T=1e7,
    )
    plant = VectorFieldPlant(ocp)
    with pytest.raises(WmrOcpError, match=r"more than 2000 evaluations of the vector field"):
        plant.apply([("a", 0.0, 1e7, {})])


def test_plant_state_that_leaves_the_numbers_is_one_line(capfd):
    """sqrt of a state that turns negative: NaN, said at once, without numpy's warnings."""
    plant = VectorFieldPlant(_ocp(lambda m, k, t, z, u: [pyo.sqrt(z["x"]) - 1.0], z0=(0.1,)))
    with pytest.raises(WmrOcpError, match=r"is no longer finite from t = 0.1.*sqrt of a negative"):
        plant.apply([("a", 0.0, 1.0, {})])
    assert capfd.readouterr().err == ""


def test_an_interrupt_during_the_plants_integration_is_one(monkeypatch):
    """CasADi runs the signal handler inside its call and drops the KeyboardInterrupt: the
    plant reads the record (a signal that arrives as the field is evaluated)."""
    plant = VectorFieldPlant(_ocp(lambda m, k, t, z, u: [1.0]))
    calls = []
    f = plant._f["a"]

    def field_with_a_signal(*args):
        if len(calls) == 5:
            interrupts._pending.append(signal.SIGTERM)  # what the handler records
        calls.append(1)
        return f(*args)

    plant._f["a"] = field_with_a_signal
    try:
        with pytest.raises(KeyboardInterrupt):
            plant.apply([("a", 0.0, 1.0, {})])
    finally:
        interrupts._pending.clear()  # acted on (a command's handled() clears it)
    assert len(calls) == 6


@pytest.mark.slow
def test_an_ignored_sighup_stays_ignored(tmp_path):
    """Under ``nohup`` (SIGHUP ignored from the start) the terminal going away does not
    stop a run; a SIGTERM still does."""
    out = tmp_path / "run"
    # (the budget mode's slower steps: the run outlasts the signals)
    proc = _cli(
        "run", str(MODELS / "case1.toml"), "--steps", "40", "--start", "linear", "--out",
        str(out), "--quiet", "--no-plot", "--mode", "budget", cwd=tmp_path,
        ignored=(signal.SIGHUP,),
    )  # fmt: skip
    _wait_for(lambda: _rows(out / "steps.csv") >= 2, 120, proc)
    proc.send_signal(signal.SIGHUP)
    n = _rows(out / "steps.csv")
    _wait_for(lambda: _rows(out / "steps.csv") >= n + 2, 60, proc)  # it goes on
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err


@pytest.mark.slow
def test_sigterm_during_a_long_integration_exits_130(tmp_path):
    """The real signal in the real interpreter, while the plant integrates (an oscillator
    over 1e9 s: about a minute of evaluations before the budget would stop it)."""
    path = _problem_file(
        tmp_path, states='("x", "v")', field='[z["v"], -z["x"]]', z0="(1.0, 0.0)",
        T="1e9", target="(None, None)", N=2,
    )  # fmt: skip
    out = tmp_path / "run"
    proc = _cli(
        "run",
        str(path),
        "--start",
        "linear",
        "--no-plot",
        "--quiet",
        "--out",
        str(out),
        cwd=tmp_path,
    )
    time.sleep(8.0)  # the first plan takes well under a second; then the plant runs
    assert proc.poll() is None
    t_sig = time.time()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert time.time() - t_sig < 3.0 and "interrupted" in err and "Traceback" not in err


def test_python_api_errors_of_a_problem_file_name_it(tmp_path):
    """ProblemFile.build and the plant: UserCodeError with the file, the cause kept."""
    from wmr_ocp.switched.files.commands import problem_plant
    from wmr_ocp.switched.files.problemfile import load_problem

    path = _problem_file(tmp_path, field="[1 / (t - 0.5)]")
    pf = load_problem(path)  # t = 0 and T are fine
    with pytest.raises(UserCodeError) as info:
        pf.build(N=4)  # t = 0.5 is not
    assert str(info.value).startswith(
        f"{path.resolve()}: SwitchedOCP.vector_field: mode 'a' at t = 0.5"
    )
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    path = _problem_file(tmp_path, name="branch", field="[1.0 if t < 0.5 else 0.0]")
    with pytest.raises(UserCodeError, match=r"branch.py: SwitchedOCP.vector_field: mode 'a' chan"):
        problem_plant(load_problem(path))


# -- issue 18: what a hostile sweep found ------------------------------------------------
@pytest.mark.parametrize(
    ("field", "words"),
    [
        ('[1.0 / (z["x"] - z["x"])]', "ZeroDivisionError"),
        ('[float("nan") * z["x"]]', "it is nan"),
        ('[float("inf") + z["x"]]', "it is inf"),
    ],
)
def test_a_field_that_is_not_finite_where_the_solver_starts_is_the_users_error(
    tmp_path, capsys, field, words
):
    """A division by zero once ended in a ZeroDivisionError traceback from max_defect,
    and a NaN in four CasADi lines and "objective 0.0"."""
    path = _problem_file(tmp_path, field=field)
    code, err = _cli_line(["solve", path, "--start", "linear", "--out", tmp_path / "o"], capsys)
    line = _error_line(err, "SwitchedOCP.vector_field", "mode 'a' at t = 0", words)
    assert code == 2 and "start point" in line
    assert not (tmp_path / "o" / "summary.json").exists()


def test_a_running_cost_that_is_nan_at_the_start_is_the_users_error(tmp_path, capsys):
    path = _problem_file(tmp_path, cost='float("nan")')
    code, err = _cli_line(["solve", path, "--start", "linear", "--out", tmp_path / "o"], capsys)
    assert code == 2
    _error_line(err, "SwitchedOCP.running_cost", "not a finite number")


def test_declare_that_sets_a_param_to_nan_is_the_users_error():
    from wmr_ocp.errors import UserCodeError
    from wmr_ocp.switched import build_model

    def declare(m):
        m.z0["x"].set_value(float("nan"))

    with pytest.raises(UserCodeError, match=r"declare set m\.z0\['x'\] to nan"):
        build_model(_ocp(lambda m, k, t, z, u: [1.0], declare=declare))


def test_max_defect_of_a_point_that_cannot_be_evaluated_is_nan():
    from wmr_ocp.switched import build_model, discretize, max_defect

    m = build_model(_ocp(lambda m, k, t, z, u: [1.0 / (z["x"] + 2.0)]))
    discretize(m, 3)
    for v in m.z.values():
        v.set_value(-2.0)  # 1 / 0 at every point
    assert math.isnan(max_defect(m))


def test_a_figure_that_cannot_be_written_keeps_the_runs_data(tmp_path, capsys, monkeypatch):
    """A full disk at closed_loop.png used to lose events.csv and summary.json too."""
    from wmr_ocp.errors import UnwrittenFileError
    from wmr_ocp.hilare import plots

    def full(*args, **kwargs):
        raise UnwrittenFileError(tmp_path / "o" / "closed_loop.png", "No space left on device")

    monkeypatch.setattr("wmr_ocp.hilare.cli.save_figure", full, raising=False)
    monkeypatch.setattr("wmr_ocp.switched.results.plots.save_figure", full)
    assert plots is not None
    out = tmp_path / "o"
    argv = ["run", MODELS / "case1.toml", "--steps", "2", "--start", "linear", "--quiet"]
    code, err = _cli_line([*argv, "--out", out], capsys)
    assert code == 1
    _error_line(err, "closed_loop.png", "No space left on device", "summary.json are in")
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 2 and (out / "events.csv").exists()


def test_a_study_whose_runs_all_fail_still_writes_its_report(tmp_path, capsys):
    """No objective at all: the log axis of the objective panel crashed the report."""
    methods = EMBEDDED.replace('solver = "ipopt"', 'solver = "ipopt"\noptions = { max_iter = 1 }')
    path = _study(tmp_path, [2, 3], methods, extra=LINEAR)
    out = tmp_path / "out"
    assert _cli_study(path, out, report=True) == 1  # every run failed: exit 1
    assert (out / "report.md").exists() and (out / "time_vs_N.png").stat().st_size > 0


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_a_pipe_where_the_study_table_goes_is_refused_before_any_run(tmp_path, capsys):
    path = _study(tmp_path, [2], EMBEDDED, LINEAR)
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "results.csv")
    assert _cli_study(path, out) == 2
    line = _error_line(capsys.readouterr().err, "results.csv", "not a regular file")
    assert "pipe" in line and not (out / "results.sqlite").exists()


def test_an_input_named_like_an_output_in_its_own_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    scenario = out / "events.csv"
    scenario.write_text((MODELS / "case1.toml").read_text().replace('"hilare.toml"',
                        f'"{(MODELS / "hilare.toml").as_posix()}"'))  # fmt: skip
    before = scenario.read_text()
    code, err = _cli_line(["run", scenario, "--steps", "1", "--out", out, "--quiet"], capsys)
    assert code == 2
    _error_line(err, "is an input of wmr-ocp run", "give another --out")
    assert scenario.read_text() == before


def test_blocksqp_says_why_it_cannot_run_here():
    from .conftest import one_third

    res = solver_config("blocksqp").backend().solve(one_third(4))
    assert not res.success
    assert res.message.startswith("the solver cannot run in this install")
    assert "libcasadi_linsol_ma27" in res.message and "\n" not in res.message


def test_python_api_misuse_is_a_clear_error():
    from wmr_ocp.errors import ConfigError
    from wmr_ocp.switched import build_model, discretize, run_closed_loop

    with pytest.raises(WmrOcpError, match="build_model takes a SwitchedOCP, got NoneType"):
        build_model(None)
    with pytest.raises(WmrOcpError, match="build_model takes a SwitchedOCP, got dict"):
        build_model({"states": ("x",)})
    with pytest.raises(ConfigError, match="must be a dict of options, got list"):
        solver_config("ipopt", [("tol", 1e-6)])
    ocp = _ocp(lambda m, k, t, z, u: [1.0])
    m = build_model(ocp)
    with pytest.raises(WmrOcpError, match="must be at most 5000 intervals"):
        discretize(m, 10**7)  # refused at once, before hours of building
    with pytest.raises(WmrOcpError, match="objectives from discretize"):
        solver_config("ipopt").backend().solve(m)
    discretize(m, 3)
    with pytest.raises(WmrOcpError, match="the Plant protocol"):
        run_closed_loop(m, solver_config("ipopt"), None)
    plant = VectorFieldPlant(ocp)
    for bad in ("garbage", [("a", 0.0, 0.5)], [("a", "0", 0.5, {})], [("a", 0.0, 0.5, 3)]):
        with pytest.raises(WmrOcpError, match=r"a piece must be \(mode, t0, t1"):
            plant.apply(bad)


@pytest.mark.slow
def test_signals_in_a_row_stop_a_run_once(tmp_path):
    """SIGINT, SIGINT, SIGTERM 50 ms apart: exit 130, one line, no 'Exception ignored'."""
    out = tmp_path / "run"
    proc = _cli(
        "run", str(MODELS / "case1.toml"), "--steps", "40", "--start", "linear", "--out",
        str(out), "--quiet", "--no-plot", "--mode", "budget", cwd=tmp_path,
    )  # fmt: skip
    # (the budget mode's steps, 40-90 ms: the default real-time steps, about 10 ms, once
    # finished the 38 steps left before the signals came, in a CI run)
    _wait_for(lambda: _rows(out / "steps.csv") >= 2, 120, proc)
    for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM):
        proc.send_signal(sig)
        time.sleep(0.05)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Exception ignored" not in err and "Traceback" not in err
    assert "wmr-ocp: interrupted; kept" in err


def test_a_success_whose_point_violates_the_constraints_is_a_failure(tmp_path, capsys):
    """Tolerances of 1e10 made IPOPT's first point a "success", the state equations off
    by 13: the backend checks the point it returns."""
    cfg = _solver_file(
        tmp_path,
        "ipopt",
        "tol = 1e10\nconstr_viol_tol = 1e10\ndual_inf_tol = 1e10\ncompl_inf_tol = 1e10",
    )
    out = tmp_path / "out"
    argv = ["solve", MODELS / "case1.toml", "--N", "4", "--start", "linear", "--no-plot"]
    code = main([str(a) for a in [*argv, "--solver", cfg, "--out", out]])
    s = json.loads((out / "summary.json").read_text())
    assert code == 1 and s["normalized"] == "infeasible" and s["success"] is False
    assert "violates the constraints by" in s["message"]
    said = capsys.readouterr().out.strip().splitlines()[-1]
    assert said.startswith("Solve_Succeeded (infeasible: the solver said Solve_Succeeded")


def test_an_interrupt_that_casadi_turns_into_a_system_error_is_an_interrupt():
    """A signal handler that runs inside CasADi's Python code (DM.__array__ in the
    plant's field) raises KeyboardInterrupt there, and SWIG hands it back as a
    SystemError caused by it (seen once in CI): the plant still stops as interrupted."""
    import numpy as np

    from wmr_ocp.switched.loop.plants import PieceGuard

    def rhs(t, y):
        interrupts._pending.append(signal.SIGTERM)
        try:
            raise KeyboardInterrupt("SIGTERM")
        except KeyboardInterrupt as ki:
            raise SystemError("returned a result with an exception set") from ki

    guard = PieceGuard(rhs, "a", 0.0, 1.0)
    try:
        with pytest.raises(KeyboardInterrupt):
            guard(0.0, np.zeros(1))
    finally:
        interrupts._pending.clear()
