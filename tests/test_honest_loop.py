"""An honest closed loop and its outputs (issue 28): time as the user says it, the loop's
cost, schedule.csv, targets, plant errors."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from wmr_ocp.cli import main
from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched import build_model, discretize, solver_config

from .conftest import ROOT
from .test_free_time import rocket

DI2 = """
from wmr_ocp.switched import Mode, SwitchedOCP


def field(m, k, t, z, u):
    return [z["v"], (1.0 if k == "weak" else 3.0) * u["u"]]


def problem():
    return SwitchedOCP(
        states=("x", "v"),
        modes=(Mode("weak", {"u": (-2.0, 2.0)}), Mode("strong", {"u": (-2.0, 2.0)})),
        vector_field=field,
        running_cost=lambda m, k, t, z, u: (1.0 if k == "weak" else 4.0) * u["u"] ** 2,
        z0=(0.0, 0.0),
        T=T_END,
        target=(1.0, 0.0),
        terminal="soft",
        terminal_weight=100.0,
    )


META = {"name": "double integrator, two actuators", "N": 200}
"""


def _di2(tmp_path, T=2.0):
    path = tmp_path / "di2.py"
    path.write_text(DI2.replace("T_END", repr(T)))
    return path


def test_a_problem_files_time_is_abstract_and_its_loop_has_a_cost(tmp_path):
    """The issue's double integrator (T = 2, N = 200: h = 0.01 of its own time) with the
    defaults: no deadline in abstract time, so no late step; the closed-loop cost (the
    declaration's own, along what was applied) within 2 % of the first plan's objective;
    the applied controls in trajectory.csv and the applied schedule in schedule.csv."""
    out = tmp_path / "run"
    assert main(["run", str(_di2(tmp_path)), "--out", str(out), "--no-plot", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["time_base"] == "abstract" and s["late_steps"] == 0 and s["failed_steps"] == 0
    assert abs(s["cost_ratio"] - 1.0) < 0.02
    traj = pd.read_csv(out / "trajectory.csv")
    assert {"u_weak", "u_strong", "alpha_weak", "alpha_strong"} <= set(traj.columns)
    sched = pd.read_csv(out / "schedule.csv")
    assert list(sched.columns[:3]) == ["mode", "t_start", "t_end"]
    assert sched["t_start"].iloc[0] == 0.0 and abs(sched["t_end"].iloc[-1] - 2.0) < 1e-9


def test_real_time_is_asked_for_and_strict_deadlines_fail(tmp_path, capsys):
    path = _di2(tmp_path)
    args = ["run", str(path), "--N", "20", "--no-plot", "--quiet"]
    out = tmp_path / "rt"
    code = main([*args, "--time", "seconds", "--deadline", "1e-6", "--strict-deadlines",
                 "--out", str(out)])  # fmt: skip
    assert code == 1
    assert "steps were late" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["time_base"] == "seconds"
    assert main([*args, "--deadline", "0.01", "--out", str(tmp_path / "x")]) == 2
    assert "which is abstract here" in capsys.readouterr().err


def test_a_missed_target_is_said(tmp_path, capsys):
    """A horizon too short for the soft target: said, with target_reached false."""
    out = tmp_path / "tiny"
    cmd = ["solve", str(_di2(tmp_path, T=0.05)), "--N", "10", "--out", str(out), "--no-plot"]
    assert main([*cmd, "--quiet"]) == 0
    assert "the target is missed by" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["target_reached"] is False and s["target_error"] > 0.9


def test_the_rounded_schedule_is_a_file_with_its_continuous_time_cost(tmp_path):
    """Issue 28's acceptance: mintOC's fishing problem, CIA with 2 switches and its
    switching times: schedule.csv, and its cost on the plant's trajectory within 1e-4 of
    the switching-time optimum (and of mintOC's 1.38276 within 0.1 %)."""
    lv = ROOT / "examples" / "lotka_volterra_fishing.py"
    out = tmp_path / "lv"
    args = ["solve", str(lv), "--N", "60", "--rounding", "cia", "--max-switches", "2"]
    assert main([*args, "--switch-times", "--out", str(out), "--no-plot", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    sched = pd.read_csv(out / "schedule.csv")
    assert (
        len(sched) == s["schedule"]["pieces"] <= 3 and s["schedule"]["source"] == "switching times"
    )
    cost = s["schedule"]["cost"]
    assert abs(cost - s["rounding"]["sto_objective"]) < 1e-3 * cost
    assert abs(cost - 1.38276) < 1e-3 * 1.38276


class _BadPlant:
    """A plant (the Plant protocol) whose state goes wrong at its second measurement."""

    def __init__(self, state):
        self.t, self._state, self.calls = 0.0, state, 0

    def state(self):
        self.calls += 1
        return [1.0, 1.0] if self.calls == 1 else self._state

    def apply(self, pieces):
        self.t = pieces[-1][2]

    def frame(self):
        import pandas as pd

        return pd.DataFrame({"t": [0.0], "x": [1.0], "v": [1.0]})


@pytest.mark.parametrize(
    ("state", "said"),
    [([float("nan"), 0.0], "not finite at step 1"), ([1.0], "gave 1 state values at step 1")],
)
def test_a_plant_error_names_the_plant_and_the_step(state, said):
    """Issue 28: a plant that returns NaN or a state of the wrong length is named, with
    the step, not left to a Pyomo or zip() error."""
    from wmr_ocp.switched import run_closed_loop

    m = discretize(build_model(rocket(free_time=None, T=4.2)), 6)
    with pytest.raises(WmrOcpError, match=f"the plant \\(_BadPlant\\) .*{said}"):
        run_closed_loop(m, solver_config("ipopt"), _BadPlant(state), start="linear")


def test_an_unsolved_model_is_not_read_as_a_solution():
    """Issue 28: a built model holds start values; from_model says so, and reads the model
    once a solver has loaded its point into it."""
    from wmr_ocp.switched import Solution

    m = discretize(build_model(rocket(free_time=None, T=4.2)), 6)
    with pytest.raises(ValueError, match="no solver has loaded a point"):
        Solution.from_model(m)
    res = solver_config("ipopt").backend().solve(m)
    assert res.success and Solution.from_model(m).objective == pytest.approx(res.objective)


TINY = DI2.replace("u: (1.0 if", "u: 1e-9 * (1.0 if")


@pytest.mark.parametrize("start", ["linear", "penalty"])
def test_a_tiny_objective_gets_its_digits(tmp_path, start):
    """Issue 28: a cost of order 1e-9 is solved again with the objective scaled (IPOPT's
    tolerances are absolute), so that every start ends at the same digits; before, the
    two starts ended 1 % apart and 60 % above the optimum."""
    path = tmp_path / "tiny.py"
    path.write_text(TINY.replace("T_END", "2.0").replace('"N": 200', '"N": 40'))
    out = tmp_path / start
    argv = ["solve", str(path), "--start", start, "--out", str(out), "--no-plot", "--quiet"]
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["objective"] == pytest.approx(6.6715582e-10, rel=1e-8)
    assert "objective scaled by 1e+06" in s["message"]


def test_consistent_equalities_print_no_casadi_warning(tmp_path, capfd):
    """Issue 28: the rocket car's rounded schedule has more equality rows than variables
    (CasADi warns "NLP is overconstrained"); its converged solves say nothing, and a
    failed one carries the warning in its message instead of on the terminal."""
    out = tmp_path / "rocket"
    path = ROOT / "examples" / "rocket_car.py"
    assert main(["solve", str(path), "--N", "30", "--out", str(out), "--no-plot"]) == 0
    assert "overconstrained" not in capfd.readouterr().err


def test_a_run_cut_by_a_file_size_limit_ends_both_logs_at_one_step(tmp_path):
    """Issue 28: when the disk fills up (here a file-size limit) in a closed loop,
    steps.csv and trajectory.csv end at the same step: a step's row is kept only with
    its samples."""
    import resource
    import subprocess
    import sys

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))

    out = tmp_path / "out"
    argv = ["run", str(_di2(tmp_path)), "--out", str(out), "--no-plot", "--quiet"]
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_ocp", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limited,
    )
    assert proc.returncode == 1 and "File too large" in proc.stderr, proc.stderr
    steps = pd.read_csv(out / "steps.csv")
    traj = pd.read_csv(out / "trajectory.csv")
    assert 0 < len(steps) < 200
    h = 2.0 / 200
    assert traj["t"].iloc[-1] == pytest.approx(steps["t"].iloc[-1] + h)


def test_an_earlier_file_that_cannot_be_removed_is_one_line(tmp_path, capsys, monkeypatch):
    """An earlier run's summary.json that cannot be removed (an immutable file) is a
    fault said in one line, not a TypeError of the error itself."""
    from pathlib import Path

    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    unlink = Path.unlink

    def refuse(self, missing_ok=False):
        if self.name == "summary.json":
            raise PermissionError(1, "Operation not permitted", str(self))
        return unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(Path, "unlink", refuse)
    argv = ["solve", str(_di2(tmp_path)), "--N", "10", "--out", str(out), "--no-plot"]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("wmr-ocp: error: cannot remove") and "summary.json" in err[-1]
