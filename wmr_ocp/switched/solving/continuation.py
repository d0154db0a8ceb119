"""One formulation of a discretized embedded problem solved: the hard state equations, or
the quadratic penalty continuation (26)-(27)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence

import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.model import set_formulation

DEFAULT_PENALTY_WEIGHTS: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 10000.0)
"""The penalty weights ``c4`` of the continuation (26)-(27), one solve each, in order."""


def check_penalty_weights(formulation: str, penalty_weights) -> tuple[float, ...]:
    """The continuation's weights as a tuple of numbers.

    Raises
    ------
    WmrOcpError
        For the penalty formulation with no weight, or a weight that is not a finite
        number > 0 (the continuation would have no stage to return).
    """
    try:
        weights = tuple(penalty_weights)
    except TypeError:
        weights = None
    ok = weights is not None and all(
        isinstance(w, numbers.Real) and not isinstance(w, bool) and 0 < w < math.inf
        for w in weights
    )
    if not ok or (formulation == "penalty" and not weights):
        raise WmrOcpError(
            "penalty_weights must be a non-empty sequence of finite numbers > 0 (one "
            f"continuation stage each), got {penalty_weights!r}"
        )
    return weights


def solve_formulation(
    m: pyo.ConcreteModel,
    backend: Backend,
    formulation: str = "hard",
    penalty_weights: Sequence[float] = DEFAULT_PENALTY_WEIGHTS,
    on_stage: Callable[[int, float, SolveResult], None] | None = None,
) -> tuple[SolveResult, list[SolveResult]]:
    """Solve a discretized model once from its current point, in one formulation.

    ``formulation="hard"`` solves once with the state equations as constraints;
    ``"penalty"`` runs the continuation: one solve per weight, each started from the
    previous solution. ``m.penalty_weight`` is a mutable Param, so the stages re-use one
    translation (a rescaling, not a rebuild). The start strategies
    (:func:`~wmr_ocp.switched.solving.solve`) call this once per start.

    Returns
    -------
    (last, stages)
        The last stage's result (its ``wall_time_s`` and ``iterations`` summed over the
        stages) and every stage's own result.
    """
    set_formulation(m, formulation)
    schedule = (
        [None]
        if formulation == "hard"
        else list(check_penalty_weights(formulation, penalty_weights))
    )
    stages: list[SolveResult] = []
    for k, weight in enumerate(schedule):
        if weight is not None:
            m.penalty_weight.set_value(float(weight))
        res = backend.solve(m)
        stages.append(res)
        if on_stage is not None:
            on_stage(k, weight, res)
        if res.normalized == "error":
            break  # nothing sensible to continue from
    last = stages[-1]
    if len(stages) > 1:
        total = SolveResult(**{**last.__dict__})
        total.wall_time_s = sum(s.wall_time_s for s in stages)
        total.translate_s = sum(s.translate_s for s in stages)
        total.compile_s = sum(s.compile_s for s in stages)
        total.solve_s = sum(s.solve_s for s in stages)
        its = [s.iterations for s in stages if s.iterations is not None]
        total.iterations = sum(its) if its else None
        last = total
    return last, stages
