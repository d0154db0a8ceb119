"""Hybrid MPC in closed loop for any switched problem: a shrinking or receding horizon.

:func:`run_closed_loop` drives a *plant* with the solutions of a discretized model
(midpoint rule: its intervals can be switched off by a Param). The model is built and
translated once; step ``j``

1. calls ``before_step(j, plant, m)`` (a problem's own hook: the robot's patch sensor
   sets friction Params there);
2. sets the measured state as ``z0`` and switches off the intervals before ``t_j`` (and,
   with a receding window, those past it); the past intervals' variables are pinned by
   equal bounds, so the solver drops them and the NLP shrinks without a new translation;
3. solves: the first (cold) step with a start strategy (:mod:`wmr_ocp.switched.starts`), the
   later ones warm-started from the previous primal-dual solution;
4. applies the first active interval to the plant, its mode weights realized by the duty
   cycle (one sub-interval per mode, ``alpha_k h`` long) or by sum-up rounding carried
   over the steps.

A failed, limited or non-finite solve does not end the run: the step falls back to the
last good plan's interval and is flagged. In the real-time mode (``rti_backend``) a
failed QP is first rescued by a converged solve, and a step after an environment event
is solved to convergence (column ``solve``). An interrupt ends it: the interrupted solve is
never applied. With ``out_dir``, ``steps.csv`` grows by a row as each step finishes and
``trajectory.csv`` (the plant so far, with each step's weights and status) grows by
each step's samples, so a stopped run can be read up to where it stopped.

A plant is any object with

* ``t`` (float) and ``state()`` (the state in the model's order);
* ``apply(pieces)``: run the pieces ``(mode, t0, t1, {control: value})`` in order;
* ``frame()``: its samples so far as a DataFrame with a column ``t``.

:class:`~wmr_ocp.switched.vfplant.VectorFieldPlant` integrates a declaration's own vector
field; the robot's exact hybrid plant is another.
"""

from __future__ import annotations

import contextlib
import csv
import io
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.outdir import LineLog, write_csv
from wmr_ocp.switched.discretize import discretization, set_formulation
from wmr_ocp.switched.points import clip_to_bounds
from wmr_ocp.switched.realtime import good, one_off, real_time_step
from wmr_ocp.switched.rounding import RunningRounding, duty_cycle_pieces
from wmr_ocp.switched.solve import DEFAULT_C4
from wmr_ocp.switched.starts import DEFAULT_START, StartRecord, parse_start, solve_with_start

REALIZATIONS = ("duty_cycle", "sur")

BASE_COLUMNS = (
    "step",
    "t",
    "status",
    "normalized",
    "iterations",
    "solve_time_s",
    "objective",
    "fallback",
    "solve",
)
"""The first columns of ``steps.csv``; ``alpha_<mode>`` (the applied weights) and
``<control>_<mode>`` (the applied controls) follow.
``solve`` says how the step was solved: ``converged``; ``real_time`` (one QP);
``rescued`` (the QP failed, a converged solve took over); ``replanned`` (an environment
event changed the model, so the real-time mode solved this step to convergence)."""


@dataclass
class ClosedLoopRun:
    """What a closed loop produced.

    Attributes
    ----------
    plant
        The plant, after the run.
    steps : list of dict
        One row per step (the columns of ``steps.csv``).
    environment : list of (t, event, name)
        What the ``before_step`` hook reported (a sensor's detections).
    wall_time_s, initial_plan_s : float
        The whole run, and the first (cold) step's solve.
    translations : int
        Translations the backend made (1 per structure: no rebuild per step).
    start_strategy : str
        The first step's start strategy.
    starts : list of StartRecord
        The first step's starts.
    mode : str
        How the steps after the first were solved.
    grid : tuple of float
        The model's exact time grid (step ``j`` runs on ``[grid[j], grid[j + 1]]``).
    """

    plant: object
    steps: list[dict] = field(default_factory=list)
    environment: list[tuple[float, str, str]] = field(default_factory=list)
    wall_time_s: float = 0.0
    initial_plan_s: float = 0.0
    translations: int = 0
    start_strategy: str = ""
    starts: list[StartRecord] = field(default_factory=list)
    mode: str = "converged"
    grid: tuple[float, ...] = ()


def interval_plan(m: pyo.Block, j: int) -> tuple[np.ndarray, dict[tuple[str, str], float]]:
    """Mode weights (in the order of ``m.K``) and controls of interval ``j``."""
    t = discretization(m).first_points[j]
    alpha = np.array([pyo.value(m.alpha[k, t]) for k in m.K])
    return alpha, {(k, c): float(pyo.value(m.u[k, c, t])) for k, c in m.KU}


def _pin(v, x: float) -> None:
    v.setlb(x)
    v.setub(x)
    v.set_value(x)


def step_frame(plant_frame, steps: list[dict], modes):
    """The plant's samples with each step's applied weights, status and fallback flag (a
    sample at a step's start time belongs to that step)."""
    traj = plant_frame.copy()
    if not steps:
        return traj
    starts = np.array([row["t"] for row in steps], dtype=float)
    j = np.clip(np.searchsorted(starts, traj["t"].to_numpy(), side="right") - 1, 0, len(steps) - 1)
    for k in [f"alpha_{k}" for k in modes] + ["status", "fallback"]:
        col = np.array([row[k] for row in steps], dtype=object)[j]
        traj[k if k.startswith("alpha") else f"solve_{k}"] = col
    return traj


def _trajectory_rows(plant, steps: list[dict], grid) -> tuple:
    """The plant's samples up to the end of the last finished step, and their count."""
    frame = plant.frame()
    t_end = float(grid[steps[-1]["step"] + 1])
    upto = int((frame["t"].to_numpy() <= t_end + 4 * np.spacing(t_end)).sum())
    return frame.iloc[:upto], upto


def _write_trajectory(out: Path, plant, steps: list[dict], grid, modes) -> None:
    """``trajectory.csv`` up to the end of the last finished step, written whole and
    atomically (a kill mid-write keeps the previous, complete file)."""
    frame, _ = _trajectory_rows(plant, steps, grid)
    write_csv(out / "trajectory.csv", step_frame(frame, steps, modes))


class _TrajectoryLog:
    """``trajectory.csv`` as the run goes: each step appends its own samples in one
    write, so a step costs the same at the end of a run as at its start (rewriting the
    whole file took 8 ms per step at step 10 and 31 ms at step 80 of case 1, against a
    90 ms solve). :meth:`close` writes the file whole once, atomically, so a run stopped
    between two writes still ends with a complete file."""

    def __init__(self, out: Path, grid, modes) -> None:
        self.out, self.grid, self.modes = out, grid, modes
        self.log = LineLog(out / "trajectory.csv")
        self.rows = 0

    def append(self, plant, steps: list[dict]) -> None:
        frame, upto = _trajectory_rows(plant, steps, self.grid)
        if upto > self.rows:
            chunk = step_frame(frame.iloc[self.rows :], steps, self.modes)
            self.log.write(chunk.to_csv(None, header=self.rows == 0, index=False))
            self.rows = upto

    def close(self, plant, steps: list[dict]) -> None:
        self.log.close()
        if steps:
            _write_trajectory(self.out, plant, steps, self.grid, self.modes)


def _csv_line(values) -> str:
    """One CSV line (Python's csv quoting), to be written whole."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


def run_closed_loop(
    m: pyo.Block,
    backend,
    plant,
    *,
    steps: int | None = None,
    window: int | None = None,
    realization: str = "duty_cycle",
    start=DEFAULT_START,
    seed: int = 0,
    formulation: str = "hard",
    c4: Sequence[float] = DEFAULT_C4,
    before_step: Callable | None = None,
    on_step: Callable[[dict], None] | None = None,
    out_dir: str | Path | None = None,
    solver_overrides: Callable[[int], dict] | None = None,
    pin_past: bool = True,
    rti_backend=None,
    step_label: str = "real_time",
) -> ClosedLoopRun:
    """Run the model's MPC against ``plant`` (see the module's text).

    Parameters
    ----------
    m
        A model discretized by the midpoint rule (its intervals can be switched off).
    backend
        A solver backend; a warm-starting CasADi backend is the intended one.
    plant
        The plant (see the module's text for its interface).
    steps
        Stop after this many steps (all intervals by default).
    window
        Receding window of this many intervals (shrinking at the end); None: shrink to T.
    realization
        ``"duty_cycle"`` or ``"sur"``.
    start, seed
        Start strategy of the first step.
    formulation, c4
        State equations ``"hard"`` or the penalty continuation (on the first step; the
        later steps solve at the last ``c4``).
    before_step
        ``before_step(j, plant, m) -> [(t, event, name), ...]``, called before each solve.
    on_step
        Called with each step's row.
    out_dir
        Where ``steps.csv`` and ``trajectory.csv`` are written as the run goes.
    solver_overrides
        ``j -> options`` for step ``j`` (tests force failures with it).
    pin_past
        Pin the past intervals' variables by equal bounds (False: keep them free).
    rti_backend
        The real-time mode: after the first (converged) step, every step is this
        backend's budgeted solve (one SQP iteration: a QP from the previous primal-dual
        solution, Diehl's real-time iteration) instead of a converged one. Its first
        step gets the multipliers of ``backend``'s last solve. A step whose QP fails
        (it did not bring the constraints back) is rescued by ``backend``'s converged
        solve from the same point; a step after an environment event (``before_step``
        reported one: the model changed, so the last linearization is of another
        problem) is solved to convergence. Only when that fails too does the step fall
        back to the last good plan.
    step_label
        The ``solve`` column of the steps ``rti_backend`` solves (``"converged"`` for
        a backend that solves to convergence with other options than ``backend``).
    """
    if realization not in REALIZATIONS:
        raise WmrOcpError(f"realization must be 'duty_cycle' or 'sur', got {realization!r}")
    if window is not None and (not isinstance(window, int) or window < 1):
        raise WmrOcpError(f"window must be an integer >= 1 (intervals), got {window!r}")
    disc = discretization(m)
    if not disc.switchable:
        raise WmrOcpError(
            f"the closed loop needs a model discretized by the midpoint rule (its intervals "
            f"can be switched off), got {disc.scheme!r}"
        )
    strategy = parse_start(start, seed=seed)
    if strategy.kind == "grid":
        raise WmrOcpError(
            "the grid start strategy is for open-loop solves; use linear, penalty or "
            "multistart:K for the first MPC step"
        )
    N = disc.N
    n_steps = N if steps is None else steps
    if not isinstance(n_steps, int) or not 1 <= n_steps <= N:
        raise WmrOcpError(f"steps must be an integer in 1..{N} (the intervals), got {steps!r}")
    t_start = time.perf_counter()
    set_formulation(m, formulation)
    # The exact grid t_j = j T / N: the plant's pieces end on it, so the plant is at t_j
    # when step j starts, for every N (the points of m.t are the same numbers).
    times = list(disc.grid)
    modes = list(m.K)
    run = ClosedLoopRun(plant=plant, grid=disc.grid)
    last_good: list | None = None
    handed_over: list = []  # the real-time backends that got the converged multipliers
    rounder = RunningRounding(len(modes))
    columns = [*BASE_COLUMNS, *(f"alpha_{k}" for k in modes), *(f"{c}_{k}" for k, c in m.KU)]
    first_u = {(k, c): clip_to_bounds(m.u[k, c, disc.first_points[0]], 0.0) for k, c in m.KU}
    fallback_plan = (np.eye(len(modes))[-1], first_u)  # the last mode, controls at 0
    out = None if out_dir is None else Path(out_dir)
    steps_log = traj = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        steps_log = LineLog(out / "steps.csv")
        steps_log.write(_csv_line(columns))
        traj = _TrajectoryLog(out, disc.grid, modes)
    try:
        for j in range(n_steps):
            t_j, t_next = times[j], times[j + 1]
            events = list(before_step(j, plant, m) or ()) if before_step is not None else []
            run.environment += events
            z = np.asarray(plant.state(), dtype=float)
            for s, v in zip(m.S, z, strict=True):
                m.z0[s].set_value(float(v))
            for i, t in enumerate(times[1:]):
                on = i >= j and (window is None or i < j + window)
                m.interval_on[t].set_value(1.0 if on else 0.0)
            # The switched-off points carry the measured state (a consistent start).
            for t in times[: j + 1]:
                for s, v in zip(m.S, z, strict=True):
                    if pin_past:  # bounds first, so the value never lies outside them
                        _pin(m.z[s, t], float(v))
                    else:
                        m.z[s, t].set_value(float(v))
            if pin_past:
                # Exact values (one mode, controls at 0): their rows hold exactly, and
                # the solver layer checks rows without a free variable instead of solving.
                # Only the interval that has just passed: the earlier ones stay pinned
                # (no solve can move a variable whose bounds are equal).
                for _, _, pts in disc.elements[max(j - 1, 0) : j]:
                    for t in pts:
                        for n, k in enumerate(modes):
                            _pin(m.alpha[k, t], 1.0 if n == 0 else 0.0)
                        for k, c in m.KU:
                            _pin(m.u[k, c, t], clip_to_bounds(m.u[k, c, t], 0.0))
            extra = solver_overrides(j) if solver_overrides is not None else None
            # After an event a real-time step is replanned; a converged one needs no care.
            replan = bool(events) and step_label != "converged"
            real_time = rti_backend is not None and last_good is not None and not replan
            how = "converged" if rti_backend is None or last_good is None else "replanned"
            be = rti_backend if real_time else backend
            rescuer = backend
            if extra:  # one-off backends with other options (tests force failures so)
                be = one_off(be, extra)
                rescuer = one_off(backend, extra) if real_time else backend
            if real_time:
                res, how = real_time_step(m, be, rescuer, handed_over)
                how = step_label if how == "real_time" else how
                if be is not rti_backend and handed_over == [be]:
                    # A one-off backend: the loop's own goes on from its multipliers.
                    rti_backend.prepare(m)
                    rti_backend.set_multipliers(m, be.multipliers(m))
                    handed_over[:] = [rti_backend]
            elif last_good is None:
                outcome = solve_with_start(m, be, formulation, c4, strategy)
                res = outcome.result
                if j == 0:
                    run.initial_plan_s = res.wall_time_s
                    run.start_strategy = str(strategy)
                    run.starts = outcome.records
            else:
                if how == "replanned" and handed_over:  # from the last RTI iterate
                    be.prepare(m)
                    be.set_multipliers(m, handed_over[-1].multipliers(m))
                    handed_over.clear()
                res = be.solve(m)
            ok = good(res)
            if ok:
                last_good = [interval_plan(m, i) for i in range(N)]
                alpha, controls = last_good[j]
            elif last_good is not None:
                alpha, controls = last_good[j]
            else:
                alpha, controls = fallback_plan
            if realization == "sur":
                alpha = rounder.step(alpha, t_next - t_j)
            pieces = [
                (modes[k], a, b, {c: v for (kk, c), v in controls.items() if kk == modes[k]})
                for k, a, b in duty_cycle_pieces(alpha, t_j, t_next)
            ]
            plant.apply(pieces)
            row = {
                "step": j,
                "t": t_j,
                "status": res.status,
                "normalized": res.normalized,
                "iterations": res.iterations,
                "solve_time_s": res.wall_time_s,
                "objective": res.objective,
                "fallback": not ok,
                "solve": how,
                **{f"alpha_{k}": float(a) for k, a in zip(modes, alpha, strict=True)},
                **{f"{c}_{k}": v for (k, c), v in controls.items()},
            }
            run.steps.append(row)
            if steps_log is not None:
                steps_log.write(_csv_line(row[c] for c in columns))
                traj.append(plant, run.steps)
            if on_step is not None:
                on_step(row)
    except BaseException:
        if steps_log is not None:
            # Stopped between a step's row and its trajectory (an interrupt): both files
            # end at the last finished step. The interrupt (or fault) is what is said.
            steps_log.close()
            with contextlib.suppress(WmrOcpError):
                traj.close(plant, run.steps)
        raise
    if steps_log is not None:
        steps_log.close()
        traj.close(plant, run.steps)
    run.wall_time_s = time.perf_counter() - t_start
    run.translations = getattr(backend, "translations", 0)
    return run
