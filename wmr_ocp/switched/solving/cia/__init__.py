"""Combinatorial integral approximation (CIA): the best binary schedule for relaxed weights.

Sum-up rounding (:func:`~wmr_ocp.switched.solving.rounding.sum_up_rounding`) turns the relaxed mode
weights ``alpha`` of an embedded solution into one active mode per interval, greedily. CIA
(Sager, Jung, Kirches 2011; Jung's thesis 2013; Bürger et al.'s pycombina 2020) asks for
the schedule ``w`` that is closest to ``alpha`` in the integrated sense,

    minimize  max_j max_k | sum_{i <= j} (alpha_ik - w_ik) h_i |        (the deviation)

over all schedules with one active mode per interval, under combinatorial constraints that
SUR cannot respect (:class:`CIAConstraints`): at most so many switches in all, at most so
many switches into each mode, a minimum dwell (up) time per mode, forbidden transitions,
modes not allowed on some intervals, and the mode active before the horizon. Since the
states of the switched system differ from those of the relaxed one by at most a constant
times the deviation (the approximation theorem behind SUR and CIA), the smallest deviation
under the constraints gives the closest switched trajectory that the constraints allow.

Two exact solvers, with the same constraints and the same result (:class:`CIAResult`):

* :func:`cia_bnb`, a depth-first branch and bound in the manner of pycombina's CombinaBnB:
  a partial schedule's lower bound is its current maximum deviation, children are visited
  best bound first, a node is pruned when its bound reaches the incumbent, and the
  incumbent comes first from a heuristic that respects the constraints
  (:func:`heuristic_schedule`). Two rules of its own make it work on long grids: a partial
  schedule that cannot switch any more is completed at once (the rest of its deviation
  is read from suffix extremes of the accumulated weights), and a partial schedule is
  dropped when another one reached the same accumulated deviation, on the same interval,
  in the same mode and dwell state, with no more switches and no larger bound
  (dominance; this is what keeps the tree polynomial on a uniform grid);
* :func:`cia_milp`, the mixed-integer linear program, solved by HiGHS.

Both stop at a time limit (and a node limit) and report the best bound and the gap.
:func:`evaluate_schedule` and :func:`schedule_violations` judge any schedule.
:class:`RunningCIA` rounds a closed loop's weights one interval at a time under a switch
budget for the run.

Conventions
-----------
* A schedule is an ``(N, K)`` array with one 1 per row (as sum-up rounding returns), or
  ``(N,)`` mode indices; a *stage* is a maximal run of intervals in one mode, and a
  *switch* is a change of mode between consecutive intervals (the count of
  :func:`~wmr_ocp.switched.results.solution.count_switches`), plus one at the first interval if the
  mode before the horizon (``initial_mode``) is given and differs.
* The minimum dwell time of a mode binds every stage of it but the first and the last:
  the first may have begun before the horizon (unless ``initial_mode`` is given and
  differs from it: then it begins at ``t_0`` and is bound too), and the horizon cuts the
  last. A bound stage lasts at least the dwell time, in whole intervals (pycombina's MILP
  counts the intervals whose start lies within the dwell time, which can be one interval
  short of it).
"""

from __future__ import annotations

import inspect

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.solving.cia.bnb import cia_bnb
from wmr_ocp.switched.solving.cia.heuristic import heuristic_schedule
from wmr_ocp.switched.solving.cia.milp import cia_milp
from wmr_ocp.switched.solving.cia.model import (
    STATUSES,
    WEIGHT_TOL,
    CIAConstraints,
    CIAResult,
    as_indices,
    evaluate_schedule,
    one_hot,
    stages,
)
from wmr_ocp.switched.solving.cia.rules import schedule_violations
from wmr_ocp.switched.solving.cia.running import RunningCIA


def cia(
    alpha,
    h,
    constraints: CIAConstraints | None = None,
    method: str = "bnb",
    time_limit: float = 60.0,
    **options,
) -> CIAResult:
    """Combinatorial integral approximation with ``method`` ``"bnb"`` (:func:`cia_bnb`)
    or ``"milp"`` (:func:`cia_milp`); ``options`` go to the solver."""
    solvers = {"bnb": cia_bnb, "milp": cia_milp}
    if method not in solvers:
        raise WmrOcpError(f"unknown CIA method {method!r}; allowed: 'bnb', 'milp'")
    # An option of the other method (or a typo) is said by name, not as a TypeError.
    known = [p for p in inspect.signature(solvers[method]).parameters][4:]
    if unknown := sorted(set(options) - set(known)):
        raise WmrOcpError(
            f"cia(method={method!r}): unknown option {unknown[0]!r}; allowed: {', '.join(known)}"
        )
    return solvers[method](alpha, h, constraints, time_limit=time_limit, **options)


__all__ = [
    "STATUSES",
    "WEIGHT_TOL",
    "CIAConstraints",
    "CIAResult",
    "RunningCIA",
    "as_indices",
    "cia",
    "cia_bnb",
    "cia_milp",
    "evaluate_schedule",
    "heuristic_schedule",
    "one_hot",
    "schedule_violations",
    "stages",
]
