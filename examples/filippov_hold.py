"""Two controlled modes and two autonomous regimes: hold a state beside a sliding surface.

Mode ``go`` moves the state right at unit speed everywhere; mode ``back`` follows the
drift ``-sign(x)``, which pushes the state onto the surface ``x = 0`` from both sides (a
Filippov system with one switching function ``c(x) = x``). Neither mode has a continuous
control; the mode weights are the only decision::

    go:    dx/dt = 1               (both regimes)
    back:  dx/dt = -1 if x > 0,  +1 if x < 0
    minimize  integral_0^3 (x - 0.5)^2 dt,   x(0) = -1

Notes
-----
The optimum, derived by hand: in the left regime both modes move right at unit speed,
and in the right regime the embedded field ``alpha_go - alpha_back`` lies in [-1, 1], so
no trajectory is above ``x = t - 1``. The state thus reaches 0.5 at best at ``t = 1.5``,
crossing the surface (into the right regime) at ``t = 1``, and then stays at 0.5 with
``alpha_go = alpha_back = 1/2`` (a singular arc, which a switched schedule approaches by
chattering between the two modes). Since ``(x - 0.5)^2 >= (t - 1.5)^2`` on ``[0, 1.5]``
for every trajectory, this is the minimum:

* value: ``J* = int_0^1.5 (t - 1.5)^2 dt = 1.5^3 / 3 = 1.125`` (relaxed; the switched
  problem's infimum, not attained);
* the regime switch (a crossing of ``x = 0``): ``t = 1``.

Tolerance. The midpoint rule on N = 100 (h = 0.03) with the smoothing formulation (eps
down to 1e-3): the value within ``rtol = 1e-3``, the crossing within an interval.

References
----------
.. [1] A. F. Filippov, "Differential Equations with Discontinuous Righthand Sides",
   Kluwer, 1988.
.. [2] S. Sager, "Numerical methods for mixed-integer optimal control problems", PhD
   thesis, Universitaet Heidelberg, 2005 (the relaxation of controlled modes and its
   singular arcs, approached by chattering schedules).
"""

from wmr_ocp.switched import Mode, Regimes, SwitchedOCP

SPEED = 1.0


def declaration(speed: float) -> SwitchedOCP:
    """The problem with the speed ``speed`` of mode ``go`` (1 for the controller)."""

    def vector_field(m, k, t, z, u, regime):
        if k == "go":
            return [speed]
        return [-1.0 if regime == "right" else 1.0]

    return SwitchedOCP(
        states=("x",),
        modes=(Mode("go"), Mode("back")),
        vector_field=vector_field,
        running_cost=lambda m, k, t, z, u: 0.0,
        path_cost=lambda m, t, z: (z["x"] - 0.5) ** 2,
        z0=(-1.0,),
        T=3.0,
        target=(None,),
        regimes=Regimes(
            functions=("c",),
            switching=lambda m, z: [z["x"]],
            signs={"right": (1,), "left": (-1,)},
        ),
    )


def problem() -> SwitchedOCP:
    """The controller's problem."""
    return declaration(SPEED)


def plant_problem() -> SwitchedOCP:
    """The closed loop's plant: mode ``go`` 20 % faster than the controller thinks."""
    return declaration(1.2 * SPEED)


META = {
    "name": "Two modes beside a sliding surface (Filippov)",
    "N": 100,
    "scheme": "midpoint",
    "published": {"relaxed": 1.125, "integer": None},
    "rtol": 1e-3,
    "source": "derived by hand (x <= t - 1 for every trajectory): J* = 1.5^3 / 3, the "
    "crossing of x = 0 at t = 1; see the file's docstring",
    "switch_times": [1.0],
}
