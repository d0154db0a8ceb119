"""The exact hybrid plant: schedules, simulator and results."""

from wmr_ocp.hilare.plant.result import EnergyLedger, RegimeEvent, SimulationResult, SurfaceEvent
from wmr_ocp.hilare.plant.schedule import ControlPlan, Segment, constant, duty_cycle
from wmr_ocp.hilare.plant.simulator import ROLLING, SLIDING, HybridPlant, PlantOptions, simulate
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
