"""The solver layer: a registry of named backends, one :class:`Backend` interface.

A solver is chosen by its registry name or a ``solvers_cfg/*.toml`` file
(:func:`solver_config`); :meth:`SolverConfig.backend` makes the backend. The CasADi
backends translate a Pyomo model to CasADi once per structure (:mod:`~.translate`,
:mod:`~.exprdag`, the disk :mod:`~.cache`) and reuse it across changes of Params, bounds
and fixed values; the .nl, SCIP and MindtPy backends go through Pyomo's interfaces. This
layer imports only the model layer's facts, never a particular system.
"""

from wmr_ocp.switched.backends.protocol import Backend, Multipliers, Stateless
from wmr_ocp.switched.backends.registry import (
    BOUND_KIND,
    MINLP_SOLVERS,
    REGISTRY,
    TIME_LIMIT_OPTION,
    SolverConfig,
    solver_config,
)
from wmr_ocp.switched.backends.result import NORMALIZED, SUCCESS, SolveResult, row_failed
from wmr_ocp.switched.backends.translate import Translation, structure_signature, translate

__all__ = [
    "BOUND_KIND",
    "MINLP_SOLVERS",
    "NORMALIZED",
    "REGISTRY",
    "SUCCESS",
    "TIME_LIMIT_OPTION",
    "Backend",
    "Multipliers",
    "SolveResult",
    "SolverConfig",
    "Stateless",
    "Translation",
    "row_failed",
    "solver_config",
    "structure_signature",
    "translate",
]
