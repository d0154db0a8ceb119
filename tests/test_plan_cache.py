"""The plan cache of a closed loop's first plan (``wmr-ocp run``, ``--fresh-plan``)."""

from __future__ import annotations

import json

import pytest

from tests.conftest import MODELS
from wmr_ocp.cli import main
from wmr_ocp.switched.loop.plancache import plan_folder

RUN = ("--N", "10", "--steps", "2", "--start", "auto", "--no-plot", "--quiet")


@pytest.fixture
def plans(tmp_path, monkeypatch):
    """An empty cache folder of its own (translations and plans)."""
    monkeypatch.setenv("WMR_OCP_CACHE", str(tmp_path / "cache"))
    return tmp_path


def _run(scenario, out) -> dict:
    assert main(["run", str(scenario), *RUN, "--out", str(out)]) == 0
    return json.loads((out / "summary.json").read_text())


def test_plan_cache_hits_on_the_second_run_and_fresh_plan_recomputes(plans, capsys):
    first = _run(MODELS / "case1.toml", plans / "a")
    assert first["plan_cached"] is False and len(list(plan_folder().glob("*.plan"))) == 1
    again = _run(MODELS / "case1.toml", plans / "b")
    assert again["plan_cached"] is True
    assert again["initial_plan_s"] < first["initial_plan_s"]
    # The stored plan is the solved one: the same starts, the same steps after it.
    assert again["starts"] == first["starts"] and again["failed_steps"] == 0
    assert first["steps"] == again["steps"] == 2
    assert "where the time went" not in capsys.readouterr().out  # --quiet
    out = plans / "c"
    assert main(["run", str(MODELS / "case1.toml"), *RUN, "--fresh-plan", "--out", str(out)]) == 0
    fresh = json.loads((out / "summary.json").read_text())
    assert fresh["plan_cached"] is False
    assert [s["kind"] for s in fresh["starts"]] == [s["kind"] for s in first["starts"]]


def test_plan_cache_misses_on_changed_data(plans):
    _run(MODELS / "case1.toml", plans / "a")
    moved = plans / "moved.toml"  # the same robot, another initial state
    text = (MODELS / "case1.toml").read_text()
    moved.write_text(
        text.replace(
            'robot = "hilare.toml"', f'robot = "{(MODELS / "hilare.toml").as_posix()}"'
        ).replace("z0 = [0.0, 4.0,", "z0 = [0.0, 3.5,")
    )
    assert _run(moved, plans / "b")["plan_cached"] is False
    assert len(list(plan_folder().glob("*.plan"))) == 2
    assert _run(moved, plans / "c")["plan_cached"] is True
