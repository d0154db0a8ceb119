"""Sliding mode: reach a discontinuity surface and slide on it at no cost.

A Filippov system in Stewart's form with one switching function ``c(x) = x`` and two
regimes: the drift ``-sign(x)`` pushes the state onto ``x = 0`` from both sides, and the
control ``u`` adds to it::

    dx/dt = -1 + u   (regime "right", x > 0)
    dx/dt = +1 + u   (regime "left",  x < 0)
    minimize  integral_0^2 x^2 + u^2 dt,   x(0) = 1

On ``x = 0`` with ``|u| < 1`` both fields point onto the surface: the solution slides on
it (Filippov's convex combination of the two fields is ``0``), where ``x = u = 0`` costs
nothing. The optimum drives ``x`` onto the surface and then slides there until ``T``.

Notes
-----
The optimum, derived by hand (Pontryagin's principle with a free arrival time ``tau``):
before the arrival, ``x > 0``, the Euler-Lagrange equation of ``x^2 + (x' + 1)^2`` is
``x'' = x``, so ``x = cosh t + B sinh t``. At ``tau`` the state reaches the surface,
``x(tau) = 0``, and the Hamiltonian ``H = x^2 - u^2 + 2u`` must equal the sliding arc's,
0: ``u(tau) = 0``, so ``x'(tau) = -1``. These give ``B = -coth(tau)`` and
``x'(tau) = -1 / sinh(tau) = -1``:

* arrival (the switch onto the surface): ``tau = asinh(1) = 0.881374``;
* value: ``int_0^tau x^2 + x'^2 dt = [x x']_0^tau = coth(tau) = sqrt(2)`` and
  ``int 2 x' + 1 dt = -2 + tau``, so ``J* = sqrt(2) - 2 + asinh(1) = 0.2955871``.

Tolerance. With the smoothing formulation (``eps`` down to 1e-3) on the midpoint rule,
N = 100 gives J = 0.295558 (relative error 1e-4, the grid's) and the arrival within one
interval (h = 0.02) of ``tau``: ``rtol = 1e-3``, switch times to ``h``.

``plant_problem()`` is the closed loop's plant with a stronger drift (1.3 instead of 1):
a mismatch the controller does not know; the plant still reaches the surface and slides.

References
----------
.. [1] A. F. Filippov, "Differential Equations with Discontinuous Righthand Sides",
   Kluwer, 1988 (the convex combination on a sliding surface).
.. [2] D. E. Stewart, "A high accuracy method for solving ODEs with discontinuous
   right-hand side", Numerische Mathematik 58, 1990, pp. 299-328 (the regimes' form).
.. [3] A. Nurkanovic, M. Diehl, "NOSNOC: A software package for numerical optimal
   control of nonsmooth systems", IEEE Control Systems Letters 6, 2022 (the smoothing
   of the regime selection as a baseline of their methods).
"""

import math

from wmr_ocp.switched import Mode, Regimes, SwitchedOCP

DRIFT = 1.0


def declaration(drift: float) -> SwitchedOCP:
    """The problem with the drift ``drift`` (1 for the controller)."""

    def vector_field(m, k, t, z, u, regime):
        return [(-drift if regime == "right" else drift) + u["u"]]

    return SwitchedOCP(
        states=("x",),
        modes=(Mode("drive", {"u": (-5.0, 5.0)}),),
        vector_field=vector_field,
        running_cost=lambda m, k, t, z, u: u["u"] ** 2,
        path_cost=lambda m, t, z: z["x"] ** 2,
        z0=(1.0,),
        T=2.0,
        target=(None,),
        regimes=Regimes(
            functions=("c",),
            switching=lambda m, z: [z["x"]],
            signs={"right": (1,), "left": (-1,)},
        ),
    )


def problem() -> SwitchedOCP:
    """The controller's problem."""
    return declaration(DRIFT)


def plant_problem() -> SwitchedOCP:
    """The closed loop's plant: a drift 30 % stronger than the controller's."""
    return declaration(1.3 * DRIFT)


META = {
    "name": "Sliding on a discontinuity (Filippov)",
    "N": 100,
    "scheme": "midpoint",
    "published": {"relaxed": math.sqrt(2.0) - 2.0 + math.asinh(1.0), "integer": None},
    "rtol": 1e-3,
    "source": "derived by hand (Pontryagin, free arrival time): J* = sqrt(2) - 2 + "
    "asinh(1), arrival on the surface at asinh(1); see the file's docstring",
    "switch_times": [math.asinh(1.0)],
}
