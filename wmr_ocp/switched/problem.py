"""A generic switched optimal control problem, embedded and declared on Pyomo DAE.

The builder knows nothing of the WMR: a :class:`SwitchedOCP` lists states, modes with
their continuous controls, each mode's vector field and running cost, the initial state
and a terminal target. :func:`build_model` turns it into an ordinary continuous-time Pyomo
model of the embedded problem (paper III-C):

* ``m.t``: a ``ContinuousSet`` on ``[0, T]``;
* ``m.z[s, t]`` with ``m.dz = DerivativeVar(m.z, wrt=m.t)``, and ``m.zc[s, t]``, the state
  at which vector fields and costs are evaluated (``m.z`` except under the midpoint rule);
* ``m.alpha[k, t]`` in [0, 1] with ``m.mode_sum[t]: sum_k alpha = 1``;
* ``m.u[k, c, t]``: the controls of each mode, with their bounds;
* ``m.ode[s, t]``: ``dz = sum_k alpha_k f_k(z, u_k)`` (the embedded dynamics (12));
* ``m.init[s]``: ``z(0) = z0`` with ``m.z0`` a mutable Param;
* ``m.running[t]`` (the embedded integrand of (14)) and ``m.terminal_cost`` as named
  Expressions; ``m.defect[s, t]`` the state-equation residual used by the penalty (26);
* mutable Params ``m.z_target``, ``m.w_terminal`` and ``m.c4``.

The user may add constraints, change Params or fix variables before
:func:`wmr_ocp.switched.discretize.discretize` turns it into an NLP.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import pyomo.dae as dae
import pyomo.environ as pyo

from wmr_ocp.errors import UserCodeError, WmrOcpError
from wmr_ocp.switched.columns import column_collision, column_name_problem
from wmr_ocp.switched.usercode import (
    call_declare,
    cost_value,
    keys_hint,
    quiet_pyomo,
    time_text,
    vector_field_values,
)

VectorField = Callable[[pyo.ConcreteModel, str, object, dict, dict], Sequence]
"""``f(m, mode, t, z, u) -> [dz_s/dt for s in states]``; ``z`` and ``u`` map names to
Pyomo expressions at time ``t``."""

RunningCost = Callable[[pyo.ConcreteModel, str, object, dict, dict], object]
"""``F0(m, mode, t, z, u) -> expression``: the running cost of one mode."""


@dataclass(frozen=True)
class Mode:
    """One controlled mode: its name and its continuous controls ``{name: (lb, ub)}``."""

    name: str
    controls: dict[str, tuple[float | None, float | None]] = field(default_factory=dict)


@dataclass(frozen=True)
class SwitchedOCP:
    """Declaration of a switched optimal control problem.

    Attributes
    ----------
    states : tuple of str
        State names.
    modes : tuple of Mode
        The modes and their controls.
    vector_field : VectorField
        Each mode's right-hand side.
    running_cost : RunningCost
        Each mode's running cost, weighted by ``alpha_k`` in the embedded cost.
    z0 : tuple of float
        Initial state.
    T : float
        Horizon.
    target : tuple of (float or None)
        Terminal target; None marks a free entry (left out of the terminal term).
    terminal : {"soft", "hard"}
        Soft: ``terminal_weight * sum (z_s(T) - target_s)^2`` in the cost. Hard: equality.
    terminal_weight : float
        Weight of the soft terminal term.
    path_cost : callable or None
        ``g(m, t, z) -> expression``: a mode-independent running cost.
    declare : callable or None
        ``declare(m)``: called after the sets and variables exist and before the
        expressions, to add Params or named Expressions the vector fields use.
    terminal_cost : callable or None
        ``g(m, z) -> expression``: a general terminal (Mayer) cost of the state at ``T``
        (beside the soft target term).
    key : str or None
        A text that stands for everything this declaration puts into the model's
        expressions (for example a hash of the scenario it was made from). With a key, a
        translation can be read from the disk cache by another process
        (:mod:`wmr_ocp.switched.solvers.cache`); without one it is always translated.
    state_bounds : dict or None
        ``{state: (lb, ub)}`` bounds of a state on the whole horizon, kept on every point
        the discretization adds (bounds set by hand on ``m.z[s, t]`` before discretizing
        exist only at the points that exist then).

    Raises
    ------
    WmrOcpError
        For a field that is not valid (duplicate state or mode names, inverted control
        bounds, a z0 of the wrong length or outside the state bounds, a name that would
        write over a column of the output tables, see :mod:`wmr_ocp.switched.columns`,
        ...), naming the field.
    """

    states: tuple[str, ...]
    modes: tuple[Mode, ...]
    vector_field: VectorField
    running_cost: RunningCost
    z0: tuple[float, ...]
    T: float
    target: tuple[float | None, ...] | None = None
    terminal: str = "soft"
    terminal_weight: float = 1.0
    path_cost: Callable | None = None
    declare: Callable | None = None
    state_bounds: dict[str, tuple[float | None, float | None]] | None = None
    terminal_cost: Callable | None = None
    key: str | None = None

    def __post_init__(self) -> None:
        _check_declaration(self)


def _field_error(name: str, message: str) -> WmrOcpError:
    return WmrOcpError(f"SwitchedOCP.{name}: {message}")


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _sequence(name: str, value) -> tuple:
    """A field that must be a list or tuple (a string is refused: ``states="xy"`` is not
    the two states x and y)."""
    if not isinstance(value, list | tuple):
        raise _field_error(name, f"must be a list or tuple, got {value!r}")
    return tuple(value)


def _check_declaration(ocp: SwitchedOCP) -> None:
    """Every field of a declaration, with one clear error naming the field."""
    states = _sequence("states", ocp.states)
    if not states:
        raise _field_error("states", f"must be a non-empty list of names, got {ocp.states!r}")
    for s in states:
        if problem := column_name_problem(s):
            raise _field_error("states", f"a state name {problem}")
    dup = sorted({s for s in states if states.count(s) > 1})
    if dup:
        raise _field_error("states", f"names must be unique; repeated: {', '.join(dup)}")
    modes = ocp.modes if isinstance(ocp.modes, list | tuple) else ()
    if not modes or not all(isinstance(k, Mode) for k in modes):
        raise _field_error(
            "modes",
            f"a switched problem needs at least one Mode (a list of them), got {ocp.modes!r}",
        )
    for k in modes:
        if problem := column_name_problem(k.name):
            raise _field_error("modes", f"a mode name {problem}")
    names = [k.name for k in modes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _field_error("modes", f"mode names must be unique; repeated: {', '.join(dup)}")
    for k in modes:
        if not isinstance(k.controls, dict):
            raise _field_error(
                f"modes[{k.name!r}].controls",
                f"must be a dict {{name: (lb, ub)}}, got {k.controls!r}",
            )
        for c, b in k.controls.items():
            where = f"modes[{k.name!r}].controls[{c!r}]"
            if problem := column_name_problem(c):
                raise _field_error(where, f"a control name {problem}")
            if not (isinstance(b, tuple | list) and len(b) == 2):
                raise _field_error(where, f"bounds must be a pair (lb, ub), got {b!r}")
            lb, ub = b
            for v in (lb, ub):
                if v is not None and not _finite(v):
                    raise _field_error(where, f"bounds must be finite numbers or None, got {b!r}")
            if lb is not None and ub is not None and lb > ub:
                raise _field_error(where, f"lower bound {lb} is above upper bound {ub}")
    if clash := column_collision(states, [(k.name, tuple(k.controls)) for k in modes]):
        raise _field_error(*clash)
    for name in ("vector_field", "running_cost"):
        if not callable(getattr(ocp, name)):
            raise _field_error(name, "must be a function (m, mode, t, z, u) -> ...")
    for name in ("path_cost", "declare", "terminal_cost"):
        if getattr(ocp, name) is not None and not callable(getattr(ocp, name)):
            raise _field_error(name, "must be a function or None")
    z0 = _sequence("z0", ocp.z0)
    if len(z0) != len(states) or not all(_finite(v) for v in z0):
        raise _field_error("z0", f"needs {len(states)} finite numbers, got {ocp.z0!r}")
    if ocp.target is not None:
        target = _sequence("target", ocp.target)
        if len(target) != len(states):
            raise _field_error("target", f"has {len(target)} entries for {len(states)} states")
        if not all(v is None or _finite(v) for v in target):
            raise _field_error("target", f"entries must be finite numbers or None: {ocp.target}")
    if not (_finite(ocp.T) and ocp.T > 0):
        raise _field_error("T", f"the horizon must be a finite number > 0, got {ocp.T!r}")
    if ocp.terminal not in ("soft", "hard"):
        raise _field_error("terminal", f"must be 'soft' or 'hard', got {ocp.terminal!r}")
    if not (_finite(ocp.terminal_weight) and ocp.terminal_weight >= 0):
        raise _field_error(
            "terminal_weight", f"must be a finite number >= 0, got {ocp.terminal_weight!r}"
        )
    _check_state_bounds(ocp, states)


def _check_state_bounds(ocp: SwitchedOCP, states: tuple) -> None:
    if ocp.state_bounds is not None and not isinstance(ocp.state_bounds, dict):
        raise _field_error(
            "state_bounds", f"must be a dict {{state: (lb, ub)}} or None, got {ocp.state_bounds!r}"
        )
    target = ocp.target if ocp.target is not None else (None,) * len(states)
    for s, b in (ocp.state_bounds or {}).items():
        if s not in states:
            raise _field_error("state_bounds", f"unknown state {s!r}; states: {', '.join(states)}")
        if not (isinstance(b, tuple | list) and len(b) == 2) or any(
            v is not None and not _finite(v) for v in b
        ):
            raise _field_error(f"state_bounds[{s!r}]", f"must be a pair (lb, ub), got {b!r}")
        if b[0] is not None and b[1] is not None and b[0] > b[1]:
            raise _field_error(f"state_bounds[{s!r}]", f"lower bound {b[0]} is above {b[1]}")
        # z(0) = z0 and a hard target are equations: outside the bounds, no point is
        # feasible, and a solver would only say "infeasible".
        i = states.index(s)
        if _clip(ocp.z0[i], b) != ocp.z0[i]:
            raise _field_error(
                "z0",
                f"the initial value {ocp.z0[i]!r} of {s!r} is outside state_bounds[{s!r}] = "
                f"{tuple(b)}: no trajectory could start there",
            )
        if ocp.terminal == "hard" and target[i] is not None and _clip(target[i], b) != target[i]:
            raise _field_error(
                "target",
                f"the hard target {target[i]!r} of {s!r} is outside state_bounds[{s!r}] = "
                f"{tuple(b)}: no trajectory could end there",
            )


def _clip(x: float, bounds) -> float:
    lb, ub = bounds if bounds is not None else (None, None)
    if lb is not None:
        x = max(x, lb)
    if ub is not None:
        x = min(x, ub)
    return x


LATER_COMPONENTS = (
    *("f", "rhs", "defect", "ode", "mode_sum", "init", "running", "terminal_cost", "mayer"),
    *("terminal_con", "obj", "obj_penalty", "interval_on", "dz_disc_eq", "t_plant"),
)
"""The components the builder makes after ``declare(m)``, the discretization's and the
closed-loop plant's: names ``declare`` may not take."""


def build_model(ocp: SwitchedOCP) -> pyo.ConcreteModel:
    """The embedded problem of ``ocp`` as a continuous-time Pyomo DAE model.

    Raises
    ------
    UserCodeError
        If one of the declaration's functions raises, or returns what is not a value
        (the vector field: not a list of one value per state); the message names the
        function, the exception and the user's line, and the user's exception is its
        ``__cause__``.
    """
    with quiet_pyomo():
        return _build(ocp)


def _build(ocp: SwitchedOCP) -> pyo.ConcreteModel:
    m = pyo.ConcreteModel(name="ESOCP")
    m.ocp = ocp  # the declaration travels with the model (plain attribute, not a component)
    m.t = dae.ContinuousSet(bounds=(0.0, float(ocp.T)))
    m.S = pyo.Set(initialize=list(ocp.states), ordered=True)
    m.K = pyo.Set(initialize=[k.name for k in ocp.modes], ordered=True)
    pairs = [(k.name, c) for k in ocp.modes for c in k.controls]
    bounds = {(k.name, c): b for k in ocp.modes for c, b in k.controls.items()}
    m.KU = pyo.Set(initialize=pairs, dimen=2, ordered=True)

    sb = dict(ocp.state_bounds or {})
    z0 = dict(zip(ocp.states, ocp.z0, strict=True))
    # Every value starts inside its bounds (Pyomo warns, W1002, once per point and
    # process about one outside them): the states at z0, the controls at 0, clipped.
    m.z = pyo.Var(
        m.S,
        m.t,
        initialize=lambda m, s, t: _clip(float(z0[s]), sb.get(s)),
        bounds=lambda m, s, t: sb.get(s, (None, None)),
    )
    m.dz = dae.DerivativeVar(m.z, wrt=m.t)
    # The state at which vector fields and running costs are evaluated: z itself, except
    # under the midpoint rule, which points it at each interval's midpoint average.
    m.zc = pyo.Expression(m.S, m.t, rule=lambda m, s, t: m.z[s, t])
    m.alpha = pyo.Var(m.K, m.t, bounds=(0.0, 1.0), initialize=1.0 / len(ocp.modes))
    m.u = pyo.Var(
        m.KU,
        m.t,
        bounds=lambda m, k, c, t: bounds[(k, c)],
        initialize=lambda m, k, c, t: _clip(0.0, bounds[(k, c)]),
    )

    target = ocp.target if ocp.target is not None else (None,) * len(ocp.states)
    m.z0 = pyo.Param(m.S, initialize=z0, mutable=True)
    m.z_target = pyo.Param(
        m.S,
        initialize={s: (v or 0.0) for s, v in zip(ocp.states, target, strict=True)},
        mutable=True,
    )
    m.w_terminal = pyo.Param(initialize=float(ocp.terminal_weight), mutable=True)
    m.c4 = pyo.Param(initialize=1.0, mutable=True, doc="penalty weight of (26)")
    fixed = [s for s, v in zip(ocp.states, target, strict=True) if v is not None]

    if ocp.declare is not None:
        call_declare(ocp.declare, m, LATER_COMPONENTS)

    # One call of the vector field per mode and time point: its entries then share the
    # subexpressions they have in common (sin(theta), friction laws ...).
    fields: dict = {}
    index = {s: i for i, s in enumerate(ocp.states)}

    def f_rule(m, k, s, t):
        if (k, t) not in fields:
            fields[(k, t)] = _field_at(m, k, t, t)
        return fields[(k, t)][index[s]]

    m.f = pyo.Expression(m.K, m.S, m.t, rule=f_rule)
    m.rhs = pyo.Expression(
        m.S, m.t, rule=lambda m, s, t: sum(m.alpha[k, t] * m.f[k, s, t] for k in m.K)
    )
    m.defect = pyo.Expression(m.S, m.t, rule=lambda m, s, t: m.dz[s, t] - m.rhs[s, t])

    def ode_rule(m, s, t):
        if t == m.t.first():
            return pyo.Constraint.Skip
        return m.dz[s, t] == m.rhs[s, t]

    m.ode = pyo.Constraint(m.S, m.t, rule=ode_rule)
    m.mode_sum = pyo.Constraint(m.t, rule=lambda m, t: sum(m.alpha[k, t] for k in m.K) == 1.0)
    m.init = pyo.Constraint(m.S, rule=lambda m, s: m.z[s, m.t.first()] == m.z0[s])

    m.running = pyo.Expression(m.t, rule=lambda m, t: _running_at(m, t, t))

    def terminal_rule(m):
        tf = m.t.last()
        return sum((m.z[s, tf] - m.z_target[s]) ** 2 for s in fixed)

    m.terminal_cost = pyo.Expression(rule=terminal_rule)
    tf = m.t.last()
    z_T = {s: m.z[s, tf] for s in m.S}
    m.mayer = pyo.Expression(
        expr=0.0
        if ocp.terminal_cost is None
        else cost_value("terminal_cost", ocp.terminal_cost, "", m, z_T, key_hint=keys_hint(z_T))
    )
    if ocp.terminal == "hard":
        m.terminal_con = pyo.Constraint(
            fixed, rule=lambda m, s: m.z[s, m.t.last()] == m.z_target[s]
        )
    # The builder's components (what the declaration and its key stand for): the disk
    # cache of translations hashes the text of every other one.
    m.t.get_discretization_info()["switched_builder_names"] = frozenset(
        c.local_name for c in m.component_objects(descend_into=False)
    )
    return m


def _zmap(m, t) -> dict:
    return {s: m.zc[s, t] for s in m.S}


def _umap(m, k, t) -> dict:
    return {c: m.u[k, c, t] for (kk, c) in m.KU if kk == k}


def _field_at(m, k: str, point, time) -> list:
    """Mode ``k``'s vector field at the model's point ``point`` (its state and controls),
    the declaration given ``time`` as its ``t``."""
    return vector_field_values(m.ocp, m, k, time, _zmap(m, point), _umap(m, k, point))


def _running_at(m, point, time):
    """The embedded running cost at ``point``, the declaration given ``time`` as ``t``."""
    ocp, z = m.ocp, _zmap(m, point)
    e = 0.0
    for k in m.K:
        u = _umap(m, k, point)
        where, keys = f"mode {k!r} at {time_text(time)}", keys_hint(z, u)
        f0 = cost_value("running_cost", ocp.running_cost, where, m, k, time, z, u, key_hint=keys)
        e = e + m.alpha[k, point] * f0
    if ocp.path_cost is not None:
        where = f"at {time_text(time)}"
        e = e + cost_value("path_cost", ocp.path_cost, where, m, time, z, key_hint=keys_hint(z))
    return e


def retime(m: pyo.ConcreteModel, times: dict) -> bool:
    """Give the declaration's functions another time than the point's own, where a scheme
    evaluates them elsewhere: the midpoint rule evaluates at ``(z_{j-1} + z_j) / 2``, so
    its time is ``t_j - h / 2``, not the label ``t_j`` of the point that carries the
    interval (a field ``dx/dt = t`` would otherwise be integrated to first order only).

    Parameters
    ----------
    m
        A built model.
    times
        ``{point: time}``: the time the functions get at each point.

    Returns
    -------
    bool
        True if the vector fields and running costs were rebuilt with these times; False
        if the declaration indexes its own components by ``t`` (a ``KeyError`` for a
        time that is not a point of ``m.t``): it then keeps the points' labels.
    """
    fields, running = {}, {}
    try:
        with quiet_pyomo():
            for point, time in times.items():
                for k in m.K:
                    fields[k, point] = _field_at(m, k, point, time)
                running[point] = _running_at(m, point, time)
    except UserCodeError as exc:
        if isinstance(exc.__cause__, KeyError):
            return False
        raise
    for (k, point), values in fields.items():
        for s, v in zip(m.S, values, strict=True):
            m.f[k, s, point].set_value(v)
    for point, e in running.items():
        m.running[point].set_value(e)
    return True
