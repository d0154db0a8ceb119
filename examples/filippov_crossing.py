"""Crossing a discontinuity: a drift that switches on where the state changes sign.

A Filippov system with one switching function ``c(x) = x``: the state moves from
``x(0) = -1`` to ``x(T) = 1`` against no drift on the left of 0 and with a drift of 2 on
the right; the control pays for the difference::

    dx/dt = u       (regime "left",  x < 0)
    dx/dt = 2 + u   (regime "right", x > 0)
    minimize  integral_0^T u^2 dt,   x(0) = -1,  x(T) = 1,  T = 16/15

Both fields point the same way at ``x = 0`` (no sliding): the optimal trajectory crosses
once, at a time ``tau`` the optimizer must find.

Notes
-----
The optimum, derived by hand: on each side the control is constant (the costate is,
between switches), so the state moves with a constant speed ``v1`` on the left and ``v2``
on the right: ``tau = 1 / v1`` and ``T - tau = 1 / v2``. The Hamiltonian
``H = u^2 + lam f`` with ``u = -lam / 2`` is ``-u^2 - 2 u f_r``, continuous at the free
switch time: ``v1^2 - 0^2 = v2^2 - 2^2``. With ``T = 16/15`` the solution is ``v1 = 3/2``,
``v2 = 5/2``:

* the switch (crossing of ``x = 0``): ``tau = 2/3``;
* value: ``J* = (3/2)^2 (2/3) + (1/2)^2 (2/5) = 1.6``.

(``J(v2) = 1 / (T - 1/v2) + (v2 - 2)^2 / v2`` is 1.605 at ``v2 = 2.4`` and 1.6045 at 2.6:
the stationary point is the minimum.)

Tolerance. The smoothing formulation on a fixed grid is first-order accurate in the
switch, and its value is biased by ``O(eps)`` (below ``J*``: the blended field helps). Its
continuation must stop at a width not far below the step ``h * |dx/dt|`` of the state
over an interval: sharper, the step of the field falls inside one interval, its slope
``1 / eps`` makes the NLP stiff, and IPOPT stalls in a worse point (N = 100 with eps =
1e-3: J = 1.789). So ``eps`` goes down to 3e-3 on N = 400 (h = 2.7e-3): J = 1.5973,
within ``rtol = 3e-3`` of ``J*``, and the crossing at t = 0.6654 (2e-3 from ``tau``, about
one interval). This is the limit that finite elements with switch detection [2]_ remove.

References
----------
.. [1] A. F. Filippov, "Differential Equations with Discontinuous Righthand Sides",
   Kluwer, 1988.
.. [2] A. Nurkanovic, M. Sperl, S. Albrecht, M. Diehl, "Finite elements with switch
   detection for direct optimal control of nonsmooth systems", Numerische Mathematik
   156, 2024 (the crossing of a discontinuity at a free switch time, and why a fixed
   grid with a smoothed field is only first-order accurate in it).
"""

from wmr_ocp.switched import Mode, Regimes, SwitchedOCP

DRIFT = 2.0


def vector_field(m, k, t, z, u, regime):
    return [(DRIFT if regime == "right" else 0.0) + u["u"]]


def problem() -> SwitchedOCP:
    """The crossing problem, with a hard target."""
    return SwitchedOCP(
        states=("x",),
        modes=(Mode("drive", {"u": (-10.0, 10.0)}),),
        vector_field=vector_field,
        running_cost=lambda m, k, t, z, u: u["u"] ** 2,
        z0=(-1.0,),
        T=16.0 / 15.0,
        target=(1.0,),
        terminal="hard",
        regimes=Regimes(
            functions=("c",),
            switching=lambda m, z: [z["x"]],
            signs={"right": (1,), "left": (-1,)},
            eps=(1e-1, 3e-2, 1e-2, 3e-3),
        ),
    )


META = {
    "name": "Crossing a discontinuity (Filippov)",
    "N": 400,
    "scheme": "midpoint",
    "published": {"relaxed": 1.6, "integer": None},
    "rtol": 3e-3,
    "source": "derived by hand (constant speeds, continuous Hamiltonian at the free "
    "switch): J* = 1.6, crossing at t = 2/3; see the file's docstring",
    "switch_times": [2.0 / 3.0],
}
