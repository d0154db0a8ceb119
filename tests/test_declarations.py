"""Bad declarations of a switched problem: one clear error naming the field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pyomo.environ as pyo
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.backends import solver_config
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.solving.continuation import solve_formulation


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
        solve_formulation(m, solver_config("ipopt").backend())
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
    res, _ = solve_formulation(m2, solver_config("ipopt").backend())
    assert res.success and max(pyo.value(m2.z["v", t]) for t in m2.t) <= 0.8 + 1e-8


def test_general_terminal_cost():
    """A Mayer term: maximize x(T) (minimize -x(T)) with a small control cost."""
    ocp = dataclasses.replace(_ok(target=(None, None)), terminal_cost=lambda m, z: -z["x"])
    m = build_model(ocp)
    discretize(m, 20)
    initialize_linear(m)
    res, _ = solve_formulation(m, solver_config("ipopt").backend())
    assert res.success and pyo.value(m.z["x", m.t.last()]) > 0.1
    assert res.objective == pytest.approx(pyo.value(m.obj))


# -- issue 18: names that collide with output columns, and the user's code ---------------------
@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"states": ("t", "v")}, r"SwitchedOCP.states: the state 't' collides with the column 't'"),
        ({"states": ("x", "mode")}, r"the state 'mode' collides with the column 'mode' of traj"),
        ({"states": ("x", "active_mode")}, r"the state 'active_mode' collides"),
        ({"states": ("x", "solve_status")}, r"the state 'solve_status' collides"),
        ({"states": ("x", "solve_fallback")}, r"the state 'solve_fallback' collides"),
        ({"states": ("alpha_up", "v")}, r"the state 'alpha_up' collides .*the weight of mode 'up'"),
        ({"states": ("u_up", "v")}, r"the state 'u_up' collides .*control 'u' of mode 'up'"),
        (
            {"modes": (Mode("up", {"alpha": (0.0, 1.0)}), Mode("down"))},
            r"SwitchedOCP.modes\['up'\].controls\['alpha'\]: its column 'alpha_up' .*weight",
        ),
        (
            {"modes": (Mode("a_b", {"u": (0.0, 1.0)}), Mode("b", {"u_a": (0.0, 1.0)}))},
            r"modes\['b'\].controls\['u_a'\]: its column 'u_a_b' .*control 'u' of mode 'a_b'",
        ),
        (
            {"modes": (Mode("time_s", {"solve": (0.0, 1.0)}), Mode("down"))},
            r"controls\['solve'\]: its column 'solve_time_s' of steps.csv collides with",
        ),
        ({"states": ("x", "")}, r"SwitchedOCP.states: a state name must be a non-empty string"),
        ({"states": ("x", "a,b")}, r"'a,b' cannot name a column .* no commas or line breaks"),
        ({"states": ("x", "a\nb")}, r"cannot name a column"),
        ({"states": ("x", 3)}, r"a state name must be a non-empty string, got 3"),
        ({"states": "xv"}, r"SwitchedOCP.states: must be a list or tuple, got 'xv'"),
        (
            {"modes": (Mode("a,b"), Mode("down"))},
            r"SwitchedOCP.modes: a mode name 'a,b' cannot name a column",
        ),
        ({"modes": (Mode("up\r"), Mode("down"))}, r"a mode name 'up\\r' cannot name a column"),
        (
            {"modes": (Mode("up", {"": (0.0, 1.0)}), Mode("down"))},
            r"controls\[''\]: a control name must be a non-empty string",
        ),
        (
            {"modes": (Mode("up", {"u,v": (0.0, 1.0)}), Mode("down"))},
            r"controls\['u,v'\]: a control name 'u,v' cannot name a column",
        ),
        (
            {"modes": (Mode("up", [("u", (0.0, 1.0))]), Mode("down"))},
            r"SwitchedOCP.modes\['up'\].controls: must be a dict",
        ),
        ({"modes": Mode("up")}, r"SwitchedOCP.modes: a switched problem needs at least one Mode"),
        ({"z0": 0.0}, r"SwitchedOCP.z0: must be a list or tuple, got 0.0"),
        ({"target": 1.0}, r"SwitchedOCP.target: must be a list or tuple"),
        ({"state_bounds": [("x", (0, 1))]}, r"SwitchedOCP.state_bounds: must be a dict"),
        (
            {"state_bounds": {"x": (1.0, 2.0)}},
            r"SwitchedOCP.z0: the initial value 0.0 of 'x' is outside state_bounds\['x'\]",
        ),
        (
            {"state_bounds": {"x": (None, 0.5)}, "terminal": "hard"},
            r"SwitchedOCP.target: the hard target 1.0 of 'x' is outside state_bounds\['x'\]",
        ),
    ],
)
def test_names_and_shapes_that_would_write_wrong_tables_are_refused(changes, message):
    with pytest.raises(WmrOcpError, match=message):
        _ok(**changes)


def test_a_soft_target_outside_the_bounds_is_allowed():
    """A soft target is only a penalty: outside the bounds it is a choice, not an error."""
    assert _ok(state_bounds={"x": (None, 0.5)}).terminal == "soft"


def test_output_columns_are_the_ones_the_check_knows(tmp_path):
    """The check's tables are those a solve and a closed loop write (solution.csv,
    trajectory.csv, steps.csv, schedule.csv), column for column."""
    from wmr_ocp.switched.files.schedule_file import merged, write_schedule
    from wmr_ocp.switched.loop.closed_loop import run_closed_loop
    from wmr_ocp.switched.loop.plants import VectorFieldPlant
    from wmr_ocp.switched.model.columns import TABLES, control_column, weight_column
    from wmr_ocp.switched.results.solution import Solution

    ocp = _ok()
    m = build_model(ocp)
    discretize(m, 2)
    initialize_linear(m)
    backend = solver_config("ipopt", warm_start=True).backend()
    run = run_closed_loop(
        m, backend, VectorFieldPlant(ocp), steps=1, start="linear", out_dir=tmp_path
    )
    write_schedule(tmp_path / "schedule.csv", merged(run.pieces), list(m.KU))
    made = {
        "schedule.csv": list(pd.read_csv(tmp_path / "schedule.csv").columns),
        "solution.csv": list(Solution.from_model(m).to_dataframe().columns),
        "trajectory.csv": list(pd.read_csv(tmp_path / "trajectory.csv").columns),
        "steps.csv": list(pd.read_csv(tmp_path / "steps.csv").columns),
    }
    names = {
        "states": list(ocp.states),
        "weights": [weight_column(k.name) for k in ocp.modes],
        "controls": [control_column(k.name, c) for k in ocp.modes for c in k.controls],
    }
    for table, columns in TABLES.items():
        assert made[table] == [n for c in columns for n in names.get(c, [c])], table


def _field(f, **changes) -> SwitchedOCP:
    return _ok(vector_field=f, **changes)


def test_a_raising_vector_field_is_the_users_error_with_its_cause():
    """The Python API: a WmrOcpError subclass with the line, the original as __cause__."""
    from wmr_ocp.errors import UserCodeError

    def f(m, k, t, z, u):
        raise ValueError("boom")  # this line

    with pytest.raises(UserCodeError) as info:
        build_model(_field(f))
    line = f.__code__.co_firstlineno + 1
    assert str(info.value) == (
        f"SwitchedOCP.vector_field: mode 'up' at t = 0 raised ValueError: boom "
        f"(at {__file__}:{line})"
    )
    assert isinstance(info.value.__cause__, ValueError)


@pytest.mark.parametrize("when", ["build", "discretize"])
def test_pyomo_says_nothing_of_a_rule_that_raised(when, capfd):
    """Pyomo logs "Rule failed ..." (and an empty ERROR line from a DAE transformation)
    before it passes a rule's error on: the user's one error is the only thing said."""
    from wmr_ocp.errors import UserCodeError
    from wmr_ocp.switched.model.usercode import quiet_pyomo

    def f(m, k, t, z, u):
        if when == "build" or 0 < t < 1:
            raise RuntimeError("inner")
        return [z["v"], 0.0]

    with pytest.raises(UserCodeError, match=r"raised RuntimeError: inner"):
        with quiet_pyomo():
            discretize(build_model(_field(f)), 4)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_states_and_controls_start_inside_their_bounds(capfd):
    """A lower bound above 0 used to print Pyomo's W1002 warning for every point (and in
    every worker): the states start at z0, the controls at 0, clipped into their bounds."""
    import logging

    records = []
    handler = logging.Handler()
    handler.emit = records.append
    logger = logging.getLogger("pyomo")
    logger.addHandler(handler)
    try:
        ocp = _ok(
            modes=(Mode("up", {"u": (1.0, 2.0)}), Mode("down", {"w": (None, -0.5)})),
            vector_field=lambda m, k, t, z, u: [z["v"], u["u"] if k == "up" else u["w"]],
            running_cost=lambda m, k, t, z, u: 0.0,
            z0=(1.5, 0.0),
            state_bounds={"x": (1.0, 3.0)},
            target=(2.0, None),
        )
        m = build_model(ocp)
        discretize(m, 5)
        initialize_linear(m)
        res, _ = solve_formulation(m, solver_config("ipopt").backend())
    finally:
        logger.removeHandler(handler)
    assert res.success
    assert not [r for r in records if "W1002" in r.getMessage()], records
    assert "W1002" not in "".join(capfd.readouterr())
    m2 = build_model(ocp)
    assert all(m2.z["x", t].value == 1.5 for t in m2.t)
    assert {v.value for k, c, t in m2.u for v in [m2.u[k, c, t]]} == {1.0, -0.5}


@pytest.mark.parametrize(
    ("declare", "message"),
    [
        (lambda m: setattr(m, "f", pyo.Param(initialize=1.0)), r"adds m.f, a name the builder"),
        (lambda m: setattr(m, "obj", pyo.Param(initialize=1.0)), r"adds m.obj"),
        (lambda m: setattr(m, "z", pyo.Param(initialize=1.0)), r"replaces m.z, one of the build"),
        (lambda m: m.undefined_thing, r"SwitchedOCP.declare raised AttributeError"),
    ],
)
def test_declare_may_not_replace_or_take_the_builders_names(declare, message, capfd):
    with pytest.raises(WmrOcpError, match=message):
        build_model(_ok(declare=declare))
    assert "Implicitly replacing" not in "".join(capfd.readouterr())


def test_declare_adds_what_the_vector_field_reads():
    """A Param that declare adds is the field's to use (the documented way)."""

    def declare(m):
        m.gain = pyo.Param(initialize=2.0, mutable=True)

    ocp = _ok(
        declare=declare,
        vector_field=lambda m, k, t, z, u: [z["v"], m.gain * u["u"] if k == "up" else -1.0],
    )
    from pyomo.core.expr.visitor import identify_mutable_parameters

    m = build_model(ocp)
    params = identify_mutable_parameters(m.f["up", "v", m.t.last()].expr)
    assert [q.name for q in params] == ["gain"]


@pytest.mark.parametrize(
    ("f", "message"),
    [
        (lambda m, k, t, z, u: np.array([z["v"], 0.0]), None),  # a 1-D array is a list
        (lambda m, k, t, z, u: (z["v"], np.float64(0.5)), None),  # numpy numbers too
        (lambda m, k, t, z, u: [z["v"], np.int64(2)], None),
        (lambda m, k, t, z, u: [z["v"], 1j], r"returned 1j \(a complex\) as dv/dt"),
        (lambda m, k, t, z, u: [z["v"], float("inf")], r"inf, not a finite number as dv/dt"),
        (lambda m, k, t, z, u: np.zeros((2, 1)), r"returned .* \(a ndarray\)"),
    ],
)
def test_what_a_vector_field_may_return(f, message):
    if message is None:
        build_model(_field(f))
    else:
        with pytest.raises(WmrOcpError, match=r"SwitchedOCP.vector_field: mode 'up' .*" + message):
            build_model(_field(f))
