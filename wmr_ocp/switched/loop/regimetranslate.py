"""A declaration's regimes as CasADi functions: each mode's field per regime, and the
switching functions with their gradient, for the exact plant
(:class:`~wmr_ocp.switched.loop.filippov.FilippovPlant`).

The builder blends the regimes' fields by a smooth step; the plant needs each one alone.
The user's ``vector_field`` is called once more per mode and regime, and
``regimes.switching`` once, on the continuous-time model's last point, and translated
with the same expression graph as the solvers' translation. The plant integrates
autonomous fields: a field or a switching function that gives other values at ``t = 0``
than at ``t = T`` is refused in one line.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import UserCodeError, WmrOcpError
from wmr_ocp.switched.backends.exprdag import ExprGraph
from wmr_ocp.switched.model import SwitchedOCP, build_model
from wmr_ocp.switched.model.usercode import quiet_pyomo, switching_values, vector_field_values

CHECK_SAMPLES = 4
"""Random states and controls at which ``t = 0`` and ``t = T`` are compared."""


@dataclass
class RegimeFunctions:
    """The CasADi functions of a declaration with regimes.

    Attributes
    ----------
    fields : dict
        ``fields[mode, regime](z, u, p) -> dz/dt``.
    controls : dict
        ``controls[mode]``: its controls' names, in the order of ``u``.
    switching : casadi.Function
        ``switching(z, p) -> c``, the switching functions.
    gradient : casadi.Function
        ``gradient(z, p) -> dc/dz``, one row per switching function.
    p : numpy.ndarray
        The Params' values.
    """

    fields: dict
    controls: dict
    switching: ca.Function
    gradient: ca.Function
    p: np.ndarray


def translate_regimes(ocp: SwitchedOCP) -> RegimeFunctions:
    """The fields per mode and regime, and the switching functions, as CasADi functions.

    Raises
    ------
    WmrOcpError
        For a declaration without regimes.
    UserCodeError
        For a field or a switching function that changes with ``t`` (the plant
        integrates autonomous regimes), or the errors of the user's functions.
    """
    reg = ocp.regimes
    if reg is None:
        raise WmrOcpError("the exact plant of regimes needs a declaration with regimes")
    with quiet_pyomo():
        m = build_model(ocp)
    times = (m.t.first(), m.t.last())
    controls = {k: [c for kk, c in m.KU if kk == k] for k in m.K}
    graph = ExprGraph()
    parts = []  # (label, time, ids of z, ids of u, ids of the values)
    for t in times:
        z = {s: m.z[s, t] for s in m.S}
        z_ids = [graph.add(m.z[s, t]) for s in m.S]
        with quiet_pyomo():
            c = switching_values(reg, m, z, "on the exact plant")
        parts.append((("c", None), t, z_ids, [], [graph.add(e) for e in c]))
        for k in m.K:
            u = {c: m.u[k, c, t] for c in controls[k]}
            u_ids = [graph.add(m.u[k, c, t]) for c in controls[k]]
            for r in m.R:
                with quiet_pyomo():
                    f = vector_field_values(ocp, m, k, t, z, u, "on the exact plant", regime=r)
                parts.append(((k, r), t, z_ids, u_ids, [graph.add(e) for e in f]))
    x = ca.SX.sym("x", len(graph.variables))
    p = ca.SX.sym("p", len(graph.parameters))
    values = graph.build(x, p, [i for part in parts for ids in part[2:] for i in ids])
    fns, at = {}, 0
    for n, (label, t, z_ids, u_ids, v_ids) in enumerate(parts):
        z = values[at : at + len(z_ids)]
        u = values[at + len(z_ids) : at + len(z_ids) + len(u_ids)] if u_ids else ca.SX(0, 1)
        at += len(z_ids) + len(u_ids)
        out = values[at : at + len(v_ids)]
        at += len(v_ids)
        # Named by number: CasADi takes only identifiers, and the names are the user's.
        args = [z, p] if label[0] == "c" and label[1] is None else [z, u, p]
        fns[label, t] = ca.Function(f"g_{n}", args, [out])
    p_values = np.array([pyo.value(q) for q in graph.parameters], dtype=float)
    _check_autonomous(ocp, fns, controls, times, p_values, m)
    t1 = times[1]
    zs = ca.SX.sym("z", len(ocp.states))
    ps = ca.SX.sym("p", p.numel())
    c_fn = fns[("c", None), t1]
    gradient = ca.Function("dc", [zs, ps], [ca.jacobian(c_fn(zs, ps), zs)])
    fields = {(k, r): fns[(k, r), t1] for k in m.K for r in m.R}
    return RegimeFunctions(fields, controls, c_fn, gradient, p_values)


def _check_autonomous(ocp, fns, controls, times, p, m) -> None:
    """Refuse a field or switching function whose values at t = 0 and t = T differ."""
    rng = np.random.default_rng(22)
    z0 = np.asarray(ocp.z0, dtype=float)
    t0, t1 = times
    for _ in range(CHECK_SAMPLES):
        z = z0 + (1.0 + np.abs(z0)) * rng.uniform(-0.5, 0.5, z0.size)
        for label in {lab for lab, _ in fns}:
            if label == ("c", None):
                a, b = fns[label, t0](z, p), fns[label, t1](z, p)
                what = "SwitchedOCP.regimes.switching"
            else:
                u = rng.uniform(-1.0, 1.0, len(controls[label[0]]))
                a, b = fns[label, t0](z, u, p), fns[label, t1](z, u, p)
                what = f"SwitchedOCP.vector_field: mode {label[0]!r} in regime {label[1]!r}"
            a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
            if not np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True):
                raise UserCodeError(
                    f"{what} changes with t; the exact plant of a declaration with regimes "
                    "integrates autonomous fields (make the time a state: dtau/dt = 1)"
                )
