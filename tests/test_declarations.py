"""Bad declarations of a switched problem: one clear error naming the field."""

from __future__ import annotations

import dataclasses

import pyomo.environ as pyo
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.discretize import discretization
from wmr_ocp.switched.solve import solve_esocp
from wmr_ocp.switched.solvers import solver_config


def _ok(**changes) -> SwitchedOCP:
    base = dict(
        states=("x", "v"),
        modes=(Mode("up", {"u": (0.0, 1.0)}), Mode("down")),
        vector_field=lambda m, k, t, z, u: [z["v"], u["u"] if k == "up" else -1.0],
        running_cost=lambda m, k, t, z, u: u["u"] ** 2 if k == "up" else 0.0,
        z0=(0.0, 0.0),
        T=1.0,
        target=(1.0, None),
    )
    return SwitchedOCP(**(base | changes))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"states": ("x", "x")}, r"SwitchedOCP.states: names must be unique; repeated: x"),
        ({"states": ()}, r"SwitchedOCP.states: must be a non-empty list"),
        (
            {"modes": (Mode("up"), Mode("up"))},
            r"SwitchedOCP.modes: mode names must be unique; repeated: up",
        ),
        ({"modes": ()}, r"SwitchedOCP.modes: a switched problem needs at least one Mode"),
        (
            {"modes": (Mode("up", {"u": (1.0, 0.0)}), Mode("down"))},
            r"SwitchedOCP.modes\['up'\].controls\['u'\]: lower bound 1.0 is above upper bound",
        ),
        (
            {"modes": (Mode("up", {"u": (0.0, float("nan"))}), Mode("down"))},
            r"controls\['u'\]: bounds must be finite numbers or None",
        ),
        ({"z0": (0.0,)}, r"SwitchedOCP.z0: needs 2 finite numbers"),
        ({"z0": (0.0, float("inf"))}, r"SwitchedOCP.z0: needs 2 finite numbers"),
        ({"target": (1.0,)}, r"SwitchedOCP.target: has 1 entries for 2 states"),
        ({"T": 0.0}, r"SwitchedOCP.T: the horizon must be a finite number > 0"),
        ({"terminal": "exact"}, r"SwitchedOCP.terminal: must be 'soft' or 'hard'"),
        ({"terminal_weight": -1.0}, r"SwitchedOCP.terminal_weight: must be a finite number >= 0"),
        ({"vector_field": None}, r"SwitchedOCP.vector_field: must be a function"),
        ({"state_bounds": {"y": (0, 1)}}, r"SwitchedOCP.state_bounds: unknown state 'y'"),
        ({"state_bounds": {"x": (2, 1)}}, r"SwitchedOCP.state_bounds\['x'\]: lower bound 2"),
    ],
)
def test_bad_field_is_named(changes, message):
    with pytest.raises(WmrOcpError, match=message):
        _ok(**changes)


@pytest.mark.parametrize(
    ("field", "message"),
    [
        (lambda m, k, t, z, u: [z["v"]], r"mode 'up' at t = 0 returned 1 entries for 2 states"),
        (
            lambda m, k, t, z, u: [z["v"], 0.0, 1.0],
            r"mode 'up' at t = 0 returned 3 entries for 2 states",
        ),
        (
            lambda m, k, t, z, u: {"x": z["v"], "v": 0.0},
            r"mode 'up' at t = 0 returned .* \(a dict\); it must return a list of 2 entries",
        ),
    ],
)
def test_bad_vector_field_is_named_at_build(field, message):
    with pytest.raises(WmrOcpError, match=r"SwitchedOCP.vector_field: " + message):
        build_model(_ok(vector_field=field))


def test_solving_before_discretizing_is_a_clear_error():
    m = build_model(_ok())
    with pytest.raises(WmrOcpError, match="not discretized yet: call discretize"):
        solve_esocp(m, solver_config("ipopt").backend())
    with pytest.raises(WmrOcpError, match="not discretized yet"):
        discretization(m)


def test_discretizing_twice_is_a_clear_error():
    m = build_model(_ok())
    discretize(m, 4)
    with pytest.raises(WmrOcpError, match=r"discretized already \(N = 4, midpoint\)"):
        discretize(m, 8)
    with pytest.raises(WmrOcpError, match="takes a model from build_model"):
        discretize(pyo.ConcreteModel(), 4)


def test_bounds_set_by_hand_before_discretizing_are_kept_on_new_points():
    """A bound set on every point of m.z before discretizing holds on the points the
    discretization adds; one set at a single point stays a point condition."""
    m = build_model(_ok())
    for t in m.t:
        m.z["v", t].setub(0.8)
    m.z["x", m.t.last()].setlb(0.5)
    discretize(m, 10)
    assert all(m.z["v", t].ub == 0.8 for t in m.t)
    assert m.z["x", m.t.last()].lb == 0.5
    assert all(m.z["x", t].lb is None for t in list(m.t)[:-1])
    # The declaration's own state_bounds hold everywhere from the start.
    m2 = build_model(_ok(state_bounds={"v": (None, 0.8)}))
    discretize(m2, 10)
    assert all(m2.z["v", t].ub == 0.8 for t in m2.t)
    initialize_linear(m2)
    res, _ = solve_esocp(m2, solver_config("ipopt").backend())
    assert res.success and max(pyo.value(m2.z["v", t]) for t in m2.t) <= 0.8 + 1e-8


def test_general_terminal_cost():
    """A Mayer term: maximize x(T) (minimize -x(T)) with a small control cost."""
    ocp = dataclasses.replace(_ok(target=(None, None)), terminal_cost=lambda m, z: -z["x"])
    m = build_model(ocp)
    discretize(m, 20)
    initialize_linear(m)
    res, _ = solve_esocp(m, solver_config("ipopt").backend())
    assert res.success and pyo.value(m.z["x", m.t.last()]) > 0.1
    assert res.objective == pytest.approx(pyo.value(m.obj))
