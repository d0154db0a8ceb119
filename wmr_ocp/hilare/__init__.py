"""The Hilare robot (paper Section II) on the generic layer :mod:`wmr_ocp.switched`.

* :mod:`~wmr_ocp.hilare.config`: robot and scenario files, typed and validated;
* :mod:`~wmr_ocp.hilare.equations`: equations (1)-(7), shared by plant and controller;
* :mod:`~wmr_ocp.hilare.friction`: friction maps (ground and ice patches);
* :mod:`~wmr_ocp.hilare.plant`: the exact hybrid plant;
* :mod:`~wmr_ocp.hilare.controller`: the robot's declaration for the generic builder;
* :mod:`~wmr_ocp.hilare.mpc`: the closed loop against the exact plant;
* :mod:`~wmr_ocp.hilare.study`: the paper's studies and Table II;
* :mod:`~wmr_ocp.hilare.plots` and :mod:`~wmr_ocp.hilare.cli`: figures and the command.
"""

from wmr_ocp.lazy import lazy_exports

_NAMES = {
    "MODES": "config",
    "STATE_NAMES": "config",
    "RobotParams": "config",
    "Scenario": "config",
    "load_robot": "config",
    "load_scenario": "config",
    "hilare_ocp": "controller",
    "build_wmr_model": "controller",
    "solution_table": "controller",
    "metrics": "controller",
    "ExactPlant": "mpc",
    "run_mpc": "mpc",
    "save_run": "mpc",
    "plot_plan": "plots",
    "plot_closed_loop": "plots",
    "plot_simulation": "plots",
}
"""What the robot's tutorial uses, by the module that holds it (loaded on first use, so
that the command line starts without the solvers it may not need)."""

__all__ = sorted(_NAMES)


__getattr__, __dir__ = lazy_exports(
    __name__, {name: f"wmr_ocp.hilare.{module}" for name, module in _NAMES.items()}, __all__
)
