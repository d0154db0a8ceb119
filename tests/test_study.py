"""The study layer: the mixed-integer switch, sum-up rounding, MINLP solvers (real ones),
study files, resume, and the process-pool and Dask executors."""

from __future__ import annotations

import json
import math
import shutil
import sqlite3

import numpy as np
import pandas as pd
import pyomo.environ as pyo
import pytest

from wmr_ocp import ConfigError, WmrOcpError
from wmr_ocp.hilare.cli import main
from wmr_ocp.hilare.controller import build_wmr_model, metrics
from wmr_ocp.hilare.plant import sum_up_rounding
from wmr_ocp.hilare.study import RESULT_COLUMNS, load_study, run_study, write_report
from wmr_ocp.switched import set_mode_domain
from wmr_ocp.switched.backends import solver_config, structure_signature
from wmr_ocp.switched.backends.output import bonmin_log_numbers
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.solving.starts import DEFAULT_START, solve

from .conftest import MODELS, ROOT

SMALL = f"""
study = "small"
scenario = "{(MODELS / "case1.toml").as_posix()}"
N = [2, 3]

[[method]]
name = "embedded"
formulation = "embedded"
solver = "ipopt"

[[method]]
name = "bonmin_bb"
formulation = "minlp"
solver = "bonmin"
options = {{ time_limit = 30.0 }}

[[method]]
name = "sur"
formulation = "sur"
solver = "ipopt"

[[method]]
name = "duty_cycle"
formulation = "duty_cycle"
solver = "ipopt"
"""


def _write(tmp_path, text: str, name: str = "study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _active_constraints(m) -> list[str]:
    return sorted(c.name for c in m.component_data_objects(pyo.Constraint, active=True))


# -- the mixed-integer formulation ------------------------------------------------------------
def test_minlp_switch_makes_alpha_binary_and_keeps_everything_else(case1):
    emb = build_wmr_model(case1, N=4)
    mi = build_wmr_model(case1, N=4)
    s_before = structure_signature(mi)
    set_mode_domain(mi, "minlp")
    for t in discretization(mi).colloc:
        for k in mi.K:
            assert mi.alpha[k, t].is_binary()
            assert not emb.alpha[k, t].is_binary()
            assert (mi.alpha[k, t].lb, mi.alpha[k, t].ub) == (0, 1)
    assert _active_constraints(mi) == _active_constraints(emb)
    bodies = lambda m: {  # noqa: E731
        c.name: (str(c.body), c.lb, c.ub)
        for c in m.component_data_objects(pyo.Constraint, active=True)
    }
    assert bodies(mi) == bodies(emb)
    assert str(mi.obj.expr) == str(emb.obj.expr)
    assert mi.nvariables() == emb.nvariables()
    s_after = structure_signature(mi)
    assert s_after[:3] == s_before[:3]  # same constraints, objectives and fixed variables
    assert len(s_after[3]) == 4 * len(discretization(mi).colloc) and not s_before[3]
    set_mode_domain(mi, "embedded")
    assert structure_signature(mi) == s_before
    with pytest.raises(WmrOcpError, match="unknown mode domain 'integer'; allowed"):
        set_mode_domain(mi, "integer")


def test_nlp_solver_refuses_a_mixed_integer_model(case1):
    m = build_wmr_model(case1, N=2)
    set_mode_domain(m, "minlp")
    with pytest.raises(WmrOcpError, match="NLP solver and the model has 8 discrete"):
        solver_config("ipopt").backend().solve(m)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["bonmin", "bonmin_oa", "mindtpy", "scip"])
def test_minlp_solvers_return_a_switched_solution(case1, solver):
    """Real solvers at N = 2: one mode per interval, the state equations hold, and the
    result is no better than the embedded optimum (any switched point is a point of the
    embedded problem; the embedded solve uses the default multistart)."""
    emb = build_wmr_model(case1, N=2)
    J_E = solve(emb, solver_config("ipopt").backend(), strategy=DEFAULT_START)
    J_E = J_E.result.objective
    m = build_wmr_model(case1, N=2)
    set_mode_domain(m, "minlp")
    opts = {"limits/time": 10.0} if solver == "scip" else {"time_limit": 30.0}
    res = solver_config(solver, opts, local_files=False).backend().solve(m)
    assert math.isfinite(res.objective), (res.status, res.message)
    for t in discretization(m).colloc:
        a = [pyo.value(m.alpha[k, t]) for k in m.K]
        assert sorted(np.round(a, 6)) == [0, 0, 0, 1]
    assert metrics(m)["max_defect"] < 1e-6
    assert J_E <= res.objective * (1 + 1e-6)
    if solver == "scip":
        assert res.bound is not None and res.bound <= res.objective + 1e-6
        assert res.nodes is not None and res.nodes >= 1


def test_bonmin_log_gives_nodes_and_bound():
    done = "Cbc0001I Search completed - best objective 5787.825708339597, took 61 iterations and 3 nodes (0.04 seconds)"  # noqa: E501
    part = "Cbc0010I Partial search - best objective 12.5 (best possible 11.25), took 9 iterations and 40 nodes (120.00 seconds)"  # noqa: E501
    oa = "OA0008I OA  converged in 0.0096 seconds found solution of value 5787.8257 (lower bound 5787.8251 )."  # noqa: E501
    assert bonmin_log_numbers(done) == {"bound": 5787.825708339597, "nodes": 3}
    assert bonmin_log_numbers(f"{done}\n{part}") == {"bound": 11.25, "nodes": 40}
    assert bonmin_log_numbers(oa) == {"bound": 5787.8251}
    assert bonmin_log_numbers("nothing here") == {}


# -- sum-up rounding ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_sum_up_rounding_keeps_the_accumulated_deviation_within_one_interval(seed):
    rng = np.random.default_rng(seed)
    n = 80
    h = rng.uniform(0.02, 0.2, size=n) if seed % 2 else np.full(n, 0.1)
    alpha = rng.dirichlet(np.full(4, rng.uniform(0.2, 2.0)), size=n)
    omega = sum_up_rounding(alpha, h)
    assert np.all(omega.sum(axis=1) == 1) and set(np.unique(omega)) <= {0.0, 1.0}
    deviation = np.abs(np.cumsum((alpha - omega) * h[:, None], axis=0))
    assert deviation.max() <= h.max() + 1e-12


# -- study files ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "key", "fragment"),
    [
        (('solver = "bonmin"', 'solver = "gurobi"'), "method[1].solver", "unknown solver"),
        (("N = [2, 3]", "N = [2, 0]"), "N[1]", ">= 1"),
        (("N = [2, 3]", 'N = ["two"]'), "N[0]", "integer"),
        (("N = [2, 3]", "N = []"), "N", "non-empty"),
        (("case1.toml", "no_such_case.toml"), "scenario", "not found"),
        (('study = "small"', 'study = "small"\nworkers = 3'), "workers", "unknown key"),
        (("time_limit = 30.0", "time_limt = 30.0"), "method[1].options", "time_limt"),
        (('formulation = "sur"', 'formulation = "rounding"'), "method[2].formulation", "allowed"),
        (('solver = "bonmin"', 'solver = "ipopt"'), "method[1].solver", "NLP solver"),
        (('study = "small"', 'study = "small"\nstart = "multistart"'), "start", "1..256"),
        (('study = "small"', 'study = "small"\nstart = "best"'), "start", "unknown start"),
        (('study = "small"', 'study = "small"\nseed = -2'), "seed", ">= 0"),
    ],
)
def test_bad_study_files_fail_before_any_run(tmp_path, change, key, fragment):
    path = _write(tmp_path, SMALL.replace(*change))
    with pytest.raises(ConfigError) as err:
        load_study(path)
    msg = str(err.value)
    assert str(path) in msg and key in msg and fragment in msg
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out)]) == 2
    assert not out.exists()  # nothing ran, nothing was written


def test_shipped_studies_load():
    a = load_study(ROOT / "studies" / "minlp_vs_embedding.toml")
    assert a.N == (4, 8, 12, 16, 20, 40, 80)
    assert {m.formulation for m in a.methods} == {"embedded", "minlp", "duty_cycle", "sur"}
    assert {m.solver for m in a.methods if m.formulation == "minlp"} >= {
        "bonmin",
        "bonmin_oa",
        "scip",
        "mindtpy",
    }
    b = load_study(ROOT / "studies" / "solver_comparison.toml")
    assert len(b.runs()) == 6 * 5 * 2 * 2  # methods, schemes, state equations, starts
    hashes = [r.config_hash for r in a.runs() + b.runs()]
    assert len(set(hashes)) == len(hashes)
    c = load_study(ROOT / "studies" / "cia_switch_limits.toml")
    cia = [m for m in c.methods if m.formulation == "cia"]
    assert [m.max_switches for m in cia] == [2, 4, 8, 16, None]
    assert all(m.switch_times for m in cia) and len(c.runs()) == 2 * 7


def test_run_hashes_do_not_depend_on_where_the_scenario_lies(tmp_path):
    """The resume key is the configuration's content: the same case in another folder
    reuses the stored runs."""
    (tmp_path / "a").mkdir()
    for f in ("case1.toml", "hilare.toml"):
        shutil.copy(MODELS / f, tmp_path / "a" / f)
    moved = SMALL.replace(
        (MODELS / "case1.toml").as_posix(), (tmp_path / "a" / "case1.toml").as_posix()
    )
    here = load_study(_write(tmp_path, SMALL, "here.toml"))
    there = load_study(_write(tmp_path, moved, "there.toml"))
    assert [r.config_hash for r in here.runs()] == [r.config_hash for r in there.runs()]
    changed = load_study(
        _write(tmp_path, SMALL.replace('study = "small"', 'study = "small"\nseed = 1'), "seed.toml")
    )
    assert [r.config_hash for r in changed.runs()] != [r.config_hash for r in here.runs()]


# -- running, resuming, executors ----------------------------------------------------------------
def _stable(rows) -> pd.DataFrame:
    df = pd.DataFrame(rows).set_index("config_hash").sort_index()
    return df[["method", "N", "status", "objective", "iterations", "bang_bang_fraction"]]


@pytest.mark.slow
def test_study_resumes_without_recomputing_finished_runs(tmp_path):
    study = load_study(_write(tmp_path, SMALL))
    out = tmp_path / "out"
    seen = []

    def interrupt(row, done, todo):
        seen.append(row["config_hash"])
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, out, workers=2, executor="processes", on_result=interrupt)
    with sqlite3.connect(out / "results.sqlite") as db:
        stored = {h for (h,) in db.execute("SELECT config_hash FROM runs")}
    assert stored == set(seen) and len(stored) == 3
    assert len(pd.read_csv(out / "results.csv")) == 3  # written even when interrupted

    again = []
    outcome = run_study(
        study, out, workers=2, on_result=lambda r, d, n: again.append(r["config_hash"])
    )
    assert outcome.total == 8
    assert outcome.skipped == 3 and outcome.executed == 5
    assert not set(again) & stored  # nothing that finished ran again
    third = run_study(study, out, workers=1, executor="serial")
    assert third.executed == 0 and third.skipped == 8

    df = pd.read_csv(out / "results.csv")
    assert list(df.columns[: len(RESULT_COLUMNS)]) == list(RESULT_COLUMNS)
    assert set(df["formulation"]) == {"embedded", "minlp", "sur", "duty_cycle"}
    assert df["status"].ne("error").all(), df[["method", "message"]]
    emb = df[df["formulation"] == "embedded"].set_index("N")["objective"]
    sur = df[df["formulation"] == "sur"].set_index("N")
    # SUR re-solves from the rounded embedded point: a feasible point of the MINLP.
    assert np.allclose(sur["J_E"], emb.loc[sur.index])
    assert (sur["bang_bang_fraction"] == 1.0).all()
    # Every start of the embedded solve is recorded, and the chosen one is the best.
    for _, r in df[df["formulation"] != "minlp"].iterrows():
        assert r["start_strategy"] == DEFAULT_START and r["start_seed"] == 0
        starts = json.loads(r["starts"])
        assert len(starts) > 1 and sum(x["chosen"] for x in starts) == 1
        ok = [x["objective"] for x in starts if x["normalized"] == "optimal"]
        assert next(x for x in starts if x["chosen"])["objective"] == min(ok)

    report = write_report(study, third.rows, out)
    text = report.read_text()
    assert "Table II" in text and "J_E <= J_S" in text
    for fig in ("time_vs_N.png", "switched_gaps.png", "configurations.png"):
        assert (out / fig).stat().st_size > 0
    # pool rows equal serial rows: the runs are deterministic
    serial = run_study(study, tmp_path / "serial", workers=1, executor="serial")
    pd.testing.assert_frame_equal(_stable(serial.rows), _stable(third.rows), rtol=1e-8)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_rows_as_the_process_pool(tmp_path):
    pytest.importorskip("distributed")
    text = SMALL.replace("N = [2, 3]", "N = [2]")
    study = load_study(_write(tmp_path, text))
    pool = run_study(study, tmp_path / "pool", workers=2, executor="processes")
    dask = run_study(study, tmp_path / "dask", workers=2, executor="dask")
    assert dask.executed == pool.executed == 4
    pd.testing.assert_frame_equal(_stable(dask.rows), _stable(pool.rows), rtol=1e-8)
    workers = {r["worker"] for r in dask.rows}
    assert all(":" in w for w in workers)


def test_cli_study_writes_outputs(tmp_path, capsys):
    path = _write(tmp_path, SMALL.replace("N = [2, 3]", "N = [2]"))
    out = tmp_path / "cli"
    rc = main(["study", str(path), "--out", str(out), "--executor", "serial", "--quiet"])
    assert rc == 0
    said = capsys.readouterr().out
    assert "4 runs now" in said and "report.md" in said
    for name in ("results.csv", "results.sqlite", "report.md", "configurations.png"):
        assert (out / name).is_file()
    assert len(list((out / "logs").glob("*.log"))) == 4
    assert main(["study", str(path), "--out", str(out), "--address", "tcp://x:1"]) == 2
