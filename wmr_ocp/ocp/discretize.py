"""Discretization of a model from :func:`wmr_ocp.ocp.builder.build_model`.

Pyomo's own transformations do the work (``TransformationFactory('dae.collocation')`` and
``'dae.finite_difference'``); this module picks them by scheme name and completes the NLP:

* ``midpoint``: the implicit midpoint rule (32) of the paper (the default), by this
  project's registered transformation ``wmr_ocp.midpoint`` (:mod:`wmr_ocp.ocp.midpoint`);
* ``legendre1``: Pyomo's Gauss-Legendre collocation with one point: the same rule, with a
  state variable at every midpoint (a larger NLP, kept for comparison);
* ``radau1`` .. ``radau3``: Radau IIA collocation with 1-3 points;
* ``backward_euler``: backward finite differences.

Controls and mode weights are piecewise constant on each interval; the builder's own
equations (state equations and mode sums) are kept only at the collocation points, so
that no variable of a non-collocation point enters the NLP. The cost integral uses the
quadrature of the scheme's own points. Two objectives are created: ``m.obj`` (the cost)
and ``m.obj_penalty`` (the cost plus ``c4`` times the integrated squared state-equation
defect, (26)); :func:`set_formulation` switches between them.
"""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo

from ..config import SCHEMES
from ..errors import WmrOcpError
from . import midpoint as _midpoint  # noqa: F401  (registers the transformation)

_COLLOCATION = {
    "legendre1": ("LAGRANGE-LEGENDRE", 1),
    "radau1": ("LAGRANGE-RADAU", 1),
    "radau2": ("LAGRANGE-RADAU", 2),
    "radau3": ("LAGRANGE-RADAU", 3),
}


def _weights(tau: list[float]) -> np.ndarray:
    """Quadrature weights on [0, 1] exact for polynomials of degree len(tau) - 1."""
    n = len(tau)
    V = np.vander(np.asarray(tau), n, increasing=True).T
    return np.linalg.solve(V, 1.0 / np.arange(1, n + 1))


def discretize(m: pyo.ConcreteModel, N: int, scheme: str = "midpoint") -> pyo.ConcreteModel:
    """Discretize ``m`` in place on ``N`` equal intervals with ``scheme``; returns ``m``.

    Raises
    ------
    WmrOcpError
        For an unknown scheme or ``N < 1``.
    """
    if scheme not in SCHEMES:
        raise WmrOcpError(
            f"unknown discretization scheme {scheme!r}; allowed: {', '.join(SCHEMES)}"
        )
    if not isinstance(N, int | np.integer) or N < 1:
        raise WmrOcpError(f"the number of intervals N must be an integer >= 1, got {N!r}")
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
    m.scheme = scheme
    m.N = int(N)

    times = list(m.t)
    fe = list(m.t.get_finite_elements())
    boundaries = set(fe)
    if scheme == "legendre1":
        colloc = [t for t in times if t not in boundaries]
    else:
        colloc = times[1:]
    m.colloc = colloc
    m.elements = [
        (fe[j], fe[j + 1], [t for t in colloc if fe[j] < t <= fe[j + 1]])
        for j in range(len(fe) - 1)
    ]
    cset = set(colloc)
    for t in times:
        if t not in cset:
            m.mode_sum[t].deactivate()
            for s in m.S:
                if (s, t) in m.ode:
                    m.ode[s, t].deactivate()

    # Quadrature over each interval with the scheme's own points.
    quad = []
    for a, b, pts in m.elements:
        w = _weights([(t - a) / (b - a) for t in pts]) * (b - a)
        quad.extend(zip(pts, w.tolist(), strict=True))
    m.quadrature = quad
    if hasattr(m, "interval_on"):  # intervals that can be switched off (midpoint rule)
        integral = sum(
            w * (m.interval_on[t] * m.running[t] + (1 - m.interval_on[t]) * _rest(m, t))
            for t, w in quad
        )
        defect = sum(w * m.interval_on[t] * sum(m.defect[s, t] ** 2 for s in m.S) for t, w in quad)
    else:
        integral = sum(w * m.running[t] for t, w in quad)
        defect = sum(w * sum(m.defect[s, t] ** 2 for s in m.S) for t, w in quad)
    terminal = m.w_terminal * m.terminal_cost if m.ocp.terminal == "soft" else 0.0
    m.obj = pyo.Objective(expr=terminal + integral)
    m.obj_penalty = pyo.Objective(expr=terminal + integral + m.c4 * defect)
    set_formulation(m, "hard")
    m.mode_domain = "embedded"
    return m


def _rest(m, t):
    """A tiny cost on the controls of a switched-off interval, so that they stay defined."""
    return 1e-6 * sum(m.u[k, c, t] ** 2 for k, c in m.KU)


def set_formulation(m: pyo.ConcreteModel, formulation: str) -> None:
    """Hard state equations (``m.obj``, ``m.ode`` active) or the penalty (26)."""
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
    cset = set(m.colloc)
    for (_, t), c in m.ode.items():
        if t in cset:
            c.activate() if active else c.deactivate()
    m.formulation = formulation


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
    for t in m.colloc:
        for k in m.K:
            m.alpha[k, t].domain = dom
    m.mode_domain = domain


def interval_values(m: pyo.ConcreteModel, var, index_prefix: tuple) -> np.ndarray:
    """Value of a piecewise-constant variable on each interval (at its first point)."""
    return np.array([pyo.value(var[(*index_prefix, pts[0])]) for _, _, pts in m.elements])


def max_defect(m: pyo.ConcreteModel) -> float:
    """Largest state-equation residual ``|dz - sum alpha f|`` over the collocation points."""
    return max(abs(pyo.value(m.defect[s, t])) for t in m.colloc for s in m.S)


def initialize_linear(m: pyo.ConcreteModel, z_end: dict | None = None) -> None:
    """Set states on a straight line from ``z0`` to ``z_end`` (the target by default),
    their derivatives to the slope, weights to 1/K and controls to 0 (within bounds)."""
    T0, T1 = m.t.first(), m.t.last()
    for s in m.S:
        a = pyo.value(m.z0[s])
        b = pyo.value(m.z_target[s]) if z_end is None else z_end[s]
        for t in m.t:
            m.z[s, t].set_value(a + (b - a) * (t - T0) / (T1 - T0))
            m.dz[s, t].set_value((b - a) / (T1 - T0))
    for v in m.alpha.values():
        v.set_value(1.0 / len(m.K))
    for v in m.u.values():
        x = 0.0 if v.lb is None else max(0.0, v.lb)
        v.set_value(x if v.ub is None else min(x, v.ub))
