"""The gallery of switched optimal control problems from the literature (``examples/``).

Each problem is solved embedded at its published grid and its value checked against the
published relaxed value; the mode weights are then rounded (sum-up rounding), fixed, and
the problem solved again: that switched value must be feasible and no better than the
relaxed one, which is a lower bound for every switched schedule on the same grid.
"""

from __future__ import annotations

import importlib.util
import math

import pytest

from wmr_ocp.switched.files.problemfile import load_problem

from .conftest import ROOT

EXAMPLES = ROOT / "examples"


def _load(path):
    spec = importlib.util.spec_from_file_location(f"gallery_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gallery = _load(EXAMPLES / "gallery.py")
PATHS = gallery.example_paths()


def test_gallery_has_at_least_three_problems():
    assert len(PATHS) >= 3


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_meta_is_complete(path):
    module = _load(path)
    assert {"name", "N", "scheme", "published", "rtol", "source"} <= set(module.META)
    pf = load_problem(path)
    assert pf.published["relaxed"] is not None  # the gallery checks relaxed values
    assert module.__doc__ and "References" in module.__doc__


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_relaxed_value_matches_the_published_one_and_rounding_is_feasible(path):
    pf = load_problem(path)
    r = gallery.run(pf)
    assert r["relaxed_ok"], r["relaxed_status"]
    assert r["relaxed"] == pytest.approx(pf.published["relaxed"], rel=pf.rtol)
    # The sum-up-rounded schedule: one mode per interval, the states solved for.
    assert r["switched_ok"], r["switched_status"]
    assert math.isfinite(r["switched"]) and r["switched_defect"] < 1e-6
    assert r["switched"] >= r["relaxed"] - 1e-6 * abs(r["relaxed"])
    if pf.switch_times is None:
        assert r["switches"] >= 1
    else:  # a problem whose state switches regimes on its own, at published times
        assert r["regime_switches"] == len(pf.switch_times) >= 1
        assert r["switch_time_error"] <= 2 * pf_step(pf)


def pf_step(pf) -> float:
    """One interval of a problem file's grid."""
    return pf.declaration().T / pf.N


def test_the_gallerys_regimes_line_says_n_a_without_a_switch_time_error():
    """switch_time_error is None when the switch counts differ from the published ones."""
    line = gallery.regimes_line({"regime_switches": 3, "switch_time_error": None})
    assert line.endswith("3 switches, switch-time error n/a")
    assert gallery.regimes_line({"regime_switches": 1, "switch_time_error": 2.5e-3}).endswith(
        "error 0.0025"
    )
