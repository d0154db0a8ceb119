"""A small problem file whose declaration is set by an environment variable, for
``benchmarks/fault_sweep.py``.

A cart on a line (states ``x``, ``v``) with two modes: ``push`` (one control ``u`` in
[-1, 1], ``dv/dt = u``, cost ``0.1 u^2``) and ``coast`` (``dv/dt = -0.1 v``), from rest at
0 to a soft target ``(1, 0)`` at ``T = 3`` on 10 intervals.

``WMR_FAULT_SPEC`` holds a JSON object that changes it (every key optional)::

    {"states": ["x", "v"], "modes": ["push", "coast"],
     "controls": {"push": ["u"], "coast": []}, "bounds": [-1, 1],
     "z0": [0, 0], "T": 3, "target": [1, 0], "terminal": "soft", "terminal_weight": 100,
     "free_time": [lower, upper, weight], "field": "cart" | "blowup" | "sqrt",
     "meta": {...} (merged into META), "meta_drop": ["N", ...], "meta_raw": <META itself>}

``field``: ``blowup`` adds ``x^2`` to ``dx/dt`` (from ``x = 1`` it leaves every bound
before ``t = 1``); ``sqrt`` adds ``-sqrt(x)`` to ``dv/dt`` (not a number for ``x < 0``).
"""

import json
import os

import pyomo.environ as pyo

from wmr_ocp.switched import FreeTime, Mode, SwitchedOCP

SPEC = json.loads(os.environ.get("WMR_FAULT_SPEC") or "{}")
STATES = SPEC.get("states", ["x", "v"])
MODES = SPEC.get("modes", ["push", "coast"])
_default_controls = {MODES[0]: ["u"], MODES[1]: []} if len(MODES) == 2 else {}
CONTROLS = SPEC.get("controls", _default_controls)
BOUNDS = tuple(SPEC.get("bounds", (-1.0, 1.0)))
FIELD = SPEC.get("field", "cart")


def vector_field(m, k, t, z, u):
    x, v = z[STATES[0]], z[STATES[1]]
    push = sum(u[c] for c in CONTROLS.get(k, []))
    dx = v + (x**2 if FIELD == "blowup" else 0.0)
    dv = push if k == MODES[0] else -0.1 * v + push
    if FIELD == "sqrt":
        dv = dv - pyo.sqrt(x)
    return [dx, dv]


def running_cost(m, k, t, z, u):
    return 0.1 * sum(u[c] ** 2 for c in CONTROLS.get(k, []))


def problem() -> SwitchedOCP:
    """The cart, as the spec says."""
    free = SPEC.get("free_time")
    return SwitchedOCP(
        states=tuple(STATES),
        modes=tuple(Mode(k, {c: BOUNDS for c in CONTROLS.get(k, [])}) for k in MODES),
        vector_field=vector_field,
        running_cost=running_cost,
        z0=tuple(SPEC.get("z0", (0.0, 0.0))),
        T=SPEC.get("T", 3.0),
        target=tuple(SPEC.get("target", (1.0, 0.0))),
        terminal=SPEC.get("terminal", "soft"),
        terminal_weight=SPEC.get("terminal_weight", 100.0),
        free_time=None if free is None else FreeTime(*free),
    )


META = {"name": "fault sweep cart", "N": 10, "scheme": "midpoint", "source": "fault_sweep"}
META.update(SPEC.get("meta", {}))
for _key in SPEC.get("meta_drop", []):
    META.pop(_key, None)
if "meta_raw" in SPEC:
    META = SPEC["meta_raw"]
