"""A declaration's vector field as CasADi functions, evaluated at any time.

:class:`~wmr_ocp.switched.loop.plants.VectorFieldPlant` integrates ``dz/dt = f_k(t, z, u_k)``
with CasADi functions of the state, the mode's controls and the Params. The builder's
expressions ``m.f[k, s, t]`` hold the field at the grid's points only, with ``t`` a
number; evaluated at one of them for every time, a field that reads ``t`` would be
another system (``dz/dt = t`` at ``t = T`` integrates to ``z = T t``).

:func:`translate_fields` therefore calls the user's ``vector_field`` once more per mode
with ``t`` a mutable Param, which becomes a CasADi parameter the plant sets to its own
time. It keeps those functions when they give the builder's values at every point of a
small grid (random states and controls; an autonomous field passes too). Otherwise the
field reads ``t`` in Python (an ``if`` on it, ``math.sin(t)``, ``pyo.value(t)``): if its
values do not change along the grid it is autonomous and the grid's last point serves;
if they do, it is refused in one line, naming the mode and what went wrong.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import UserCodeError
from wmr_ocp.switched.backends.exprdag import ExprGraph
from wmr_ocp.switched.model import SwitchedOCP, build_model
from wmr_ocp.switched.model.discretize import discretize
from wmr_ocp.switched.model.usercode import (
    exception_text,
    quiet_pyomo,
    user_frame,
    vector_field_values,
)

CHECK_INTERVALS = 3
"""Intervals of the grid the field is compared on (its 4 points: 0, T/3, 2T/3, T)."""

CHECK_SAMPLES = 4
"""Random states and controls it is compared at."""


def check_model(ocp: SwitchedOCP):
    """The declaration's model on the check grid (:data:`CHECK_INTERVALS` intervals), with
    the mutable Param ``m.t_plant`` that stands for the plant's time."""
    with quiet_pyomo():
        m = build_model(ocp)
        discretize(m, CHECK_INTERVALS, "backward_euler")  # z itself is the evaluation state
        m.t_plant = pyo.Param(initialize=float(m.t.last()), mutable=True)
    return m


def translate_fields(ocp: SwitchedOCP) -> tuple[dict, dict, np.ndarray, int | None]:
    """The vector field of each mode as a CasADi function ``f(z, u, p)``.

    Returns
    -------
    (functions, controls, p, t_at)
        ``functions[mode]``; ``controls[mode]``, the names of its controls in the order
        of ``u``; ``p``, the Params' values; ``t_at``, the entry of ``p`` that is the
        time (None: no mode reads it).

    Raises
    ------
    UserCodeError
        For a field that changes with ``t`` but cannot be evaluated at any time.
    """
    return named_fields(ocp)[:4]


def named_fields(ocp: SwitchedOCP) -> tuple[dict, dict, np.ndarray, int | None, list[str]]:
    """As :func:`translate_fields`, with the names of the Params in ``p``: a model of the
    same declaration has Params of these names, so that a closed loop's prediction reads
    the values its controller's model has now (a sensor's hook may have set them)."""
    m = check_model(ocp)

    def entry(k):
        def at_param(z, u):
            return vector_field_values(
                ocp, m, k, m.t_plant, z, u, context=f"mode {k!r} with t a Pyomo Param"
            )

        # On the grid, the builder's own expressions are the reference.
        return k, f"mode {k!r}", (lambda t, z, u: [m.f[k, s, t] for s in m.S]), at_param

    functions, controls, p, t_at, _, names = timed_functions(ocp, m, {k: entry(k) for k in m.K})
    return functions, controls, p, t_at, names


def timed_functions(ocp: SwitchedOCP, m, entries: dict, extra=None):
    """CasADi functions ``f(z, u, p)`` of expressions that may read the time ``t``.

    Parameters
    ----------
    ocp, m
        The declaration and its :func:`check_model`.
    entries
        ``{label: (mode, what, at_time, at_param)}``: ``at_time(t, z, u)`` gives the
        expressions at the grid's time ``t`` (a number), ``at_param(z, u)`` with ``t``
        the Param ``m.t_plant``; ``z`` and ``u`` are dicts of the model's variables at
        the grid's last time (``u``: the controls of ``mode``); ``what`` names the entry
        in errors (``"mode 'a'"``).
    extra
        ``extra(z) -> {label: expressions}`` of the state alone (no time, no controls),
        translated with the same Params (functions ``f(z, p)``).

    Returns
    -------
    (functions, controls, p, t_at, extra_functions, p_names)
        The Param's functions if they agree with the grid's at every point of it (the
        time then in ``p[t_at]``, None if none reads it), else the last grid time's if
        every entry is the same along the grid; ``controls[mode]`` the names of ``u``;
        ``p_names`` the names of the Params (and fixed variables) in ``p``.

    Raises
    ------
    UserCodeError
        For an entry that changes along the grid and that the Param cannot stand for.
    """
    times = list(m.t)
    t1 = times[-1]
    controls = {k: [c for kk, c in m.KU if kk == k] for k in m.K}

    def zu(k, t):
        return {s: m.z[s, t] for s in m.S}, {c: m.u[k, c, t] for c in controls[k]}

    by_param, param_error = {}, None
    with quiet_pyomo():
        for label, (k, _, _, at_param) in entries.items():
            try:
                by_param[label] = at_param(*zu(k, t1))
            except UserCodeError as exc:
                param_error, by_param = exc, {}
                break
        at_times = {
            (label, t): e[2](t, *zu(e[0], t)) for label, e in entries.items() for t in times
        }
        extras = extra({s: m.z[s, t1] for s in m.S}) if extra is not None else {}
    graph = ExprGraph()
    parts = []  # (label, time or None for the Param's, z ids, u ids, value ids)
    for label, (k, *_) in entries.items():
        for t in [*times, None] if label in by_param else times:
            z, u = zu(k, t1 if t is None else t)
            values = by_param[label] if t is None else at_times[label, t]
            parts.append(
                (
                    (label, t),
                    [graph.add(v) for v in z.values()],
                    [graph.add(v) for v in u.values()],
                    [graph.add(e) for e in values],
                )
            )
    for label, values in extras.items():
        z = [graph.add(m.z[s, t1]) for s in m.S]
        parts.append(((label, "extra"), z, [], [graph.add(e) for e in values]))
    x = ca.SX.sym("x", len(graph.variables))
    p = ca.SX.sym("p", len(graph.parameters))
    values = graph.build(x, p, [i for part in parts for ids in part[1:] for i in ids])
    fns, at = {}, 0
    for n, (key, z_ids, u_ids, f_ids) in enumerate(parts):
        z = values[at : at + len(z_ids)]
        u = values[at + len(z_ids) : at + len(z_ids) + len(u_ids)] if u_ids else ca.SX(0, 1)
        at += len(z_ids) + len(u_ids)
        out = values[at : at + len(f_ids)]
        at += len(f_ids)
        # Named by number: CasADi takes only identifiers, and the labels are the user's.
        args = [z, p] if key[1] == "extra" else [z, u, p]
        fns[key] = ca.Function(f"f_{n}", args, [out])
    p_values = np.array([pyo.value(q) for q in graph.parameters], dtype=float)
    t_at = next((i for i, q in enumerate(graph.parameters) if q is m.t_plant), None)
    extra_fns = {label: fns[label, "extra"] for label in extras}
    names = [q.name for q in graph.parameters]
    samples = _samples(ocp, m, controls)
    if by_param and all(
        _agree(fns[(label, None)], fns[(label, t)], samples[e[0]], p_values, t_at, t)
        for label, e in entries.items()
        for t in times
    ):
        fields = {lab: fns[(lab, None)] for lab in entries}
        return fields, controls, p_values, t_at, extra_fns, names
    for label, (k, what, *_) in entries.items():
        if not all(_agree(fns[(label, t)], fns[(label, t1)], samples[k], p_values) for t in times):
            raise _time_error(what, param_error)
    fields = {lab: fns[(lab, t1)] for lab in entries}
    return fields, controls, p_values, None, extra_fns, names


def _samples(ocp: SwitchedOCP, m, controls: dict) -> dict:
    """Random states (about z0) and controls (inside their bounds) per mode."""
    rng = np.random.default_rng(18)
    z0 = np.asarray(ocp.z0, dtype=float)
    bounds = dict(ocp.state_bounds or {})
    out = {}
    for k in m.K:
        pts = []
        for _ in range(CHECK_SAMPLES):
            z = z0 + (1.0 + np.abs(z0)) * rng.uniform(-0.5, 0.5, z0.size)
            for i, s in enumerate(ocp.states):
                lb, ub = bounds.get(s, (None, None))
                z[i] = np.clip(z[i], -np.inf if lb is None else lb, np.inf if ub is None else ub)
            u = []
            for c in controls[k]:
                lb, ub = m.u[k, c, m.t.last()].bounds
                lo = lb if lb is not None else (ub - 2.0 if ub is not None else -1.0)
                hi = ub if ub is not None else lo + 2.0
                u.append(rng.uniform(lo, hi))
            pts.append((z, np.array(u, dtype=float)))
        out[k] = pts
    return out


def _agree(f, g, samples, p, t_at=None, t=None) -> bool:
    """Whether ``f`` (with the time at ``t``, if ``t_at``) and ``g`` give the same values."""
    p_f = p.copy()
    if t_at is not None:
        p_f[t_at] = t
    for z, u in samples:
        a = np.asarray(f(z, u, p_f), dtype=float)
        b = np.asarray(g(z, u, p), dtype=float)
        if not np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True):
            return False
    return True


def _time_error(what: str, param_error: UserCodeError | None) -> UserCodeError:
    """The line that refuses a field that changes with t in a way a Param cannot take."""
    cause = param_error.__cause__ if param_error is not None else None
    if cause is not None:
        where = user_frame(cause)
        why = f"it raised {exception_text(cause, hint=False)}" + (f" (at {where})" if where else "")
    elif param_error is not None:  # it returned what is not a value
        why = str(param_error).split(" with t a Pyomo Param ", 1)[-1]
    else:
        why = (
            "it gives other values than with t a number (it reads the value of t in "
            "Python, as pyo.value(t) and float(t) do)"
        )
    return UserCodeError(
        f"SwitchedOCP.vector_field: {what} changes with t, and the closed-loop plant "
        "cannot evaluate it at its own time: called with t a Pyomo Param (a parameter the "
        f"plant sets), {why}; write the dependence on t with Pyomo's functions (pyo.sin(t), "
        "pyo.Expr_if(t <= 1, a, b)), or make the time a state (dtau/dt = 1)"
    )
