"""A declaration's regimes as CasADi functions: each mode's field per regime, and the
switching functions with their gradient, for the exact plant
(:class:`~wmr_ocp.switched.loop.filippov.FilippovPlant`).

The builder blends the regimes' fields by a smooth step; the plant needs each one alone.
The user's ``vector_field`` is called once more per mode and regime, and
``regimes.switching`` once, on the check grid's last point, and translated
with the same expression graph as the solvers' translation. A field that reads ``t`` is
evaluated at the plant's own time, as :mod:`~wmr_ocp.switched.loop.vftranslate` does for
a plant without regimes (and by its functions): called with ``t`` a mutable Param,
checked against the values at the points of a small grid; one that depends on ``t`` in a
way a Param cannot stand for is refused in one line.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.loop.vftranslate import check_model, timed_functions
from wmr_ocp.switched.model import SwitchedOCP
from wmr_ocp.switched.model.usercode import switching_values, vector_field_values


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
    t_at : int or None
        The entry of ``p`` that is the time, for fields that read it (None: none does).
    """

    fields: dict
    controls: dict
    switching: ca.Function
    gradient: ca.Function
    p: np.ndarray
    t_at: int | None = None

    def params(self, t: float) -> np.ndarray:
        """The Params' values with the time at ``t``."""
        if self.t_at is not None:
            self.p[self.t_at] = t
        return self.p


def translate_regimes(ocp: SwitchedOCP) -> RegimeFunctions:
    """The fields per mode and regime, and the switching functions, as CasADi functions.

    Raises
    ------
    WmrOcpError
        For a declaration without regimes.
    UserCodeError
        For a field that changes with ``t`` in a way the plant cannot evaluate at its own
        time, or the errors of the user's functions.
    """
    reg = ocp.regimes
    if reg is None:
        raise WmrOcpError("the exact plant of regimes needs a declaration with regimes")
    m = check_model(ocp)

    def entry(k, r):
        def at_time(t, z, u):
            return vector_field_values(ocp, m, k, t, z, u, "on the exact plant", regime=r)

        def at_param(z, u):
            return vector_field_values(
                ocp, m, k, m.t_plant, z, u, f"mode {k!r} with t a Pyomo Param", regime=r
            )

        return k, f"mode {k!r} in regime {r!r}", at_time, at_param

    def switching(z):
        # The switching functions do not take t: one translation serves every time.
        return {"c": switching_values(reg, m, z, "on the exact plant")}

    fields, controls, p, t_at, extra, _ = timed_functions(
        ocp, m, {(k, r): entry(k, r) for k in m.K for r in m.R}, switching
    )
    c_fn = extra["c"]
    zs = ca.SX.sym("z", len(ocp.states))
    ps = ca.SX.sym("p", p.size)
    gradient = ca.Function("dc", [zs, ps], [ca.jacobian(c_fn(zs, ps), zs)])
    return RegimeFunctions(fields, controls, c_fn, gradient, p, t_at)
