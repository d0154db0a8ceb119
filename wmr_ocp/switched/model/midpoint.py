"""The paper's midpoint rule (32) as a registered Pyomo transformation.

``TransformationFactory('wmr_ocp.midpoint').apply_to(m, wrt=m.t, nfe=N)`` discretizes a
model of :func:`~wmr_ocp.switched.model.builder.build_model` on ``N`` equal intervals so
that the NLP is exactly (32)-(33):

    z_j - z_{j-1} = h * sum_k alpha_kj f_k((z_{j-1} + z_j) / 2, u_kj)

with the running cost integrated by the midpoint rule. Pyomo's Gauss-Legendre collocation
with one point gives the same rule, but with a state variable at every midpoint and its
continuity equations, an NLP with twice the states (kept as scheme ``legendre1`` for
comparison). Here the grid comes from Pyomo's backward finite differences, and the
builder's collocation state ``m.zc`` is pointed at the interval's midpoint average.
"""

from __future__ import annotations

import itertools

import pyomo.environ as pyo
from pyomo.common.config import ConfigBlock, ConfigValue, PositiveInt
from pyomo.core.base.transformation import Transformation, TransformationFactory

from wmr_ocp.switched.model.builder import retime


@TransformationFactory.register(
    "wmr_ocp.midpoint", doc="Implicit midpoint rule (32) of Yunt et al. on a uniform grid"
)
class MidpointTransformation(Transformation):
    """Discretize a switched-OCP model with the implicit midpoint rule.

    Its options (:attr:`CONFIG`, checked as Pyomo DAE's transformations check theirs; an
    unknown option is an error): ``nfe``, the number of intervals; ``wrt``, the
    ``ContinuousSet`` (the model's ``t`` by default).
    """

    CONFIG = ConfigBlock("wmr_ocp.midpoint")
    CONFIG.declare(
        "nfe",
        ConfigValue(
            default=None,
            domain=PositiveInt,
            description="The number of intervals",
            doc="The number of equal intervals of the grid (required).",
        ),
    )
    CONFIG.declare(
        "wrt",
        ConfigValue(
            default=None,
            description="The ContinuousSet to discretize",
            doc="The model's time set (``m.t`` of the builder when not given).",
        ),
    )

    def _apply_to(self, model, **kwds):
        config = self.CONFIG(kwds)
        if config.nfe is None:
            raise ValueError("wmr_ocp.midpoint needs nfe, the number of intervals (nfe=N)")
        wrt = model.t if config.wrt is None else config.wrt
        nfe = int(config.nfe)
        pyo.TransformationFactory("dae.finite_difference").apply_to(
            model, wrt=wrt, nfe=nfe, scheme="BACKWARD"
        )
        times = list(wrt)
        # interval_on[t] = 0 switches an interval off (it keeps the state and costs nothing):
        # a shrinking MPC horizon is then a change of Params, not of the model.
        model.interval_on = pyo.Param(times[1:], initialize=1.0, mutable=True)
        model.dz_disc_eq.deactivate()  # dz is replaced by the difference quotient below
        # The exact step: the points are t_0 + j h, but their differences are off by a
        # rounding error that varies from interval to interval.
        h = (times[-1] - times[0]) / nfe
        for prev, t in itertools.pairwise(times):
            for s in model.S:
                model.zc[s, t].set_value(0.5 * (model.z[s, prev] + model.z[s, t]))
                model.ode[s, t].set_value(
                    model.z[s, t] - model.z[s, prev] - h * model.interval_on[t] * model.rhs[s, t]
                    == 0
                )
                model.defect[s, t].set_value(
                    (model.z[s, t] - model.z[s, prev]) / h - model.rhs[s, t]
                )
        # The fields and costs are evaluated at the midpoint state, so at the midpoint
        # time too (a declaration that indexes its components by t keeps the labels).
        midpoints = {t: prev + 0.5 * h for prev, t in itertools.pairwise(times)}
        retimed = retime(model, midpoints)
        wrt.get_discretization_info()["switched_field_time"] = "midpoint" if retimed else "point"
