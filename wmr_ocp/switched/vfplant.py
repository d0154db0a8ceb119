"""A plant that integrates a declaration's own vector field.

For a switched problem without a simulator of its own, the closed loop needs something
to run the plan on: :class:`VectorFieldPlant` integrates ``dz/dt = f_k(z, u_k)`` of the
active mode ``k`` exactly as declared (adaptive Runge-Kutta, ``scipy.integrate.solve_ivp``),
one piece of the schedule after the other. It is also the check of a rounded schedule:
the switched trajectory of a sum-up-rounded plan, without the discretization's error.

The vector field is read from the Pyomo expressions of the declaration (the builder's
``m.f[mode, state, t]`` at one time point), translated once into a CasADi function of
the state, the mode's controls and the model's Params. So the vector field must not
depend on the time index itself (an autonomous system), which holds for the builder's
declarations unless ``vector_field`` reads ``t``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pyomo.environ as pyo
from scipy.integrate import solve_ivp

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.discretize import discretize
from wmr_ocp.switched.problem import SwitchedOCP, build_model
from wmr_ocp.switched.solvers.exprdag import ExprGraph


class VectorFieldPlant:
    """Integrates a declaration's vector field under a schedule of modes and controls.

    Parameters
    ----------
    ocp
        The declaration.
    z0
        Initial state (the declaration's by default).
    rtol, atol
        Tolerances of the integration.
    sample_dt
        Spacing of the recorded samples (the pieces' ends are always recorded).
    """

    def __init__(
        self,
        ocp: SwitchedOCP,
        z0=None,
        rtol: float = 1e-9,
        atol: float = 1e-10,
        sample_dt: float = 0.01,
    ) -> None:
        m = build_model(ocp)
        discretize(m, 1, "backward_euler")  # z itself is the evaluation state here
        t1 = m.t.last()
        self._f, self._controls = {}, {}
        graph = ExprGraph()
        z_ids = [graph.add(m.z[s, t1]) for s in m.S]
        parts = {}  # mode -> (ids of its controls, ids of its vector field)
        for k in m.K:
            cs = [c for kk, c in m.KU if kk == k]
            u_ids = [graph.add(m.u[k, c, t1]) for c in cs]
            parts[k] = (u_ids, [graph.add(m.f[k, s, t1]) for s in m.S])
            self._controls[k] = cs
        x = ca.SX.sym("x", len(graph.variables))
        p = ca.SX.sym("p", len(graph.parameters))
        # The states and controls are entries of x (or of p, if fixed): the inputs below.
        values = graph.build(x, p, z_ids + [i for u, f in parts.values() for i in u + f])
        z, at = values[: len(z_ids)], len(z_ids)
        for k, (u_ids, f_ids) in parts.items():
            u = values[at : at + len(u_ids)] if u_ids else ca.SX(0, 1)
            at += len(u_ids)
            self._f[k] = ca.Function(f"f_{k}", [z, u, p], [values[at : at + len(f_ids)]])
            at += len(f_ids)
        self._p = np.array([pyo.value(q) for q in graph.parameters], dtype=float)
        self.states = tuple(m.S)
        self.modes = tuple(m.K)
        self.rtol, self.atol, self.sample_dt = rtol, atol, sample_dt
        self.t = 0.0
        self.z = np.array(ocp.z0 if z0 is None else z0, dtype=float)
        if self.z.shape != (len(self.states),):
            raise WmrOcpError(f"z0 needs {len(self.states)} entries, got {self.z.shape}")
        self._t = [0.0]
        self._z = [self.z.copy()]
        self._mode: list[str | None] = [None]

    def state(self) -> np.ndarray:
        """The current state, in the declaration's order."""
        return self.z.copy()

    def apply(self, pieces) -> None:
        """Run ``(mode, t0, t1, {control: value})`` pieces one after the other."""
        for mode, t0, t1, controls in pieces:
            if mode not in self._f:
                raise WmrOcpError(f"unknown mode {mode!r}; modes: {', '.join(self.modes)}")
            # The loop's pieces end on the exact grid, so a piece starts where the last
            # ended; the tolerance is relative to the piece (horizons of any scale).
            if not t1 > t0 or abs(t0 - self.t) > 1e-9 * (t1 - t0):
                raise WmrOcpError(f"piece [{t0}, {t1}] does not start at the plant's t = {self.t}")
            u = np.array([controls.get(c, 0.0) for c in self._controls[mode]], dtype=float)
            f = self._f[mode]

            def rhs(_t, y, f=f, u=u):
                return np.asarray(f(y, u, self._p)).ravel()

            n = max(1, int(np.ceil((t1 - t0) / self.sample_dt)))
            grid = np.linspace(t0, t1, n + 1)
            sol = solve_ivp(rhs, (t0, t1), self.z, t_eval=grid, rtol=self.rtol, atol=self.atol)
            if not sol.success:
                raise WmrOcpError(
                    f"integration of mode {mode} on [{t0}, {t1}] failed: {sol.message}"
                )
            self._t += sol.t[1:].tolist()
            self._z += [y for y in sol.y.T[1:]]
            self._mode += [mode] * (len(sol.t) - 1)
            self.t, self.z = float(t1), sol.y[:, -1].copy()

    def frame(self):
        """The samples so far: ``t``, the states, and the mode of the piece each ends."""
        import pandas as pd

        df = pd.DataFrame(np.array(self._z), columns=list(self.states))
        df.insert(0, "t", self._t)
        df["mode"] = self._mode
        return df
