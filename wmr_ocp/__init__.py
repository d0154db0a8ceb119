"""wmr_ocp: hybrid optimal control by embedding, on Pyomo DAE.

Two layers, and the folders show them:

* :mod:`wmr_ocp.switched`: switched optimal control for any problem: the declaration
  (:class:`~wmr_ocp.switched.SwitchedOCP`), discretization, translation and solvers,
  start strategies, the solution object, rounding, the closed loop, the study runner.
  It imports nothing from the robot.
* :mod:`wmr_ocp.hilare`: the Hilare robot: its equations, friction, exact hybrid
  plant, scenarios, its declaration for the generic layer, the paper's studies and Table
  II, its figures and the ``wmr-ocp`` command line.

Importing ``wmr_ocp`` loads neither: the robot's scenario names below are read from
:mod:`wmr_ocp.hilare` when first asked for.
"""

from wmr_ocp.errors import ConfigError, WmrOcpError

__version__ = "0.1.0"

_ROBOT = ("MODES", "STATE_NAMES", "RobotParams", "Scenario", "load_robot", "load_scenario")

__all__ = ["ConfigError", "WmrOcpError", *_ROBOT]


def __getattr__(name: str):
    # The robot's names, for ``from wmr_ocp import load_scenario``: loaded on use, so that
    # ``import wmr_ocp`` (and the generic layer under it) loads no robot module.
    if name in _ROBOT:
        from wmr_ocp.hilare import config

        return getattr(config, name)
    raise AttributeError(f"module 'wmr_ocp' has no attribute {name!r}")
