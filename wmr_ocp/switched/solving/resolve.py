"""A switched schedule of a solved model: its weights rounded, the rest solved again."""

from __future__ import annotations

import numpy as np

from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.model import discretization
from wmr_ocp.switched.results.solution import Solution, count_switches
from wmr_ocp.switched.solving.continuation import solve_formulation
from wmr_ocp.switched.solving.rounding import sum_up_rounding


def round_and_resolve(
    m, backend: Backend, formulation: str = "hard", penalty_weights=(1.0,)
) -> tuple[SolveResult, int, int]:
    """Sum-up rounding of a solved model's mode weights, fixed on every point of each
    interval, then whatever is left free solved again (the continuous controls; with
    none, the state equations alone: a simulation of the schedule).

    Returns
    -------
    (result, moved, switches)
        The re-solve, how many weights the rounding moved, and the switches of the
        rounded schedule (:func:`~wmr_ocp.switched.results.count_switches`).
    """
    sol = Solution.from_model(m)
    omega = sum_up_rounding(sol.alpha, np.diff(sol.t))
    for j, (_, _, pts) in enumerate(discretization(m).elements):
        for t in pts:
            for i, k in enumerate(m.K):
                m.alpha[k, t].fix(float(omega[j, i]))
    res, _ = solve_formulation(m, backend, formulation, penalty_weights)
    moved = int(np.sum(np.abs(omega - sol.alpha) > 1e-3))
    return res, moved, count_switches(omega)


def unfix_modes(m) -> None:
    """Free the mode weights again (after :func:`round_and_resolve`)."""
    for v in m.alpha.values():
        v.unfix()
