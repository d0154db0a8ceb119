"""Faults never become results: interrupts, killed processes, failed solves, sentinels.

The interrupt tests start the real command line in a subprocess and send it real
signals; they take a few seconds each and are marked ``slow`` (they run in CI).
"""

from __future__ import annotations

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
from wmr_ocp.switched.solvers import solver_config
from wmr_ocp.switched.solvers.nl_backend import finite_number
from wmr_ocp.switched.solvers.result import SolveResult, row_failed
from wmr_ocp.switched.study.store import folder_lock

from .conftest import MODELS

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
def _cli(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "wmr_ocp.cli", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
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
    assert traj["t"].max() == pytest.approx(len(steps) * h, abs=1e-9)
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
