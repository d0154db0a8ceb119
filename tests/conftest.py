"""Shared fixtures of the test suite."""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_ocp import load_scenario
from wmr_ocp.hilare.config import RobotParams
from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def one_third_ocp(target: tuple | None = (None,)) -> SwitchedOCP:
    """The declaration of :func:`one_third` (``target``: its terminal target)."""
    return SwitchedOCP(
        states=("z",),
        modes=(Mode("a", {"u": (-1.0, 1.0)}), Mode("b")),
        vector_field=lambda m, k, t, z, u: [u["u"]] if k == "a" else [-z["z"]],
        running_cost=lambda m, k, t, z, u: 0.0,
        path_cost=lambda m, t, z: z["z"] ** 2,
        z0=(1.0,),
        T=1.0,
        target=target,
    )


def one_third(N: int = 20, scheme: str = "midpoint"):
    """A second switched system with a known optimum, discretized and started from the
    straight line: dz/dt = u (mode a, |u| <= 1) or -z (mode b), minimise the integral of
    z^2 from z0 = 1. Driving down at full speed beats the decay: mode a with u = -1, cost
    1/3 (1/3 - h^2/12 with the midpoint quadrature)."""
    m = build_model(one_third_ocp())
    discretize(m, N, scheme)
    initialize_linear(m, z_end={"z": 1.0})
    return m


# The columns of trajectory.csv that scripts outside the project read (issue 2).
PUBLIC_TRAJECTORY_COLUMNS = [
    "t",
    "x",
    "y",
    "theta",
    "vx",
    "vy",
    "omega",
    "w1",
    "w2",
    "u1",
    "u2",
    "mode",
    "regime1",
    "regime2",
]


@pytest.fixture(scope="session")
def robot() -> RobotParams:
    return load_scenario(MODELS / "case1.toml").robot


@pytest.fixture(scope="session")
def case1():
    return load_scenario(MODELS / "case1.toml")


@pytest.fixture(autouse=True, scope="session")
def _translation_cache(tmp_path_factory):
    """The tests' own translation cache (worker processes inherit the variable)."""
    import os

    os.environ["WMR_OCP_CACHE"] = str(tmp_path_factory.mktemp("translation-cache"))
    yield
