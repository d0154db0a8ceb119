"""JSON files are strict JSON: NaN and infinities are written as null, never NaN/Infinity."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from wmr_ocp.hilare.cli import main
from wmr_ocp.hilare.plant import constant, simulate
from wmr_ocp.hilare.plant.result import SimulationResult
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.switched.backends.result import SolveResult

from .conftest import MODELS


def strict_loads(text: str):
    """``json.loads`` that refuses NaN, Infinity and -Infinity, as strict readers do."""

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_strict_loads_refuses_what_python_writes():
    with pytest.raises(ValueError, match="NaN"):
        strict_loads(json.dumps({"x": math.nan}))
    with pytest.raises(ValueError, match="Infinity"):
        strict_loads(json.dumps([math.inf]))


def test_dumps_json_writes_non_finite_numbers_as_null():
    data = {
        "nan": math.nan,
        "inf": math.inf,
        "ninf": -math.inf,
        "np": np.float64("nan"),
        "array": np.array([1.0, np.inf]),
        "nested": {"list": [1, (2.5, math.nan)], "ok": np.int64(3), "flag": np.bool_(True)},
        "path": Path("out/x"),
        "text": "NaN",
    }
    back = strict_loads(dumps_json(data))
    assert back == {
        "nan": None,
        "inf": None,
        "ninf": None,
        "np": None,
        "array": [1.0, None],
        "nested": {"list": [1, [2.5, None]], "ok": 3, "flag": True},
        "path": "out/x",
        "text": "NaN",
    }


def test_solve_result_json_is_strict():
    res = SolveResult("ipopt", "error", "error", objective=math.nan, bound=-math.inf)
    back = strict_loads(res.to_json())
    assert back["objective"] is None and back["bound"] is None


def test_plant_summary_json_is_strict(tmp_path, robot, case1):
    res = simulate(robot, case1.plant_friction, case1.z0, constant("pp", 0, 0, 0.2))
    res = replace(res, energy=replace(res.energy, kinetic_final=math.nan))
    res.save(tmp_path)
    summary = strict_loads((tmp_path / "summary.json").read_text())
    assert summary["t_end"] == pytest.approx(0.2)


def test_cli_simulate_summary_is_strict(tmp_path, monkeypatch):
    """The CLI adds its own fields to the plant's summary and writes it again: a NaN in
    it (here planted in the plant's summary) must still come out as null."""
    plain = SimulationResult.summary
    monkeypatch.setattr(SimulationResult, "summary", lambda self: plain(self) | {"probe": math.nan})
    out = tmp_path / "s"
    code = main(
        [
            "simulate",
            str(MODELS / "case1.toml"),
            "--duration",
            "0.2",
            "--no-plot",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    summary = strict_loads((out / "summary.json").read_text())
    assert summary["probe"] is None and summary["duration"] == 0.2
