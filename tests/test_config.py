"""Loading of model and scenario files, and the errors bad input must give."""

from __future__ import annotations

import shutil

import pytest

from wmr_ocp import ConfigError, load_robot, load_scenario

from .conftest import MODELS


def test_shipped_files_load():
    robot = load_robot(MODELS / "hilare.toml")
    assert (robot.m_b, robot.m_w, robot.L, robot.r, robot.g, robot.K_b, robot.u_max) == (
        1.0,
        0.5,
        1.0,
        4.0,
        9.8,
        10.0,
        30.0,
    )
    assert robot.I_w == pytest.approx(robot.m_w * robot.r**2 / 2)
    assert robot.I_v == pytest.approx(robot.m_w * robot.r**2 / 4 + robot.m_w * robot.L**2)
    assert robot.I_b == pytest.approx(robot.m_b * 8 * robot.L**2 / 12)
    assert robot.M == 2.0 and robot.N_load == pytest.approx(9.8)
    for case in ("case1", "case2", "case3"):
        sc = load_scenario(MODELS / f"{case}.toml")
        assert sc.z0 == (0, 4, 1, 1, 2, 0, 0.5, 1) and sc.T == 8 and sc.N == 80
        assert sc.cost.c0 == sc.cost.c3 == 1e3 and sc.c4 == (1, 10, 100, 1000, 1e4)
    c2 = load_scenario(MODELS / "case2.toml")
    (ice,) = c2.plant_friction.patches
    assert (ice.r1, ice.r2, ice.mu_s, ice.mu_d) == (2.0, 2.5, 0.002, 0.0001)
    assert not c2.controller.friction.patches and not c2.controller.detections
    c3 = load_scenario(MODELS / "case3.toml")
    (det,) = c3.controller.detections
    assert (det.patch, det.radius, det.mu_s, det.mu_d) == ("ice", 2.8, 0.02, 0.01)


@pytest.fixture
def copy(tmp_path):
    """Copy the model folder; return a function that edits a file and loads it."""
    for f in MODELS.glob("*.toml"):
        shutil.copy(f, tmp_path / f.name)

    def edit(name: str, old: str, new: str, loader=load_scenario):
        path = tmp_path / name
        text = path.read_text()
        assert old in text, old
        path.write_text(text.replace(old, new, 1))
        return loader(tmp_path / ("case1.toml" if loader is load_scenario else name))

    return edit


BAD = [
    # file, old text, new text, key in the message, words in the message
    ("hilare.toml", "m_b = 1.0", "m_b = -1.0", "robot.m_b", "must be > 0"),
    ("hilare.toml", "I_w = 4.0", "I_w = -4.0", "inertia.I_w", "must be > 0"),
    ("hilare.toml", "I_b = 0.6666666666666666", "I_b = 0", "inertia.I_b", "must be > 0"),
    ("hilare.toml", "mu_d = 0.6", "mu_d = 0.7", "surface.mu_d", "must be < mu_s"),
    ("hilare.toml", "mu_d = 0.6", "mu_d = 0.9", "surface.mu_d", "must be < mu_s"),
    ("hilare.toml", "m_w = 0.5", 'm_w = "heavy"', "robot.m_w", "must be a number"),
    ("hilare.toml", "g = 9.8", "gg = 9.8", "robot.g", "missing"),
    ("hilare.toml", "K_b = 10.0", "K_b = 10.0\nKb = 3", "robot.Kb", "unknown key"),
    ("case1.toml", "T = 8.0", "T = 0.0", "horizon.T", "must be > 0"),
    ("case1.toml", "T = 8.0", "T = -1.0", "horizon.T", "must be > 0"),
    ("case1.toml", "N = 80", "N = 0", "horizon.N", "must be >= 1"),
    ("case1.toml", "N = 80", "N = 8.5", "horizon.N", "must be an integer"),
    (
        "case1.toml",
        "z0 = [0.0, 4.0, 1.0, 1.0, 2.0, 0.0, 0.5, 1.0]",
        "z0 = [0.0, 4.0]",
        "initial.z0",
        "must have 8 entries",
    ),
    ("case1.toml", "free = []", 'free = ["zz"]', "target.free", "allowed"),
    ("case1.toml", "c0 = 1e3", "c0 = -1e3", "cost.c0", "must be >= 0"),
    (
        "case1.toml",
        "c4 = [1.0, 10.0, 100.0, 1000.0, 10000.0]",
        "c4 = [10.0, 1.0]",
        "formulation.c4",
        "strictly increasing",
    ),
    ("case1.toml", 'scheme = "midpoint"', 'scheme = "rk99"', "formulation.scheme", "allowed"),
    (
        "case1.toml",
        'state_equations = "hard"',
        'state_equations = "soft"',
        "formulation.state_equations",
        "allowed",
    ),
    (
        "case1.toml",
        "friction_eps = 0.05",
        "friction_eps = 0.05\nfriction_epsilon = 1",
        "controller.friction_epsilon",
        "unknown key",
    ),
    ("case1.toml", 'robot = "hilare.toml"', 'robot = "nope.toml"', "robot", "not found"),
    ("case1.toml", "[horizon]", "[horizont]", "horizon", "missing"),
    (
        "case1.toml",
        'evaluate_at = "com"',
        'evaluate_at = "tyres"',
        "plant.friction.evaluate_at",
        "allowed",
    ),
]


@pytest.mark.parametrize(("file", "old", "new", "key", "words"), BAD)
def test_bad_input_names_file_key_and_rule(copy, file, old, new, key, words):
    with pytest.raises(ConfigError) as info:
        copy(file, old, new)
    err = info.value
    assert err.key == key
    assert err.file.endswith(file)
    assert words in str(err) and file in str(err) and key in str(err)


ANNULUS = """
[[plant.friction.patches]]
name = "ice"
r1 = {r1}
r2 = {r2}
mu_s = {mu_s}
mu_d = {mu_d}
"""


@pytest.mark.parametrize(
    ("values", "key", "words"),
    [
        ({"r1": 2.5, "r2": 2.0, "mu_s": 0.1, "mu_d": 0.01}, "r1", "must be < r2"),
        ({"r1": 2.0, "r2": 2.0, "mu_s": 0.1, "mu_d": 0.01}, "r1", "must be < r2"),
        ({"r1": -1.0, "r2": 2.0, "mu_s": 0.1, "mu_d": 0.01}, "r1", "must be >= 0"),
        ({"r1": 1.0, "r2": 2.0, "mu_s": 0.01, "mu_d": 0.01}, "mu_d", "must be < mu_s"),
    ],
)
def test_bad_patch(copy, values, key, words):
    with pytest.raises(ConfigError) as info:
        copy("case1.toml", "[controller]", ANNULUS.format(**values) + "\n[controller]")
    assert info.value.key == f"plant.friction.patches[0].{key}"
    assert words in str(info.value)


def test_detection_must_name_a_plant_patch(copy):
    det = '\n[[controller.detections]]\npatch = "snow"\nradius = 2.8\nmu_s = 0.1\nmu_d = 0.01\n'
    with pytest.raises(ConfigError, match="names no plant patch"):
        copy("case1.toml", "patch_edge = 0.05", "patch_edge = 0.05" + det)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("x = [1, 2\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)


def test_config_is_immutable(case1):
    with pytest.raises(AttributeError):
        case1.T = 3.0
    assert case1.with_(T=3.0).T == 3.0 and case1.T == 8.0
