"""The exact hybrid plant: schedules, simulator and results."""

# Lazy (PEP 562), as the front door wmr_ocp.switched: the controller needs the schedules
# only, and the simulator's scipy.integrate and the results' pandas cost a solve 0.5 s.
from typing import TYPE_CHECKING

from wmr_ocp.lazy import lazy_exports

_WHERE = {
    **dict.fromkeys(
        ("EnergyLedger", "RegimeEvent", "SimulationResult", "SurfaceEvent"),
        "wmr_ocp.hilare.plant.result",
    ),
    **dict.fromkeys(
        ("ControlPlan", "Segment", "constant", "duty_cycle"), "wmr_ocp.hilare.plant.schedule"
    ),
    **dict.fromkeys(
        ("ROLLING", "SLIDING", "HybridPlant", "PlantOptions", "simulate"),
        "wmr_ocp.hilare.plant.simulator",
    ),
    "sum_up_rounding": "wmr_ocp.switched.solving.rounding",
}

if TYPE_CHECKING:
    from wmr_ocp.hilare.plant.result import (
        EnergyLedger,
        RegimeEvent,
        SimulationResult,
        SurfaceEvent,
    )
    from wmr_ocp.hilare.plant.schedule import ControlPlan, Segment, constant, duty_cycle
    from wmr_ocp.hilare.plant.simulator import (
        ROLLING,
        SLIDING,
        HybridPlant,
        PlantOptions,
        simulate,
    )
    from wmr_ocp.switched.solving.rounding import sum_up_rounding

__all__ = [
    "ROLLING",
    "SLIDING",
    "ControlPlan",
    "EnergyLedger",
    "HybridPlant",
    "PlantOptions",
    "RegimeEvent",
    "Segment",
    "SimulationResult",
    "SurfaceEvent",
    "constant",
    "duty_cycle",
    "simulate",
    "sum_up_rounding",
]


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)
