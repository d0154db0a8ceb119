"""Switched optimal control: the generic builder, discretization and solving."""

from .builder import Mode, SwitchedOCP, build_model
from .discretize import (
    MODE_DOMAINS,
    discretize,
    initialize_linear,
    max_defect,
    set_formulation,
    set_mode_domain,
)

__all__ = [
    "MODE_DOMAINS",
    "Mode",
    "SwitchedOCP",
    "build_model",
    "discretize",
    "initialize_linear",
    "max_defect",
    "set_formulation",
    "set_mode_domain",
]
