"""The solver layer: a registry of named backends. It knows nothing of the WMR."""

from .registry import REGISTRY, SolverConfig, solver_config
from .result import NORMALIZED, SolveResult
from .translate import Translation, structure_signature, translate

__all__ = [
    "NORMALIZED",
    "REGISTRY",
    "SolveResult",
    "SolverConfig",
    "Translation",
    "solver_config",
    "structure_signature",
    "translate",
]
