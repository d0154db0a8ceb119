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
:func:`wmr_ocp.ocp.discretize.discretize` turns it into an NLP.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import pyomo.dae as dae
import pyomo.environ as pyo

from ..errors import WmrOcpError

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

    def __post_init__(self) -> None:
        if len(self.z0) != len(self.states):
            raise WmrOcpError(f"z0 has {len(self.z0)} entries for {len(self.states)} states")
        if self.target is not None and len(self.target) != len(self.states):
            raise WmrOcpError(
                f"target has {len(self.target)} entries for {len(self.states)} states"
            )
        if not self.T > 0:
            raise WmrOcpError(f"the horizon T must be > 0, got {self.T}")
        if self.terminal not in ("soft", "hard"):
            raise WmrOcpError(f"terminal must be 'soft' or 'hard', got {self.terminal!r}")
        if not self.modes:
            raise WmrOcpError("a switched problem needs at least one mode")


def build_model(ocp: SwitchedOCP) -> pyo.ConcreteModel:
    """The embedded problem of ``ocp`` as a continuous-time Pyomo DAE model."""
    m = pyo.ConcreteModel(name="ESOCP")
    m.ocp = ocp  # the declaration travels with the model (plain attribute, not a component)
    m.t = dae.ContinuousSet(bounds=(0.0, float(ocp.T)))
    m.S = pyo.Set(initialize=list(ocp.states), ordered=True)
    m.K = pyo.Set(initialize=[k.name for k in ocp.modes], ordered=True)
    pairs = [(k.name, c) for k in ocp.modes for c in k.controls]
    bounds = {(k.name, c): b for k in ocp.modes for c, b in k.controls.items()}
    m.KU = pyo.Set(initialize=pairs, dimen=2, ordered=True)

    m.z = pyo.Var(m.S, m.t, initialize=0.0)
    m.dz = dae.DerivativeVar(m.z, wrt=m.t)
    # The state at which vector fields and running costs are evaluated: z itself, except
    # under the midpoint rule, which points it at each interval's midpoint average.
    m.zc = pyo.Expression(m.S, m.t, rule=lambda m, s, t: m.z[s, t])
    m.alpha = pyo.Var(m.K, m.t, bounds=(0.0, 1.0), initialize=1.0 / len(ocp.modes))
    m.u = pyo.Var(m.KU, m.t, bounds=lambda m, k, c, t: bounds[(k, c)], initialize=0.0)

    z0 = dict(zip(ocp.states, ocp.z0, strict=True))
    target = ocp.target if ocp.target is not None else (None,) * len(ocp.states)
    m.z0 = pyo.Param(m.S, initialize=z0, mutable=True)
    m.z_target = pyo.Param(
        m.S,
        initialize={s: (v or 0.0) for s, v in zip(ocp.states, target, strict=True)},
        mutable=True,
    )
    m.w_terminal = pyo.Param(initialize=float(ocp.terminal_weight), mutable=True)
    m.c4 = pyo.Param(initialize=1.0, mutable=True, doc="penalty weight of (26)")
    m.fixed_target = [s for s, v in zip(ocp.states, target, strict=True) if v is not None]

    if ocp.declare is not None:
        ocp.declare(m)

    def zmap(m, t):
        return {s: m.zc[s, t] for s in m.S}

    def umap(m, k, t):
        return {c: m.u[k, c, t] for (kk, c) in m.KU if kk == k}

    def f_rule(m, k, s, t):
        f = ocp.vector_field(m, k, t, zmap(m, t), umap(m, k, t))
        return f[list(m.S).index(s)]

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

    def running_rule(m, t):
        z = zmap(m, t)
        e = sum(m.alpha[k, t] * ocp.running_cost(m, k, t, z, umap(m, k, t)) for k in m.K)
        if ocp.path_cost is not None:
            e = e + ocp.path_cost(m, t, z)
        return e

    m.running = pyo.Expression(m.t, rule=running_rule)

    def terminal_rule(m):
        tf = m.t.last()
        return sum((m.z[s, tf] - m.z_target[s]) ** 2 for s in m.fixed_target)

    m.terminal_cost = pyo.Expression(rule=terminal_rule)
    if ocp.terminal == "hard":
        m.terminal_con = pyo.Constraint(
            m.fixed_target, rule=lambda m, s: m.z[s, m.t.last()] == m.z_target[s]
        )
    return m
