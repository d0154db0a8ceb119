"""The result object every solve returns."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from wmr_ocp.jsonout import dumps_json

NORMALIZED = ("optimal", "acceptable", "iteration_limit", "time_limit", "infeasible", "error")
"""Normalized statuses; the solver's own word is kept next to it. A result *succeeded*
when its normalized status is ``optimal`` or ``acceptable``; every other one is a failure
(the one notion of failure of counts, reports, retries and the MPC fallback)."""

SUCCESS = ("optimal", "acceptable")

SENTINEL = 1e300
"""Magnitudes at or above this are solvers' "no value" markers (Bonmin's 1.797693e+308),
never an objective or a bound."""


def finite_number(x) -> float | None:
    """``x`` as a float if it is a real value, else None: not a number, not finite, or a
    solver's "no value" marker (:data:`SENTINEL`; Pyomo's 'undefined' fields too)."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) and abs(x) < SENTINEL else None


def finite_objective(x) -> bool:
    """Whether ``x`` is a real objective value: finite and not a solver's sentinel."""
    return finite_number(x) is not None


def row_failed(row: dict) -> bool:
    """Whether a result row (a study run, an MPC step) failed: not optimal or acceptable."""
    return row.get("normalized") not in SUCCESS


def best_index(results) -> int | None:
    """Which of ``results`` to keep: the successful one with the lowest objective (the
    first of equals), or None if none succeeded. One rule for every set of starts."""
    best = None
    for i, res in enumerate(results):
        if res.success and (best is None or res.objective < results[best].objective):
            best = i
    return best


@dataclass
class SolveResult:
    """Outcome of one solve.

    Attributes
    ----------
    solver : str
        Registry name of the backend.
    status : str
        The solver's own status word (for example IPOPT's ``Solve_Succeeded``).
    normalized : str
        One of :data:`NORMALIZED`.
    objective : float
        Objective value at the returned point (NaN if none).
    wall_time_s : float
        Whole call: translation + compile + solve + loading the result.
    translate_s, compile_s, solve_s : float
        Parts of the wall time (translation and compile are 0 when cached).
    iterations : int or None
        Solver iterations, where the solver reports them.
    message : str
        Anything else the solver said.
    bound : float or None
        Best bound (MINLP solvers).
    nodes : int or None
        Branch-and-bound nodes (MINLP solvers).
    log : str
        The solver's own log where it was captured (Bonmin, SCIP, MindtPy); left out of
        :meth:`to_dict`.
    metrics : dict
        Problem-specific numbers added by the caller (for the WMR: terminal error, largest
        state-equation defect, bang-bang share of alpha).
    """

    solver: str
    status: str
    normalized: str
    objective: float = math.nan
    wall_time_s: float = 0.0
    translate_s: float = 0.0
    compile_s: float = 0.0
    solve_s: float = 0.0
    iterations: int | None = None
    message: str = ""
    bound: float | None = None
    nodes: int | None = None
    log: str = ""
    metrics: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # A sentinel or non-finite objective is no objective: NaN, and never a success.
        if not finite_objective(self.objective):
            if not (isinstance(self.objective, float) and math.isnan(self.objective)):
                self.message = (
                    f"{self.message}; " if self.message else ""
                ) + f"objective {self.objective!r} is not a value"
            self.objective = math.nan
            if self.normalized in SUCCESS:
                self.normalized = "error"
        if self.bound is not None and not finite_objective(self.bound):
            self.bound = None

    @classmethod
    def failed(cls, solver: str, exc: BaseException, wall_time_s: float) -> SolveResult:
        """The result of a solve that raised: status ``error`` and the exception's text."""
        message = f"{type(exc).__name__}: {exc}"
        return cls(solver, "error", "error", wall_time_s=wall_time_s, message=message)

    @property
    def success(self) -> bool:
        """Whether the solver claims a (locally) optimal point, with a finite objective
        (a non-finite one is never a success: see ``__post_init__``): a result that may
        be used, applied or stored as solved."""
        return self.normalized in SUCCESS

    def to_dict(self) -> dict:
        """Flat dict for JSON and tables (metrics merged in)."""
        d = asdict(self)
        metrics = d.pop("metrics")
        d.pop("log")
        d["success"] = self.success
        return d | metrics

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text (NaN and infinities as ``null``)."""
        return dumps_json(self.to_dict())
