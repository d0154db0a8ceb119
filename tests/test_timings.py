"""Where a command's time went: the table of ``solve`` and ``run``, and ``--quiet``."""

from __future__ import annotations

import time

from tests.conftest import MODELS
from wmr_ocp.cli import main
from wmr_ocp.timings import Timings, process_age


def test_timings_report_its_parts_and_the_rest():
    t = Timings(process=True)
    with t.part("build"):
        time.sleep(0.01)
    t.add("solve", 0.5)
    t.add("start 0 (linear)", 0.4, depth=1)
    text = t.report()
    lines = text.splitlines()
    assert lines[0].startswith("where the time went (") and "interpreter start" in lines[1]
    assert any(line.startswith("  build ") for line in lines)
    assert any(line.startswith("    start 0 (linear)") for line in lines)
    assert "other (not measured in parts)" in lines[-1]
    assert Timings().before is None and (process_age() or 0.0) >= 0.0


def test_solve_prints_where_the_time_went_unless_quiet(tmp_path, capsys):
    args = ["solve", str(MODELS / "case1.toml"), "--N", "4", "--start", "linear", "--no-plot"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1].startswith("Solve_Succeeded")  # the last line stays the result
    text = "\n".join(lines)
    assert "where the time went" in text and "build (N = 4)" in text
    assert "translation and compile" in text and "start 0 (linear)" in text
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "where the time went" not in out and "start 0" not in out


def test_run_prints_where_the_time_went(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("WMR_OCP_CACHE", str(tmp_path / "cache"))
    args = ["run", str(MODELS / "case1.toml"), "--N", "10", "--steps", "2", "--no-plot"]
    assert main([*args, "--start", "linear", "--out", str(tmp_path / "a")]) == 0
    text = capsys.readouterr().out
    assert "where the time went" in text and "first plan, start linear" in text
    assert "files (trajectory.csv" in text and "steps after the first" in text
    assert "interpreter start" not in text  # main() in this process: its start is not ours
