"""Solving a discretized switched problem, and switched schedules from its solution.

* :func:`solve`: the one solve, with a start strategy (:mod:`~.starts`), on any backend;
  it returns a :class:`StartOutcome`;
* :mod:`~.continuation`: one formulation solved (hard state equations, or the penalty
  continuation (26)-(27));
* :mod:`~.rounding` and :mod:`~.resolve`: sum-up rounding, the duty cycle, a rounded
  schedule with the rest solved again;
* :mod:`~.cia`: combinatorial integral approximation (switch limits, dwell times);
* :mod:`~.switching`: switching-time optimization of a fixed mode sequence.
"""

from wmr_ocp.switched.solving.continuation import DEFAULT_PENALTY_WEIGHTS, solve_formulation
from wmr_ocp.switched.solving.resolve import round_and_resolve, unfix_modes
from wmr_ocp.switched.solving.rounding import RunningRounding, duty_cycle_pieces, sum_up_rounding
from wmr_ocp.switched.solving.starts import (
    DEFAULT_START,
    START_KINDS,
    StartOutcome,
    StartRecord,
    StartStrategy,
    parse_start,
    solve,
)

__all__ = [
    "DEFAULT_PENALTY_WEIGHTS",
    "DEFAULT_START",
    "START_KINDS",
    "RunningRounding",
    "StartOutcome",
    "StartRecord",
    "StartStrategy",
    "duty_cycle_pieces",
    "parse_start",
    "round_and_resolve",
    "solve",
    "solve_formulation",
    "sum_up_rounding",
    "unfix_modes",
]
