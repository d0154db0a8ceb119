"""One formulation of a discretized embedded problem solved: the hard state equations, or
the quadratic penalty continuation (26)-(27)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import pyomo.environ as pyo

from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.model import set_formulation

DEFAULT_PENALTY_WEIGHTS: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 10000.0)
"""The penalty weights ``c4`` of the continuation (26)-(27), one solve each, in order."""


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
    schedule = [None] if formulation == "hard" else list(penalty_weights)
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
