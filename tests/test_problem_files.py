"""Anyone's problem from the command line: problem files, MINLP by a flag, studies."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from wmr_ocp.cli import main

from .conftest import MODELS, ROOT

LV = ROOT / "examples" / "lotka_volterra_fishing.py"
CATALYST = ROOT / "examples" / "catalyst_mixing.py"


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wmr-ocp: error: "), err
    return err[0]


def test_solve_a_problem_file(tmp_path):
    out = tmp_path / "lv"
    code = main(["solve", str(LV), "--N", "100", "--start", "linear", "--out", str(out)])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mode_domain"] == "embedded" and s["N"] == 100 and s["success"]
    assert s["published"]["relaxed"] == 1.34408
    assert s["objective"] == pytest.approx(1.341594, rel=1e-5)  # N = 100 (see the file)
    assert s["relative_error"] < 3e-3
    assert s["switched_objective"] >= s["objective"] and s["switches"] >= 1
    df = pd.read_csv(out / "solution.csv")
    assert {"t", "x0", "x1", "alpha_idle", "alpha_fish", "active_mode"} <= set(df)
    assert (out / "plan.png").stat().st_size > 0


def test_minlp_by_a_flag(tmp_path, capsys):
    out = tmp_path / "bonmin"
    args = ["solve", str(MODELS / "case1.toml"), "--solver", "bonmin", "--integer"]
    assert main([*args, "--N", "6", "--out", str(out), "--no-plot"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mode_domain"] == "minlp" and s["bang_bang_fraction"] == 1.0
    assert s["bound_kind"].startswith("local")
    capsys.readouterr()
    # An MINLP solver given the relaxed problem is an explicit choice, or an error.
    bad = ["solve", str(MODELS / "case1.toml"), "--N", "4", "--out", str(tmp_path / "x")]
    assert main([*bad, "--solver", "scip"]) == 2
    assert "add --integer" in _one_error(capsys)
    assert main([*bad, "--solver", "ipopt", "--integer"]) == 2
    assert "--integer solves the mixed-integer problem" in _one_error(capsys)
    assert main([*bad, "--solver", "bonmin", "--integer", "--time-limit", "-1"]) == 2
    assert "--time-limit must be" in _one_error(capsys)


def test_integer_problem_file_with_a_time_limit(tmp_path):
    out = tmp_path / "cat"
    args = ["solve", str(CATALYST), "--N", "10", "--solver", "bonmin", "--integer"]
    assert main([*args, "--time-limit", "30", "--out", str(out), "--no-plot"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mode_domain"] == "minlp" and s["bang_bang_fraction"] == 1.0


def test_closed_loop_of_a_problem_file(tmp_path):
    out = tmp_path / "run"
    args = ["run", str(CATALYST), "--steps", "20", "--start", "linear", "--out", str(out)]
    assert main([*args, "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 20 and s["failed_steps"] == 0 and s["translations"] == 1
    assert len(pd.read_csv(out / "steps.csv")) == 20
    assert (out / "closed_loop.png").stat().st_size > 0
    # The default step policy with ipopt is the budget one, as for the robot.
    assert s["mode"] == "budget"
    assert set(pd.read_csv(out / "steps.csv")["solve"]) <= {"converged", "real_time", "rescued"}


@pytest.mark.parametrize("mode", ["budget", "rti", "converged"])
def test_every_step_policy_runs_a_problem_file(tmp_path, mode):
    """A problem file has the robot's real-time loop too (issue 19): the policy is generic."""
    out = tmp_path / mode
    lv = CATALYST.parent / "lotka_volterra_fishing.py"
    args = ["run", str(lv), "--steps", "12", "--start", "linear", "--mode", mode]
    assert main([*args, "--out", str(out), "--quiet", "--no-plot"]) == 0
    steps = pd.read_csv(out / "steps.csv")
    assert list(steps.columns)[:9] == [
        "step", "t", "status", "normalized", "iterations", "solve_time_s", "objective",
        "fallback", "solve",
    ]  # fmt: skip
    assert len(steps) == 12 and not steps["fallback"].any()
    later = set(steps["solve"][1:])
    assert later == ({"converged"} if mode == "converged" else {"real_time"})
    s = json.loads((out / "summary.json").read_text())
    assert s["mode"] == mode and s["failed_steps"] == 0
    if mode == "rti":
        assert steps["iterations"][1:].max() == 1  # one QP per step


def test_the_budget_policy_needs_ipopt_or_sqp_for_a_problem_file(tmp_path, capsys):
    args = ["run", str(CATALYST), "--mode", "budget", "--solver", "pounce"]
    assert main([*args, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "--mode budget: the budget mode needs ipopt or sqp" in _one_error(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("META = {}\n", "problem", "must be a function problem()"),
        ("def problem():\n    return 1\n", "META", "must be a dict"),
        ("def problem():\n    return 1\nMETA = {'N': 4}\n", "problem", "must return a SwitchedOCP"),
        ("def problem():\n    return 1\nMETA = {'grid': 4}\n", "META.grid", "unknown key"),
        ("def problem():\n    return 1\nMETA = {'N': 0}\n", "META.N", "integer >= 1"),
        ("def problem():\n    return 1\nMETA = {'scheme': 'rk4'}\n", "META.scheme", "one of"),
        ("import nope\n", "", "fails on import: ModuleNotFoundError"),
    ],
)
def test_bad_problem_files_are_one_line(tmp_path, capsys, text, key, fragment):
    path = tmp_path / "p.py"
    path.write_text(text)
    assert main(["solve", str(path), "--out", str(tmp_path / "o")]) == 2
    line = _one_error(capsys)
    assert str(path) in line and fragment in line and (not key or f"key '{key}'" in line)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_study_of_a_problem_file_writes_table_ii(tmp_path):
    study = tmp_path / "lv.toml"
    study.write_text(
        f'study = "lv"\nproblem = "{LV.as_posix()}"\nN = [10]\nstart = "multistart:2"\n'
        '[[method]]\nname = "embedded"\nformulation = "embedded"\nsolver = "ipopt"\n'
        '[[method]]\nname = "bonmin_bb"\nformulation = "minlp"\nsolver = "bonmin"\n'
        "options = { time_limit = 20.0 }\n"
        '[[method]]\nname = "bonmin_oa"\nformulation = "minlp"\nsolver = "bonmin_oa"\n'
        "options = { time_limit = 20.0 }\n"
        '[[method]]\nname = "sur"\nformulation = "sur"\nsolver = "ipopt"\n'
    )
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--executor", "serial", "--quiet"]) == 0
    report = (out / "report.md").read_text()
    assert "Table II" in report and "held at 1 of 1 grid sizes" in report
    df = pd.read_csv(out / "results.csv")
    assert set(df["formulation"]) == {"embedded", "minlp", "sur"}
    assert (df["scenario"] == "Lotka-Volterra fishing (mintOC)").all()
