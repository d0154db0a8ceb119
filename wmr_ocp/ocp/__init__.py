"""Switched optimal control: the generic builder, discretization and solving."""

from .builder import Mode, SwitchedOCP, build_model
from .discretize import discretize, initialize_linear, max_defect, set_formulation

__all__ = [
    "Mode",
    "SwitchedOCP",
    "build_model",
    "discretize",
    "initialize_linear",
    "max_defect",
    "set_formulation",
]
