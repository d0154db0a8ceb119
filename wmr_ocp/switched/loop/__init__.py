"""The closed loop: shrinking-horizon (or receding-window) MPC of any switched problem.

* :class:`ClosedLoop` (:mod:`~.closed_loop`) with :meth:`~ClosedLoop.step`, and
  :func:`run_closed_loop` that runs it whole;
* step policies (:mod:`~.policies`): ``converged``, ``budget``, ``rti``, made by
  :func:`make_policy`, each with its backends, multiplier hand-over and rescue;
* plants (:mod:`~.plants`): the :class:`Plant` interface and :class:`VectorFieldPlant`;
  the exact plant of a declaration's regimes, :class:`FilippovPlant` (:mod:`~.filippov`);
* the run's files as it goes (:mod:`~.logs`).
"""

from wmr_ocp.switched.loop.closed_loop import (
    DELAYS,
    REALIZATIONS,
    ClosedLoop,
    ClosedLoopRun,
    interval_plan,
    run_closed_loop,
)
from wmr_ocp.switched.loop.filippov import FilippovPlant
from wmr_ocp.switched.loop.logs import BASE_COLUMNS, RunLog, step_columns, step_frame
from wmr_ocp.switched.loop.plants import Plant, VectorFieldPlant
from wmr_ocp.switched.loop.policies import (
    BUDGET_OPTIONS,
    ITERATION_BUDGET_S,
    POLICIES,
    REPLAN_ITERATIONS,
    REPLAN_STEPS,
    REPLAN_VIOLATION,
    RTI_OPTIONS,
    STEP_SOLVES,
    WARM_STEP_OPTIONS,
    StepPolicy,
    StepSolve,
    check_policy,
    default_policy,
    make_policy,
)

__all__ = [
    "BASE_COLUMNS",
    "BUDGET_OPTIONS",
    "DELAYS",
    "ITERATION_BUDGET_S",
    "POLICIES",
    "REALIZATIONS",
    "REPLAN_ITERATIONS",
    "REPLAN_STEPS",
    "REPLAN_VIOLATION",
    "RTI_OPTIONS",
    "STEP_SOLVES",
    "WARM_STEP_OPTIONS",
    "ClosedLoop",
    "ClosedLoopRun",
    "FilippovPlant",
    "Plant",
    "RunLog",
    "StepPolicy",
    "StepSolve",
    "VectorFieldPlant",
    "check_policy",
    "default_policy",
    "interval_plan",
    "make_policy",
    "run_closed_loop",
    "step_columns",
    "step_frame",
]
