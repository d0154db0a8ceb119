"""Delay compensation: the state at the sample instant, predicted by the controller.

Under the ``measured`` delay a step's control reaches the plant when the step has been
computed. Solved from a measurement at ``t_j`` and applied at ``t_j + d``, it leaves the
plant running the previous control for ``d``; measured on the robot that costs about
0.15 % of the closed-loop cost per millisecond (case 1: 1.3 % at a constant 10 ms, 3.0 %
at 20 ms; a state predicted at ``t_j + d`` and carried into the initial state changed
nothing: what is lost is the control held, not the state). Diehl's real-time iteration
with delay compensation solves for the state predicted at the moment the control will be
applied; on the fixed grid of the closed loop that moment is the sample instant itself:
the step measures ``lead`` seconds *before* ``t_j`` (the plant running the previous
interval meanwhile), predicts the state at ``t_j`` with the controller's own model under
the pieces the plant runs until then, and solves from it, so that a step ready within its
lead applies its control from ``t_j`` exactly. A slower one holds the previous control
for the rest (its ``delay_s``).

The lead is the largest compute time of the last :data:`LEAD_WINDOW` steps (at most
:data:`LEAD_LIMIT` of the interval; :data:`FIRST_LEAD` of it before any step has run),
and the next measurement waits until the step and its preparation are done.
The model is the declaration's vector field
(:func:`~wmr_ocp.switched.loop.vftranslate.named_fields`) at the Params the controller's
model has now (a sensor's hook may have changed them), integrated by the classical
Runge-Kutta rule in steps of at most :data:`RK_STEP` of the interval: the prediction is
the controller's, not the plant's (which the controller does not know).
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pyomo.environ as pyo

LEAD_WINDOW = 5
"""Steps whose compute times the lead is the largest of."""

LEAD_LIMIT = 0.5
"""The lead is at most this part of the interval (a slower step holds the rest)."""

FIRST_LEAD = 0.25
"""The lead of the first step after the plan, as a part of its interval (no step has run
yet whose time it could be). That step is the slowest (its first QP), and the one whose
held control costs most: at a tenth of the interval (10 ms on the robot) it took 12-19
ms and held the plan's first control 2-9 ms, and case 3's closed-loop cost went from
2562 to 2625 with that hold (1.006 to 1.031 of the ideal loop's, over 18 runs); at a
quarter, 2575.1 in 8 runs of 8 (case 1: 2458.7 in 4 of 4, case 2: 2914.5-2914.8)."""

RK_STEP = 0.05
"""The Runge-Kutta steps of the prediction are at most this part of the interval."""


class StatePredictor:
    """The controller model's prediction of the state over pieces the plant runs.

    Parameters
    ----------
    m
        A model of :func:`~wmr_ocp.switched.model.build_model` (its declaration
        ``m.ocp``, without regimes), discretized.
    """

    def __init__(self, m: pyo.Block) -> None:
        from wmr_ocp.switched.loop.vftranslate import named_fields

        self.fields, self.controls, p, self._t_at, names = named_fields(m.ocp)
        self._p = np.array(p, dtype=float)
        # The model's own Params of the same names (the check model's time Param has
        # none: it is set to the prediction's time).
        found = [(i, m.find_component(n)) for i, n in enumerate(names)]
        self._params = [(i, q) for i, q in found if q is not None]
        self._times: deque[float] = deque(maxlen=LEAD_WINDOW)

    def record(self, seconds: float) -> None:
        """A step's compute time (what the next leads are made of)."""
        self._times.append(float(seconds))

    def lead(self, h: float) -> float:
        """The lead of the next measurement before its sample instant [s], for an
        interval of length ``h``."""
        guess = max(self._times) if self._times else FIRST_LEAD * h
        return float(min(guess, LEAD_LIMIT * h))

    def _values(self) -> np.ndarray:
        for i, q in self._params:
            self._p[i] = pyo.value(q)
        return self._p

    def _field(self, mode: str, z: np.ndarray, u: list, p: np.ndarray, t: float):
        if self._t_at is not None:
            p[self._t_at] = t
        return np.asarray(self.fields[mode](z, u, p), dtype=float).ravel()

    def state(self, z, pieces, h: float) -> np.ndarray:
        """The state at the end of ``pieces`` ``(mode, t0, t1, {control: value})`` run
        one after the other from ``z`` (``h``: the interval's length, which sets the
        Runge-Kutta step)."""
        z = np.asarray(z, dtype=float).copy()
        p = self._values()
        for mode, t0, t1, controls in pieces:
            u = [float(controls.get(c, 0.0)) for c in self.controls[mode]]
            span = t1 - t0
            if span <= 0.0:
                continue
            n = max(1, int(np.ceil(span / (RK_STEP * h))))
            dt, t = span / n, t0
            for _ in range(n):
                k1 = self._field(mode, z, u, p, t)
                k2 = self._field(mode, z + 0.5 * dt * k1, u, p, t + 0.5 * dt)
                k3 = self._field(mode, z + 0.5 * dt * k2, u, p, t + 0.5 * dt)
                k4 = self._field(mode, z + dt * k3, u, p, t + dt)
                z = z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                t += dt
        return z
