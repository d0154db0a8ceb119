"""The declaration of a switched problem and its discretization (imports no other layer).

* :mod:`~.declaration`: :class:`SwitchedOCP` and :class:`Mode`, checked field by field;
* :mod:`~.regimes`: :class:`Regimes`, autonomous regimes selected by switching functions,
  and their smoothing;
* :mod:`~.builder`: :func:`build_model`, the continuous-time Pyomo DAE model;
* :mod:`~.discretize` and :mod:`~.midpoint`: schemes, and the facts of a discretization
  in one typed :class:`Discretization`;
* :mod:`~.points`: values of a model's variables (take, put back, draw, refine);
* :mod:`~.usercode` and :mod:`~.columns`: the user's functions called and checked, and
  the names the output tables reserve.
"""

from wmr_ocp.switched.model.builder import build_model
from wmr_ocp.switched.model.declaration import (
    FreeTime,
    Mode,
    SwitchedOCP,
    fixed_states,
    horizon_bounds,
    target_error,
)
from wmr_ocp.switched.model.discretize import (
    MODE_DOMAINS,
    SCHEMES,
    Discretization,
    discretization,
    discretize,
    initialize_linear,
    interval_values,
    is_discretized,
    loaded_by,
    mark_loaded,
    max_defect,
    set_formulation,
    set_mode_domain,
    terminal_error,
)
from wmr_ocp.switched.model.regimes import Regimes

__all__ = [
    "MODE_DOMAINS",
    "SCHEMES",
    "Discretization",
    "FreeTime",
    "Mode",
    "Regimes",
    "SwitchedOCP",
    "build_model",
    "discretization",
    "discretize",
    "fixed_states",
    "horizon_bounds",
    "initialize_linear",
    "interval_values",
    "is_discretized",
    "loaded_by",
    "mark_loaded",
    "max_defect",
    "set_formulation",
    "set_mode_domain",
    "target_error",
    "terminal_error",
]
