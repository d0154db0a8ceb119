"""wmr_ocp: hybrid optimal control by embedding, on Pyomo DAE.

The flagship problem is the traction control of the Hilare two-wheeled robot whose wheels
roll or slide on their own and whose drives propel or brake regeneratively.
"""

from .config import MODES, STATE_NAMES, RobotParams, Scenario, load_robot, load_scenario
from .errors import ConfigError, WmrOcpError

__version__ = "0.1.0"

__all__ = [
    "MODES",
    "STATE_NAMES",
    "ConfigError",
    "RobotParams",
    "Scenario",
    "WmrOcpError",
    "load_robot",
    "load_scenario",
]
