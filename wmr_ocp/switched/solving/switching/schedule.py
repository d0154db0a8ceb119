"""The cost of a fixed binary schedule on a discretized model (see :func:`simulate_schedule`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends import Backend, SolverConfig, solver_config
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.results.solution import Solution, count_switches
from wmr_ocp.switched.solving.cia.model import as_indices
from wmr_ocp.switched.solving.continuation import solve_formulation


def backend_of(solver: str | SolverConfig | Backend) -> Backend:
    """A backend from a registry name, a SolverConfig, or a backend (returned as it is)."""
    if isinstance(solver, str):
        return solver_config(solver).backend()
    if isinstance(solver, SolverConfig):
        return solver.backend()
    return solver


@dataclass
class ScheduleResult:
    """The cost of a fixed binary schedule on a discretized model.

    Attributes
    ----------
    objective : float
        The model's cost with the schedule (and the controls, if they were fixed).
    status : str
        Normalized status of the solve.
    result : SolveResult
        The solve.
    switches : int
        The schedule's switches.
    solution : Solution
        States, the schedule as weights, and the controls.
    controls_fixed : bool
        Whether the controls were fixed (a simulation) or optimized.
    """

    objective: float
    status: str
    result: SolveResult
    switches: int
    solution: Solution
    controls_fixed: bool = False

    @property
    def success(self) -> bool:
        """Whether the solve succeeded."""
        return self.result.success


def simulate_schedule(
    m: pyo.ConcreteModel,
    w,
    backend=None,
    controls: dict[tuple[str, str], np.ndarray] | None = None,
) -> ScheduleResult:
    """Solve a discretized model with its mode weights fixed to a binary schedule.

    The weights are fixed on every point of each interval (as
    :func:`~wmr_ocp.switched.solving.continuation.round_and_resolve` does); with ``controls`` (for
    example ``Solution.controls`` of the relaxed solution) the continuous controls are
    fixed too, and the solve only integrates the state equations: the switched cost of
    the schedule simulated with those controls. Without them the controls are optimized
    for the schedule. The model is left as it was: its fixed flags and values are
    restored after the solve (so one model, and its translation, serves many schedules).

    Parameters
    ----------
    m : pyomo.environ.ConcreteModel
        A model of :func:`~wmr_ocp.switched.model.declaration.build_model`, discretized.
    w : ndarray
        The schedule, ``(N, K)`` one-hot rows or ``(N,)`` mode indices.
    backend : object or None
        A solver backend (IPOPT by default).
    controls : dict of (mode, control) to ndarray of shape (N,), or None
        Control values per interval; entries missing from the dict stay free.

    Returns
    -------
    ScheduleResult
    """
    disc = discretization(m)
    K = len(m.K)
    idx = as_indices(w, K)
    if len(idx) != disc.N:
        raise WmrOcpError(f"the schedule has {len(idx)} intervals, the model {disc.N}")
    backend = backend or backend_of("ipopt")
    omega = np.zeros((disc.N, K))
    omega[np.arange(disc.N), idx] = 1.0
    touched = [*m.alpha.values(), *m.u.values()]
    saved = [(v, v.value, v.fixed) for v in touched]
    saved_z = [(v, v.value) for v in m.z.values()]
    try:
        for j, (_, _, pts) in enumerate(disc.elements):
            for pt in pts:
                for i, k in enumerate(m.K):
                    m.alpha[k, pt].fix(float(omega[j, i]))
                for (k, c), series in (controls or {}).items():
                    if (k, c) not in m.KU:
                        raise WmrOcpError(f"controls: no control {c!r} of mode {k!r}")
                    v = float(np.asarray(series, dtype=float)[j])
                    if math.isfinite(v):
                        m.u[k, c, pt].fix(v)
        res, _ = solve_formulation(m, backend)
        sol = Solution.from_model(m)
    finally:
        for v, value, was_fixed in saved:
            v.set_value(value, skip_validation=True)
            v.fixed = was_fixed
        for v, value in saved_z:
            v.set_value(value, skip_validation=True)
    return ScheduleResult(
        objective=res.objective,
        status=res.normalized,
        result=res,
        switches=count_switches(omega),
        solution=sol,
        controls_fixed=bool(controls),
    )
