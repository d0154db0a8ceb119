"""The solution of a discretized switched problem as plain arrays, a table and a figure.

:meth:`Solution.from_model` reads any model of
:func:`~wmr_ocp.switched.model.builder.build_model` after
:func:`~wmr_ocp.switched.model.discretize.discretize` and a solve. Which point carries
what:

* **states** live on the grid ``t_0 < t_1 < ... < t_N``: row ``j`` holds ``z(t_j)``;
* **mode weights and controls** are piecewise constant: the value in row ``j`` holds on
  the interval ``[t_j, t_{j+1})``, so it is carried by the interval's *start* point, and
  the last row (``t_N``) has none (NaN). (Inside the model these values sit on the
  interval's collocation points; for the midpoint rule that is the point ``t_{j+1}``.)

The metrics are those of the embedded problem: the terminal error over the target's
fixed entries, the largest state-equation residual, and the bang-bang share of alpha.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import NoSolutionError
from wmr_ocp.switched.model import discretization, loaded_by, max_defect, terminal_error


def bang_bang_fraction(alpha: np.ndarray, tol: float = 0.01) -> float:
    """Share of the intervals whose largest mode weight is at least ``1 - tol``
    (rows: intervals, columns: modes)."""
    alpha = np.asarray(alpha, dtype=float)
    return float(np.mean(alpha.max(axis=1) >= 1 - tol)) if alpha.size else 1.0


def count_switches(alpha: np.ndarray) -> int:
    """How often the dominant mode changes from one interval to the next."""
    active = np.argmax(np.asarray(alpha), axis=1)
    return int(np.count_nonzero(np.diff(active)))


def solved_metrics(m: pyo.Block) -> dict:
    """The :attr:`Solution.metrics` of a solved model, or ``{}`` if no solver has loaded
    a point into it (a failed solve's row then has its status and no metrics of start
    values)."""
    return Solution.from_model(m).metrics if loaded_by(m) is not None else {}


@dataclass
class Solution:
    """States on the grid, mode weights and controls per interval.

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        The grid.
    states : dict of str to ndarray, shape (N + 1,)
        Each state at the grid points.
    alpha : ndarray, shape (N, K)
        Mode weights per interval, columns in the order of ``modes``.
    controls : dict of (mode, control) to ndarray, shape (N,)
        Each mode's controls per interval.
    modes : tuple of str
        Mode names.
    objective : float
        The model's active objective at the solution.
    metrics : dict
        ``terminal_error``, ``max_defect``, ``bang_bang_fraction``, ``switches``.
    """

    t: np.ndarray
    states: dict[str, np.ndarray]
    alpha: np.ndarray
    controls: dict[tuple[str, str], np.ndarray]
    modes: tuple[str, ...]
    objective: float = float("nan")
    metrics: dict = field(default_factory=dict)

    @classmethod
    def from_model(cls, m: pyo.Block) -> Solution:
        """Read a discretized model that a backend has solved.

        Raises
        ------
        NoSolutionError
            If no backend has loaded a point into ``m``: its values are start values, not
            a solution (a ``ValueError`` too).
        """
        if loaded_by(m) is None:
            raise NoSolutionError(
                "Solution.from_model: no solver has loaded a point into this model, so its "
                "values are start values, not a solution; solve it first (for example "
                "solver_config('ipopt').backend().solve(m))"
            )
        disc = discretization(m)
        first = disc.first_points
        nominal = np.array(disc.grid, dtype=float)
        states = {s: np.array([pyo.value(m.z[s, t]) for t in nominal]) for s in m.S}
        # Under a free final time the grid is nominal: the solution's times are physical.
        grid = nominal * float(pyo.value(m.time_scale)) if hasattr(m, "time_scale") else nominal
        modes = tuple(m.K)
        alpha = np.array([[pyo.value(m.alpha[k, t]) for k in modes] for t in first])
        alpha = alpha.reshape(len(first), len(modes))
        controls = {(k, c): np.array([pyo.value(m.u[k, c, t]) for t in first]) for k, c in m.KU}
        obj = next(m.component_data_objects(pyo.Objective, active=True), None)
        J = float(pyo.value(obj)) if obj is not None else np.nan
        sol = cls(grid, states, alpha, controls, modes, J)
        sol.metrics = {
            "terminal_error": terminal_error(m),
            "max_defect": float(max_defect(m)),
            "bang_bang_fraction": bang_bang_fraction(alpha),
            "switches": count_switches(alpha),
        }
        return sol

    @classmethod
    def of_solve(cls, m: pyo.Block, res) -> Solution:
        """:meth:`from_model` after the solve that gave ``res``; if that solve returned
        no point, the error names the solver and its own status instead.

        Raises
        ------
        NoSolutionError
            If no point was loaded into ``m``.
        """
        if loaded_by(m) is None:
            said = f": {res.message}" if res.message else ""
            raise NoSolutionError(
                f"{res.solver} returned no point ({res.status}, {res.normalized}{said}); "
                "there is no solution to write"
            )
        return cls.from_model(m)

    @classmethod
    def from_closed_loop(cls, plant_frame, steps: list[dict], grid, ocp_modes, controls):
        """What a closed loop applied, as a solution: the plant's state at each step's
        start (and at the end of the last), and each step's applied weights and controls
        (the columns ``alpha_<mode>`` and ``<control>_<mode>`` of its rows).

        Parameters
        ----------
        plant_frame : pandas.DataFrame
            The plant's samples (``t`` and the states).
        steps : list of dict
            The loop's rows (``steps.csv``).
        grid : sequence of float
            The model's time grid (step ``j`` runs on ``[grid[j], grid[j + 1]]``).
        ocp_modes : sequence of str
            Mode names.
        controls : sequence of (mode, control)
            The controls.
        """
        t = np.asarray(grid[: len(steps) + 1], dtype=float)
        ts = plant_frame["t"].to_numpy(dtype=float)
        # (the exact plant of regimes logs the regime of each sample beside its mode)
        names = [c for c in plant_frame.columns if c not in ("t", "mode", "regime")]
        states = {s: np.interp(t, ts, plant_frame[s].to_numpy(dtype=float)) for s in names}
        modes = tuple(ocp_modes)
        alpha = np.array([[row[f"alpha_{k}"] for k in modes] for row in steps], dtype=float)
        ctrl = {(k, c): np.array([row[f"{c}_{k}"] for row in steps]) for k, c in controls}
        return cls(t, states, alpha.reshape(len(steps), len(modes)), ctrl, modes)

    @property
    def N(self) -> int:
        """Number of intervals."""
        return len(self.t) - 1

    def sample(self, name: str) -> np.ndarray:
        """Values of a state (``N + 1``), a mode weight ``alpha_<mode>`` or a control
        ``<control>_<mode>`` (``N``, one per interval) by name."""
        if name in self.states:
            return self.states[name]
        if name.startswith("alpha_") and name[6:] in self.modes:
            return self.alpha[:, self.modes.index(name[6:])]
        for (k, c), v in self.controls.items():
            if name == f"{c}_{k}":
                return v
        allowed = [*self.states, *(f"alpha_{k}" for k in self.modes)]
        allowed += [f"{c}_{k}" for k, c in self.controls]
        raise KeyError(f"no value named {name!r}; allowed: {', '.join(allowed)}")

    def to_dataframe(self):
        """A tidy table: one row per grid point; interval columns hold on ``[t_j, t_{j+1})``.

        Columns: ``t``, the states, ``alpha_<mode>``, ``<control>_<mode>``,
        ``active_mode`` (the dominant mode of the interval).
        """
        import pandas as pd

        def pad(a):
            return np.append(np.asarray(a, dtype=float), np.nan)

        df = pd.DataFrame({"t": self.t, **self.states})
        for i, k in enumerate(self.modes):
            df[f"alpha_{k}"] = pad(self.alpha[:, i])
        for (k, c), v in self.controls.items():
            df[f"{c}_{k}"] = pad(v)
        active = [self.modes[i] for i in np.argmax(self.alpha, axis=1)] if self.N else []
        df["active_mode"] = [*active, None]
        return df

    def plot(self, title: str | None = None):
        """States, mode weights and controls against time; returns ``(fig, axes)``."""
        from wmr_ocp.switched.results.plots import plot_solution

        return plot_solution(self, title=title)
