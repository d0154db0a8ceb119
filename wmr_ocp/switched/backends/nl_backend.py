"""Backends reached through Pyomo's own solver interfaces (.nl files), e.g. POUNCE."""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import sys
import sysconfig
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pyomo.environ as pyo
from pyomo.opt import TerminationCondition as TC

from wmr_ocp import interrupts
from wmr_ocp.switched.backends.protocol import Stateless
from wmr_ocp.switched.backends.result import SolveResult, finite_number
from wmr_ocp.switched.model import mark_loaded

if TYPE_CHECKING:
    from wmr_ocp.switched.backends.registry import SolverConfig

TERMINATION_STATUS = {
    TC.optimal: "optimal",
    TC.locallyOptimal: "optimal",
    TC.globallyOptimal: "optimal",
    TC.feasible: "acceptable",
    TC.maxIterations: "iteration_limit",
    TC.maxTimeLimit: "time_limit",
    TC.infeasible: "infeasible",
}
"""Pyomo's termination conditions mapped to :data:`~wmr_ocp.switched.backends.result.NORMALIZED`."""


def solver_factory(name: str):
    """``SolverFactory(name)``, with its executable found beside this Python as well.

    Solvers installed from the package registries (POUNCE's ``pounce``) put their
    executable in the environment's ``bin`` folder, which is on the PATH only when the
    environment is activated; ``python -m ...`` or a full path to the interpreter must
    work the same.
    """
    # pyomo-pounce and pyomo-ripopt register their SolverFactory plugin on import.
    with contextlib.suppress(ImportError):
        importlib.import_module(f"pyomo_{name}")
    solver = pyo.SolverFactory(name)
    if hasattr(solver, "available") and not solver.available(exception_flag=False):
        for folder in {Path(sysconfig.get_path("scripts")), Path(sys.executable).parent}:
            exe = folder / name
            if exe.is_file() and os.access(exe, os.X_OK):
                solver.set_executable(str(exe), validate=False)
                break
    return solver


class PyomoBackend(Stateless):
    """A solver of ``pyomo.environ.SolverFactory`` (writes the model at every solve).

    Parameters
    ----------
    config
        The solver configuration (its options are the solver's own).
    factory_name
        Name for ``SolverFactory`` (for example ``"pounce"``).
    """

    def __init__(self, config: SolverConfig, factory_name: str) -> None:
        super().__init__(config)
        self.factory_name = factory_name

    def solve(self, model: pyo.Block) -> SolveResult:
        t0 = time.perf_counter()
        solver = solver_factory(self.factory_name)
        log = ""
        with interrupts.solver_call() as call:
            try:
                # The solver's own log is kept: it holds the iteration count, which the
                # .sol file does not.
                with tempfile.TemporaryDirectory() as tmp:
                    logfile = Path(tmp) / "solver.log"
                    res = solver.solve(
                        model, options=self.options, load_solutions=False, logfile=str(logfile)
                    )
                    if logfile.is_file():
                        log = logfile.read_text(errors="replace")
            except Exception as exc:  # a failed executable or a model it cannot take
                call.check()
                return SolveResult.failed(self.name, exc, time.perf_counter() - t0)
        self.translations += 1
        tc = res.solver.termination_condition
        call.check(str(tc))
        normalized = TERMINATION_STATUS.get(tc, "error")
        objective = float("nan")
        if len(res.solution) > 0:
            model.solutions.load_from(res)
            mark_loaded(model, self.name)
            obj = next(model.component_data_objects(pyo.Objective, active=True))
            objective = float(pyo.value(obj))
        wall = time.perf_counter() - t0
        iters = finite_number(getattr(res.solver, "iterations", None))
        if iters is None and (found := re.search(r"Number of Iterations\.*:\s*(\d+)", log)):
            iters = float(found.group(1))
        clock = finite_number(getattr(res.solver, "wallclock_time", None))
        return SolveResult(
            solver=self.name,
            status=str(tc),
            normalized=normalized,
            objective=objective,
            wall_time_s=wall,
            solve_s=clock if clock is not None else wall,
            iterations=int(iters) if iters is not None else None,
            message=str(res.solver.message or ""),
            log=log,
        )
