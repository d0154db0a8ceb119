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


LV = CATALYST.parent / "lotka_volterra_fishing.py"


def test_study_of_cia_switch_limits_reports_the_switched_cost_against_k(tmp_path):
    """Issue 23: a study's cia methods at a few K give their rows (switches within K, the
    schedule's deviation, its cost J >= J_E, J_sto where asked) and the report's table
    and figure of the switched cost against K."""
    study = tmp_path / "lv_cia.toml"
    methods = "".join(
        f'[[method]]\nname = "cia_{k}"\nformulation = "cia"\nsolver = "ipopt"\n'
        f"max_switches = {k}\nswitch_times = true\n"
        for k in (2, 4)
    )
    study.write_text(
        f'study = "lv_cia"\nproblem = "{LV.as_posix()}"\nN = [30]\nstart = "linear"\n'
        '[[method]]\nname = "embedded"\nformulation = "embedded"\nsolver = "ipopt"\n'
        '[[method]]\nname = "cia"\nformulation = "cia"\nsolver = "ipopt"\n' + methods
    )
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--executor", "serial", "--quiet"]) == 0
    df = pd.read_csv(out / "results.csv").set_index("method")
    assert (df["normalized"] == "optimal").all()
    J_E = df.loc["embedded", "objective"]
    for name, k in (("cia_2", 2), ("cia_4", 4), ("cia", None)):
        r = df.loc[name]
        assert r["formulation"] == "cia" and r["cia_status"] == "optimal"
        assert pd.isna(r["max_switches"]) if k is None else r["max_switches"] == k
        assert k is None or r["switches"] <= k
        assert r["objective"] >= J_E * (1 - 1e-6) and r["cia_deviation"] > 0
        assert pd.isna(r["J_sto"]) == (k is None)  # switch_times only where asked
    # fewer switches allowed, a schedule further from the relaxed weights
    assert df.loc["cia_2", "cia_deviation"] >= df.loc["cia_4", "cia_deviation"]
    assert df.loc["cia_4", "cia_deviation"] >= df.loc["cia", "cia_deviation"] - 1e-12
    assert df.loc["cia_2", "J_sto"] <= df.loc["cia_2", "objective"] + 1e-9
    report = (out / "report.md").read_text()
    assert "Switch limits: combinatorial integral approximation" in report
    assert "held in 3 of 3 switched runs" in report
    assert (out / "switches_vs_cost.png").stat().st_size > 0


def test_cia_with_a_switch_limit_and_switching_times_from_the_command_line(tmp_path):
    """Issue 23: the 2-switch schedule of the fishing problem, its switching times
    optimized, within 0.5 % of mintOC's 2-switch solution (1.38276) or better."""
    out = tmp_path / "cia"
    args = ["solve", str(LV), "--N", "100", "--start", "linear", "--rounding", "cia"]
    args += ["--max-switches", "2", "--switch-times", "--no-plot", "--out", str(out)]
    assert main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    r = s["rounding"]
    assert r["method"] == "cia" and r["max_switches"] == 2 and r["switches"] <= 2
    assert r["status"] == "optimal" and r["deviation"] > 0
    assert s["switched_switches"] == r["switches"]  # the summary's older keys agree
    assert s["switched_objective"] == pytest.approx(r["resolved_objective"])
    assert r["simulated_objective"] >= r["resolved_objective"] - 1e-9  # controls re-solved
    assert r["sto_objective"] <= 1.38276 * 1.005
    assert len(r["sto_switch_times"]) == 2 and r["sto_switches"] <= 2


def test_sur_is_the_default_rounding_and_cia_unlimited_is_no_worse(tmp_path):
    runs = {}
    for name, extra in (("sur", []), ("cia", ["--rounding", "cia"])):
        out = tmp_path / name
        args = ["solve", str(LV), "--N", "60", "--start", "linear", "--no-plot"]
        assert main([*args, *extra, "--out", str(out)]) == 0
        runs[name] = json.loads((out / "summary.json").read_text())["rounding"]
    assert runs["sur"]["method"] == "sur" and runs["sur"]["sto_objective"] is None
    assert runs["cia"]["deviation"] <= runs["sur"]["deviation"] + 1e-12


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--max-switches", "2"], "--max-switches needs --rounding cia"),
        (["--min-dwell", "1"], "--min-dwell needs --rounding cia"),
        (["--rounding", "cia", "--max-switches", "-1"], "--max-switches must be an integer >= 0"),
        (["--rounding", "cia", "--min-dwell", "0"], "--min-dwell must be a finite number"),
        (["--rounding", "cia", "--min-dwell", "nan"], "--min-dwell must be a finite number"),
        (["--rounding", "cia", "--solver", "bonmin", "--integer"], "drop --integer"),
    ],
)
def test_bad_rounding_flags_are_one_line(tmp_path, capsys, extra, words):
    args = ["solve", str(LV), "--out", str(tmp_path / "o"), *extra]
    assert main(args) == 2
    assert words in _one_error(capsys)
    assert not (tmp_path / "o").exists()


def test_rounding_flags_are_for_problem_files(tmp_path, capsys):
    args = ["solve", str(CATALYST.parents[1] / "models" / "case1.toml"), "--rounding", "cia"]
    assert main([*args, "--out", str(tmp_path / "o")]) == 2
    assert "--rounding is for problem files" in _one_error(capsys)
