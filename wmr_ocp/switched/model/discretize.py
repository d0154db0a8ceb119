"""Discretization of a model from :func:`wmr_ocp.switched.model.declaration.build_model`.

Pyomo's own transformations do the work (``TransformationFactory('dae.collocation')`` and
``'dae.finite_difference'``); this module picks them by scheme name and completes the NLP:

* ``midpoint``: the implicit midpoint rule (32) of the paper (the default), by this
  project's registered transformation ``wmr_ocp.midpoint`` (:mod:`wmr_ocp.switched.model.midpoint`);
* ``legendre1``: Pyomo's Gauss-Legendre collocation with one point: the same rule, with a
  state variable at every midpoint (a larger NLP, kept for comparison);
* ``radau1`` .. ``radau3``: Radau IIA collocation with 1-3 points;
* ``backward_euler``: backward finite differences.

Controls and mode weights are piecewise constant on each interval; the builder's own
equations (state equations and mode sums) are kept only at the collocation points, so
that no variable of a non-collocation point enters the NLP. The cost integral uses the
quadrature of the scheme's own points. Two objectives are created: ``m.obj`` (the cost)
and ``m.obj_penalty`` (the cost plus ``m.penalty_weight``, ``c4`` of the paper, times the
integrated squared state-equation
defect, (26)); :func:`set_formulation` switches between them.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.limits import intervals_problem
from wmr_ocp.switched.model.declaration import fixed_states
from wmr_ocp.switched.model.midpoint import MidpointTransformation  # noqa: F401 (registers it)

SCHEMES: tuple[str, ...] = ("midpoint", "legendre1", "radau1", "radau2", "radau3", "backward_euler")
"""The discretization schemes (see the module's text)."""

_COLLOCATION = {
    "legendre1": ("LAGRANGE-LEGENDRE", 1),
    "radau1": ("LAGRANGE-RADAU", 1),
    "radau2": ("LAGRANGE-RADAU", 2),
    "radau3": ("LAGRANGE-RADAU", 3),
}


MIN_COLLOCATION_STEP = 1e-4
"""Shortest interval of a collocation scheme: Pyomo DAE rounds the collocation points to
6 decimals, which moves them by up to 0.5 % of an interval this long."""


def _weights(tau: list[float]) -> np.ndarray:
    """Quadrature weights on [0, 1] exact for polynomials of degree len(tau) - 1."""
    n = len(tau)
    V = np.vander(np.asarray(tau), n, increasing=True).T
    return np.linalg.solve(V, 1.0 / np.arange(1, n + 1))


@dataclass(frozen=True)
class Discretization:
    """What a discretization made of a model, in one typed place.

    It is kept where Pyomo DAE keeps its own facts, in the time set's discretization
    info (``m.t.get_discretization_info()["switched"]``); read it with
    :func:`discretization`.

    Attributes
    ----------
    N : int
        Number of intervals.
    scheme : str
        One of :data:`SCHEMES`.
    grid : tuple of float
        The interval boundaries ``t_0 < ... < t_N``.
    colloc : tuple of float
        The collocation points: where the state equations, mode sums and controls live.
        For the midpoint rule they are the interval ends ``t_1 .. t_N``.
    elements : tuple of (start, end, points)
        Each interval with its collocation points. An interval's mode weights and
        controls are the values at its first point (they are constant on it).
    quadrature : tuple of (point, weight)
        The cost integral's quadrature (the scheme's own points).
    switchable : bool
        Whether intervals can be switched off by ``m.interval_on`` (the midpoint rule):
        what a shrinking MPC horizon needs.
    field_time : str
        The ``t`` the declaration's functions get at a collocation point: ``"point"``,
        the point itself; ``"midpoint"``, the interval's midpoint (the midpoint rule,
        which evaluates them at the midpoint state; a declaration that indexes its own
        components by ``t`` gets the points instead).
    """

    N: int
    scheme: str
    grid: tuple[float, ...]
    colloc: tuple[float, ...]
    elements: tuple[tuple[float, float, tuple[float, ...]], ...]
    quadrature: tuple[tuple[float, float], ...]
    switchable: bool
    field_time: str = "point"

    @property
    def first_points(self) -> list[float]:
        """Each interval's first collocation point (where its controls are read)."""
        return [pts[0] for _, _, pts in self.elements]


LOADED_BY = "_wmr_loaded_by"
"""The attribute a backend sets on a model when it loads a solver's point into it (the
backend's name): :meth:`~wmr_ocp.switched.results.solution.Solution.from_model` refuses a
model without it, whose values are start values and not a solution."""


def mark_loaded(model, solver: str) -> None:
    """Record that ``solver`` loaded its point into ``model`` (see :data:`LOADED_BY`)."""
    setattr(model, LOADED_BY, solver)


def loaded_by(model) -> str | None:
    """The backend that last loaded a point into ``model``, or None if none did."""
    return getattr(model, LOADED_BY, None)


def discretization(m: pyo.Block) -> Discretization:
    """The :class:`Discretization` of a model.

    Raises
    ------
    WmrOcpError
        If the model is not discretized yet.
    """
    t = getattr(m, "t", None)
    info = t.get_discretization_info() if t is not None else {}
    disc = info.get("switched")
    if disc is None:
        raise WmrOcpError(
            "the model is not discretized yet: call discretize(m, N, scheme) before solving "
            "it or reading its solution"
        )
    return disc


def is_discretized(m: pyo.Block) -> bool:
    """Whether :func:`discretize` was applied to ``m``."""
    t = getattr(m, "t", None)
    return t is not None and "switched" in t.get_discretization_info()


def discretize(m: pyo.ConcreteModel, N: int, scheme: str = "midpoint") -> pyo.ConcreteModel:
    """Discretize ``m`` in place on ``N`` equal intervals with ``scheme``; returns ``m``.

    Raises
    ------
    WmrOcpError
        For an unknown scheme, ``N < 1``, a model that is not a built switched problem,
        or one that is discretized already.
    """
    if scheme not in SCHEMES:
        raise WmrOcpError(
            f"unknown discretization scheme {scheme!r}; allowed: {', '.join(SCHEMES)}"
        )
    if not isinstance(N, int | np.integer) or isinstance(N, bool) or N < 1:
        raise WmrOcpError(f"the number of intervals N must be an integer >= 1, got {N!r}")
    if problem := intervals_problem(int(N)):  # a slip of the keyboard, said at once
        raise WmrOcpError(f"the number of intervals N {problem}")
    if not hasattr(m, "ocp") or not hasattr(m, "t"):
        raise WmrOcpError("discretize() takes a model from build_model(declaration)")
    if is_discretized(m):
        d = discretization(m)
        raise WmrOcpError(
            f"the model is discretized already (N = {d.N}, {d.scheme}); build a new model "
            "with build_model(declaration) for another grid"
        )
    ncp = 1
    bounds_before = _state_bounds(m)
    names_before = {c.local_name for c in m.component_objects(descend_into=False)}
    _exact_grid(m, int(N))
    h = (m.t.last() - m.t.first()) / N
    if scheme in _COLLOCATION and h < MIN_COLLOCATION_STEP:
        raise WmrOcpError(
            f"scheme {scheme!r} needs intervals of at least {MIN_COLLOCATION_STEP:g} "
            f"(T = {m.t.last():g}, N = {N}: {h:.3g}): Pyomo DAE places the collocation "
            "points inside an interval to 6 decimals; use 'midpoint' or 'backward_euler', "
            "fewer intervals, or rescale time"
        )
    if scheme in _COLLOCATION:
        name, ncp = _COLLOCATION[scheme]
        tf = pyo.TransformationFactory("dae.collocation")
        tf.apply_to(m, wrt=m.t, nfe=int(N), ncp=ncp, scheme=name)
        if ncp > 1:
            tf.reduce_collocation_points(m, var=m.u, ncp=1, contset=m.t)
            tf.reduce_collocation_points(m, var=m.alpha, ncp=1, contset=m.t)
    elif scheme == "midpoint":
        pyo.TransformationFactory("wmr_ocp.midpoint").apply_to(m, wrt=m.t, nfe=int(N))
    else:
        pyo.TransformationFactory("dae.finite_difference").apply_to(
            m, wrt=m.t, nfe=int(N), scheme="BACKWARD"
        )
    _carry_state_bounds(m, bounds_before)

    times = list(m.t)
    fe = list(m.t.get_finite_elements())
    boundaries = set(fe)
    colloc = [t for t in times if t not in boundaries] if scheme == "legendre1" else times[1:]
    elements = tuple(
        (fe[j], fe[j + 1], tuple(t for t in colloc if fe[j] < t <= fe[j + 1]))
        for j in range(len(fe) - 1)
    )
    tau = _tau(m, scheme)
    _check_points(m, elements, len(tau), scheme)
    cset = set(colloc)
    # The mode sum at the first point of each interval only: alpha is constant on an
    # interval (its interpolation equations tie the other points), so more mode sums
    # would be redundant rows (with ncp > 1 they outnumber the free variables).
    sums_at = {pts[0] for _, _, pts in elements}
    for t in times:
        if t not in sums_at:
            m.mode_sum[t].deactivate()
        if t not in cset:
            for s in m.S:
                if (s, t) in m.ode:
                    m.ode[s, t].deactivate()
            # the complementarity of regimes' steps, where no state equation reads them
            for name in ("step_split", "step_comp_n", "step_comp_p"):
                for j in getattr(m, "C", ()):
                    if hasattr(m, name) and (j, t) in getattr(m, name):
                        getattr(m, name)[j, t].deactivate()

    # Quadrature over each interval with the scheme's own points, from their exact
    # positions tau in [0, 1] (Pyomo DAE rounds the points of the set to 6 decimals).
    quad = []
    weights = _weights(tau)
    for a, b, pts in elements:
        quad.extend(zip(pts, (weights * (b - a)).tolist(), strict=True))
    switchable = scheme == "midpoint"
    m.t.get_discretization_info()["switched"] = Discretization(
        N=int(N),
        scheme=scheme,
        grid=tuple(fe),
        colloc=tuple(colloc),
        elements=elements,
        quadrature=tuple(quad),
        switchable=switchable,
        field_time=m.t.get_discretization_info().get("switched_field_time", "point"),
    )
    if switchable:  # intervals that can be switched off (a shrinking MPC horizon)
        integral = sum(
            w * (m.interval_on[t] * m.running[t] + (1 - m.interval_on[t]) * _rest(m, t))
            for t, w in quad
        )
        defect = sum(w * m.interval_on[t] * sum(m.defect[s, t] ** 2 for s in m.S) for t, w in quad)
    else:
        integral = sum(w * m.running[t] for t, w in quad)
        defect = sum(w * sum(m.defect[s, t] ** 2 for s in m.S) for t, w in quad)
    terminal = m.w_terminal * m.target_error if m.ocp.terminal == "soft" else 0.0
    end = terminal + m.mayer + m.time_cost
    m.obj = pyo.Objective(expr=end + integral)
    m.obj_penalty = pyo.Objective(expr=end + integral + m.penalty_weight * defect)
    info = m.t.get_discretization_info()
    added = {c.local_name for c in m.component_objects(descend_into=False)} - names_before
    info["switched_builder_names"] = info.get("switched_builder_names", frozenset()) | added
    set_formulation(m, "hard")
    return m


def _exact_grid(m, N: int) -> None:
    """Put the exact interval boundaries ``t_j = t_0 + j (T - t_0) / N`` into the time set.

    Left to itself, Pyomo DAE adds the boundaries rounded to 6 decimals
    (``pyomo.dae.misc.generate_finite_elements``): the intervals of T = 8, N = 30 are then
    0.266667 and 0.266666 long, the closed loop and its plant disagree by a microsecond
    at every step, and a horizon of 1e-9 collapses to 2 points. Given the points, Pyomo
    keeps them (it only adds points when the set has fewer than N + 1) and rounds only
    the collocation points inside an interval, which are indices: the collocation
    equations use the exact positions tau (and so does the cost quadrature here).
    """
    t = m.t
    t0, t1 = float(t.first()), float(t.last())
    if len(t) != 2:
        raise WmrOcpError(
            f"the time set has {len(t) - 2} points of its own between {t0:g} and {t1:g}; "
            "discretize() makes N equal intervals: build a new model with build_model()"
        )
    points = [t0 + (t1 - t0) * j / N for j in range(1, N)]
    if len(set(points) | {t0, t1}) != N + 1 or not all(
        a < b for a, b in itertools.pairwise([t0, *points, t1])
    ):
        raise WmrOcpError(
            f"a horizon of {t1 - t0:g} cannot be cut into N = {N} intervals that floating "
            "point tells apart; rescale time (for example to seconds of another unit)"
        )
    for p in points:
        t.add(p)
    t._fe = sorted(t)  # where Pyomo keeps its finite elements (as it sets them itself)
    t.set_changed(True)


def _tau(m, scheme: str) -> list[float]:
    """The collocation points of one interval as fractions of it (exact, not rounded)."""
    if scheme not in _COLLOCATION:
        return [1.0]  # the midpoint rule and backward Euler: the interval's end
    info = m.t.get_discretization_info()
    return [float(x) for x in info["tau_points"] if x != 0]


def _check_points(m, elements, ncolloc: int, scheme: str) -> None:
    """Every interval holds its collocation points: Pyomo DAE rounds the points inside an
    interval to 6 decimals, and skips one that rounds onto a point it has, so on an
    interval shorter than a few microseconds they merge or leave the interval."""
    for a, b, pts in elements:
        if len(pts) != ncolloc:
            raise WmrOcpError(
                f"scheme {scheme!r} on intervals of {b - a:.3g} (T = {m.t.last():g}, "
                f"N = {len(elements)}): Pyomo DAE places collocation points to 6 decimals, "
                f"so the {ncolloc} points of an interval cannot be told apart; use "
                "'midpoint' or 'backward_euler', fewer intervals, or rescale time"
            )


def _state_bounds(m) -> dict:
    """Bounds set on ``m.z`` before discretizing, per state, if the same at every point."""
    out = {}
    for s in m.S:
        b = {(m.z[s, t].lb, m.z[s, t].ub) for t in m.t}
        if len(b) == 1 and b != {(None, None)}:
            out[s] = b.pop()
    return out


def _carry_state_bounds(m, bounds: dict) -> None:
    """A bound that held at every point before discretizing holds at the new points too
    (Pyomo DAE would leave the new points unbounded); a bound set at some points only is
    a point condition and stays where it was set."""
    for s, (lb, ub) in bounds.items():
        for t in m.t:
            m.z[s, t].setlb(lb)
            m.z[s, t].setub(ub)


def _rest(m, t):
    """A tiny cost on the controls of a switched-off interval, so that they stay defined."""
    return 1e-6 * sum(m.u[k, c, t] ** 2 for k, c in m.KU)


def set_formulation(m: pyo.ConcreteModel, formulation: str) -> None:
    """Hard state equations (``m.obj``, ``m.ode`` active) or the penalty (26)."""
    cset = set(discretization(m).colloc)  # (raises for a model not yet discretized)
    if formulation == "hard":
        m.obj.activate()
        m.obj_penalty.deactivate()
        active = True
    elif formulation == "penalty":
        m.obj.deactivate()
        m.obj_penalty.activate()
        active = False
    else:
        raise WmrOcpError(f"unknown formulation {formulation!r}; allowed: 'hard', 'penalty'")
    for (_, t), c in m.ode.items():
        if t in cset:
            c.activate() if active else c.deactivate()


MODE_DOMAINS = ("embedded", "minlp")
"""``embedded``: alpha in [0, 1] (paper III-C); ``minlp``: alpha in {0, 1} (the switched
problem itself, one active mode per interval through the mode sum)."""


def set_mode_domain(m: pyo.ConcreteModel, domain: str) -> None:
    """Relax the mode weights to [0, 1] (``"embedded"``) or make them binary (``"minlp"``).

    The switch changes only the domain of the ``alpha`` variables that enter the NLP (those
    at the collocation points); every constraint, bound and the cost stay as they are, so
    the mixed-integer problem is the same discretized problem with ``alpha`` in {0, 1}.
    """
    if domain not in MODE_DOMAINS:
        raise WmrOcpError(f"unknown mode domain {domain!r}; allowed: {', '.join(MODE_DOMAINS)}")
    dom = pyo.Binary if domain == "minlp" else pyo.UnitInterval
    for t in discretization(m).colloc:
        for k in m.K:
            m.alpha[k, t].domain = dom


def interval_values(m: pyo.ConcreteModel, var, index_prefix: tuple) -> np.ndarray:
    """Value of a piecewise-constant variable on each interval (at its first point)."""
    return np.array([pyo.value(var[(*index_prefix, t)]) for t in discretization(m).first_points])


def _shared_evaluator():
    """``value(expr)`` that evaluates each node once over all its calls: the vector
    field's entries at a time point share their subexpressions (the builder makes them in
    one call), which Pyomo's own ``value`` walks again for every entry."""
    from pyomo.common.numeric_types import native_types

    seen: dict[int, float] = {}

    def value(node):
        if type(node) in native_types:
            return node
        key = id(node)  # the nodes live in the model for the whole walk
        if key not in seen:
            if not node.is_expression_type():
                seen[key] = pyo.value(node)
            elif node.is_named_expression_type():
                seen[key] = value(node.expr)
            else:
                seen[key] = node._apply_operation([value(a) for a in node.args])
        return seen[key]

    return value


def max_defect(m: pyo.ConcreteModel) -> float:
    """Largest state-equation residual ``|dz - sum alpha f|`` over the collocation points
    (NaN where one cannot be evaluated: a division by zero at the model's point)."""
    worst = 0.0
    value = _shared_evaluator()
    for t in discretization(m).colloc:
        for s in m.S:
            try:
                r = abs(value(m.defect[s, t]))
            except (ArithmeticError, ValueError):
                return math.nan
            if math.isnan(r):
                return math.nan
            worst = max(worst, r)
    return float(worst)


def initialize_linear(m: pyo.ConcreteModel, z_end: dict | None = None) -> None:
    """Set states on a straight line from ``z0`` to ``z_end`` (the target by default; the
    initial value for a free entry), their derivatives to the slope, weights to 1/K and
    controls to 0 (within bounds). The model then holds start values: a solution read
    from it before the next solve is refused (:func:`loaded_by` is None)."""
    if loaded_by(m) is not None:
        delattr(m, LOADED_BY)
    T0, T1 = m.t.first(), m.t.last()
    fixed = set(fixed_states(m.ocp))
    for s in m.S:
        a = pyo.value(m.z0[s])
        if z_end is not None:
            b = z_end[s]
        else:
            b = pyo.value(m.z_target[s]) if s in fixed else a
        for t in m.t:
            m.z[s, t].set_value(a + (b - a) * (t - T0) / (T1 - T0), skip_validation=True)
            m.dz[s, t].set_value((b - a) / (T1 - T0))
    for v in m.alpha.values():
        v.set_value(1.0 / len(m.K))
    for v in m.u.values():
        x = 0.0 if v.lb is None else max(0.0, v.lb)
        v.set_value(x if v.ub is None else min(x, v.ub))


def terminal_error(m: pyo.Block) -> float:
    """The distance of the model's ``z(T)`` to its target ``m.z_target`` over the fixed
    entries (0 if every entry is free): the model's own number, Params as they are now
    (:func:`~wmr_ocp.switched.model.declaration.target_error` measures a plant's state
    against the declaration)."""
    tf = m.t.last()
    err = [pyo.value(m.z[s, tf]) - pyo.value(m.z_target[s]) for s in fixed_states(m.ocp)]
    return math.hypot(*err) if err else 0.0
