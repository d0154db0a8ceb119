"""Switched optimal control by embedding, for any switched system: the front door.

Everything the tutorial uses comes from here::

    from wmr_ocp.switched import (
        Mode, SwitchedOCP, build_model, discretize, initialize_linear,  # declare, discretize
        solver_config, solve,                                           # solve
        Solution,                                                       # read the result
        VectorFieldPlant, run_closed_loop,                              # closed loop
        Regimes, FilippovPlant,                        # autonomous regimes, their plant
    )

The package is grouped by role, and imports run one way (``tests/test_layers.py``):
``model`` (declaration, builder, discretization) <- ``results`` (the solution object,
figures) <- ``backends`` (solver registry, translation to CasADi, the solvers) <- ``solving``
(start strategies, continuation, rounding, CIA, switching times) <- ``loop`` (the closed
loop, its step policies, plants) <- ``study`` and ``files`` (studies; problem files and
their commands). Nothing in it imports a particular system.
"""

from wmr_ocp.switched.backends import (
    MINLP_SOLVERS,
    REGISTRY,
    Backend,
    SolverConfig,
    SolveResult,
    solver_config,
)
from wmr_ocp.switched.files import ProblemFile, load_problem
from wmr_ocp.switched.loop import (
    POLICIES,
    ClosedLoop,
    ClosedLoopRun,
    FilippovPlant,
    Plant,
    StepPolicy,
    VectorFieldPlant,
    make_policy,
    run_closed_loop,
)
from wmr_ocp.switched.model import (
    MODE_DOMAINS,
    SCHEMES,
    Discretization,
    Mode,
    Regimes,
    SwitchedOCP,
    build_model,
    discretization,
    discretize,
    initialize_linear,
    max_defect,
    set_formulation,
    set_mode_domain,
)
from wmr_ocp.switched.results import Solution, plot_solution
from wmr_ocp.switched.results.regimes import regime_switches, regimes_summary
from wmr_ocp.switched.solving import (
    DEFAULT_PENALTY_WEIGHTS,
    DEFAULT_START,
    StartOutcome,
    StartRecord,
    StartStrategy,
    duty_cycle_pieces,
    parse_start,
    round_and_resolve,
    solve,
    solve_formulation,
    sum_up_rounding,
)
from wmr_ocp.switched.solving.cia import CIAConstraints, CIAResult, cia
from wmr_ocp.switched.solving.switching import STOResult, optimize_switching_times

__all__ = [
    "DEFAULT_PENALTY_WEIGHTS",
    "DEFAULT_START",
    "MINLP_SOLVERS",
    "MODE_DOMAINS",
    "POLICIES",
    "REGISTRY",
    "SCHEMES",
    "Backend",
    "CIAConstraints",
    "CIAResult",
    "ClosedLoop",
    "ClosedLoopRun",
    "Discretization",
    "FilippovPlant",
    "Mode",
    "Plant",
    "ProblemFile",
    "Regimes",
    "STOResult",
    "Solution",
    "SolveResult",
    "SolverConfig",
    "StartOutcome",
    "StartRecord",
    "StartStrategy",
    "StepPolicy",
    "SwitchedOCP",
    "VectorFieldPlant",
    "build_model",
    "cia",
    "discretization",
    "discretize",
    "duty_cycle_pieces",
    "initialize_linear",
    "load_problem",
    "make_policy",
    "max_defect",
    "optimize_switching_times",
    "parse_start",
    "plot_solution",
    "regime_switches",
    "regimes_summary",
    "round_and_resolve",
    "run_closed_loop",
    "set_formulation",
    "set_mode_domain",
    "solve",
    "solve_formulation",
    "solver_config",
    "sum_up_rounding",
]
