"""Hybrid MPC of the Hilare robot in closed loop against its exact plant (paper IV-D).

The loop itself is the generic one (:func:`wmr_ocp.switched.horizon.run_closed_loop`); this
module gives it the robot's parts:

* :class:`ExactPlant`, the exact hybrid plant behind the loop's plant interface (the
  duty cycle's pieces become :class:`~wmr_ocp.hilare.plant.Segment` objects);
* :func:`patch_sensor`, the ``before_step`` hook of case 3: when the robot's distance to
  a patch's centre first falls below the detection radius, the controller model's slot of
  that patch is switched on (a Param, so the model is never rebuilt).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.config import MODES, STATE_NAMES, Scenario
from wmr_ocp.hilare.controller import build_wmr_model, detection_slot, plant_cost
from wmr_ocp.hilare.plant import HybridPlant, Segment
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import write_csv, write_text
from wmr_ocp.switched.horizon import BASE_COLUMNS, ClosedLoopRun, run_closed_loop, step_frame
from wmr_ocp.switched.solvers import SolverConfig, solver_config
from wmr_ocp.switched.solvers.registry import REGISTRY
from wmr_ocp.switched.starts import DEFAULT_START, StartStrategy

STEP_COLUMNS = (
    *BASE_COLUMNS,
    *(f"alpha_{k}" for k in MODES),
    *(f"u{i}_{k}" for k in MODES for i in (1, 2) if k[i - 1] == "p"),
)
"""The columns of ``steps.csv`` (a public interface)."""

MODES_OF_LOOP = ("converged", "rti", "budget")
"""How each MPC step is solved: to convergence, by one real-time SQP iteration, or by the
loop's own NLP solver with an iteration budget."""

WARM_STEP_OPTIONS = {"mu_init": 1e-6}
"""IPOPT's options for the steps after the first (unless the solver's own set them).

Warm-started next to the solution, the barrier starts small. Measured in the closed loop
(cases 1-3, 80 steps, multistart:8 first plan): median IPOPT iterations per step 30 -> 9,
closed-loop costs within 0.2 % and position errors within 4 % (mu_init 1e-4: 30; 1e-5:
35; 1e-7: 22; 1e-6 with the adaptive mu strategy: 6, but case 2's cost +8.7 %)."""

BUDGET_OPTIONS = {"max_iter": 15}
"""The NLP solver's options in the budget mode: at most this many iterations per step
(a step that used them all is judged by its constraint violation, as a real-time
iteration is: the backend is made with ``capped_step``)."""

RTI_OPTIONS = {"max_iter": 1, "min_iter": 1, "convexify_strategy": "regularize"}
"""The ``sqp`` solver's options in the real-time mode: exactly one QP per step.

CasADi's whole-Hessian ``regularize``, not the registry's ``row-shift``: in the loop
(multistart:8 first plan, 80 steps) row-shift gives case 1's converged position error
(1.00 times it, against 1.11) but case 2 a 24 % higher closed-loop cost and 1.7 times its
position error, and slower QPs (p95 112-174 ms against 61-91)."""

MPCRun = ClosedLoopRun
"""What a closed-loop run of the robot produced (the generic run object)."""


class ExactPlant:
    """The exact hybrid plant of a scenario, as a closed-loop plant.

    Attributes
    ----------
    sim : HybridPlant
        The simulator (its regime log, energy ledger and samples).
    """

    def __init__(self, sc: Scenario) -> None:
        self.sim = HybridPlant(sc.robot, sc.plant_friction, sc.z0)
        self.segments: list[Segment] = []  # what was applied (for the closed loop's cost)

    @property
    def t(self) -> float:
        return self.sim.t

    def state(self) -> np.ndarray:
        return np.asarray(self.sim.z, dtype=float)

    def apply(self, pieces) -> None:
        """Run ``(mode, t0, t1, {control: value})`` pieces (braking wheels ignore u)."""
        segs = [Segment(a, b, mode, c.get("u1", 0.0), c.get("u2", 0.0)) for mode, a, b, c in pieces]
        self.sim.advance(segs)
        self.segments += segs

    def frame(self):
        return self.sim.result().to_frame()

    def result(self):
        """The plant's :class:`~wmr_ocp.hilare.plant.SimulationResult` so far."""
        return self.sim.result()


def patch_sensor(sc: Scenario) -> Callable:
    """The ``before_step`` hook that detects the scenario's patches (case 3)."""
    pending = list(sc.controller.detections)

    def hook(j, plant: ExactPlant, m) -> list[tuple[float, str, str]]:
        events = []
        for d in list(pending):
            x, y = plant.sim.z[0], plant.sim.z[1]
            if math.hypot(x - d.center[0], y - d.center[1]) < d.radius:
                m.patch_active[detection_slot(d)].set_value(1.0)
                events.append((plant.t, "detected", d.patch))
                pending.remove(d)
        return events

    return hook


def run_tables(run: ClosedLoopRun, sc: Scenario):
    """A finished run as tables: the trajectory (plant samples with each step's weights
    and status) and the events (regime changes; patch detected, entered, left)."""
    import pandas as pd

    res = run.plant.result()
    traj = step_frame(res.to_frame(), run.steps, MODES)
    ev = res.events_frame()
    env = [(t, "", what, name, "environment") for t, what, name in run.environment]
    for e in res.surface_events:  # entered / left, as environment events too
        kind = "entered" if e.to != "ground" else "left"
        env.append((e.t, e.wheel, kind, e.to if e.to != "ground" else e.from_, "environment"))
    ev = pd.concat([ev, pd.DataFrame(env, columns=ev.columns)], ignore_index=True)
    return traj, ev.sort_values("t", kind="stable")


def run_summary(run: ClosedLoopRun, sc: Scenario) -> dict:
    """The numbers of a finished run (``summary.json``): the plant's (regime events,
    energy), the errors at ``T``, the step times and the first step's starts."""
    res = run.plant.result()
    zf, target = np.array(res.final_state), np.array(sc.z_f)
    keep = [i for i, s in enumerate(STATE_NAMES) if s not in sc.free]
    times = np.array([r["solve_time_s"] for r in run.steps], dtype=float)
    return res.summary() | {
        "scenario": sc.name,
        "final_error": float(np.linalg.norm(zf[keep] - target[keep])),
        "position_error": float(np.hypot(zf[0] - target[0], zf[1] - target[1])),
        "wall_time_s": run.wall_time_s,
        "simulated_time_s": float(res.t[-1] - res.t[0]),
        "steps": len(run.steps),
        "failed_steps": int(sum(bool(r["fallback"]) for r in run.steps)),
        "mode": run.mode,
        # The real-time mode's converged steps: a failed QP rescued, an event replanned.
        # (Those that worked: a failed one falls back and is a failed step.)
        "rescued_steps": int(sum(r["solve"] == "rescued" and not r["fallback"] for r in run.steps)),
        "replanned_steps": int(
            sum(r["solve"] == "replanned" and not r["fallback"] for r in run.steps)
        ),
        # The cost (20)-(21) of what the plant did: exact torques, slip, terminal error.
        "closed_loop_cost": plant_cost(res, run.plant.segments, sc)["objective"],
        "median_step_s": float(np.median(times)),
        "max_step_s": float(np.max(times)),
        # The real-time figures: the steps after the first (which may be planned before
        # the robot starts, initial_plan_s), against their 0.1 s each.
        "p95_step_s": float(np.percentile(times[1:], 95)) if len(times) > 1 else None,
        "steps_after_first_s": float(np.sum(times[1:])),
        "translations": run.translations,
        "initial_plan_s": run.initial_plan_s,
        "start_strategy": run.start_strategy,
        "starts": [r.to_dict() for r in run.starts],
        "environment_events": [{"t": t, "event": w, "patch": n} for t, w, n in run.environment],
    }


def save_run(run: ClosedLoopRun, sc: Scenario, out: str | Path, tables=None) -> tuple:
    """Write ``trajectory.csv``, ``events.csv`` and ``summary.json`` (last) of a finished
    run, each atomically; ``tables`` are :func:`run_tables` of the run if made already.

    Returns
    -------
    (trajectory, events, summary)
    """
    out = Path(out)
    traj, ev = run_tables(run, sc) if tables is None else tables
    write_csv(out / "trajectory.csv", traj)
    write_csv(out / "events.csv", ev)
    summary = run_summary(run, sc)
    write_text(out / "summary.json", dumps_json(summary) + "\n")
    return traj, ev, summary


def _step_backend(solver: SolverConfig, extra: dict, capped: bool = False):
    """A backend of ``solver`` with ``extra`` options for the steps after the first
    (``capped``: a step that ends at its iteration limit is a real-time step)."""
    opts = solver.options | extra
    if REGISTRY[solver.name].plugin == "ipopt":
        opts = WARM_STEP_OPTIONS | opts
    return replace(solver, options=opts, warm_start=True, capped_step=capped).backend()


def run_mpc(
    sc: Scenario,
    solver: SolverConfig,
    out_dir: str | Path | None = None,
    steps: int | None = None,
    on_step: Callable[[dict], None] | None = None,
    solver_overrides: Callable[[int], dict] | None = None,
    window: int | None = None,
    realization: str = "duty_cycle",
    pin_past: bool = True,
    start: str | StartStrategy = DEFAULT_START,
    seed: int = 0,
    mode: str = "converged",
) -> ClosedLoopRun:
    """Run the shrinking-horizon MPC of scenario ``sc`` against the exact plant.

    Parameters
    ----------
    sc
        The scenario (horizon T, grid N, plant and controller friction, detections).
    solver
        Solver configuration; a warm-started CasADi backend is the intended use.
    out_dir
        Where ``steps.csv`` and ``trajectory.csv`` are written as the run goes.
    steps
        Stop after this many steps (all ``N`` by default).
    on_step
        Called with each step's log row (progress display).
    solver_overrides
        For tests: ``j -> options`` to apply at step ``j`` (e.g. an iteration limit of 1).
    window
        Receding window of this many intervals, shrinking at the end. None: the paper's
        shrinking horizon to ``T``.
    realization
        ``"duty_cycle"`` (paper III-E) or ``"sur"`` (sum-up rounding over the steps).
    pin_past
        Give the variables of past intervals equal bounds (a smaller NLP every step).
    start, seed
        Start strategy of the first, cold step; its time is ``initial_plan_s``.
    mode
        ``"converged"``: every step solved to convergence (warm-started); ``"rti"``:
        after the first step, one SQP iteration per step (the real-time iteration, the
        ``sqp`` solver with ``max_iter = 1``); ``"budget"``: after the first step, at
        most ``BUDGET_OPTIONS["max_iter"]`` iterations of ``solver`` per step, warm-started
        (a step that ends at the budget is used if it brought the constraint violation
        down, else rescued by a converged solve).
    """
    if sc.scheme != "midpoint":
        raise WmrOcpError(f"MPC needs the midpoint scheme (interval switching), got {sc.scheme!r}")
    if mode not in MODES_OF_LOOP:
        raise WmrOcpError(f"mode must be one of {', '.join(MODES_OF_LOOP)}, got {mode!r}")
    plugin = REGISTRY[solver.name].plugin
    rti, label = None, "real_time"
    if mode == "rti":
        rti = replace(
            solver_config("sqp", RTI_OPTIONS, warm_start=True, local_files=False),
            capped_step=True,
        ).backend()
    elif mode == "budget":
        # The solvers whose iteration cap is max_iter and whose capped status is IPOPT's
        # Maximum_Iterations_Exceeded (Uno's cap is max_iterations, Fatrop counts one more).
        if plugin not in ("ipopt", "sqpmethod"):
            raise WmrOcpError(
                f"the budget mode needs ipopt or sqp as the solver, got {solver.name!r}"
            )
        rti = _step_backend(solver, BUDGET_OPTIONS, capped=True)
    elif plugin == "ipopt" and solver.warm_start:
        # Converged steps after the first, warm IPOPT with its step options (a failed
        # one is rescued by the first step's backend).
        rti, label = _step_backend(solver, {}), "converged"
    m = build_wmr_model(sc)
    run = run_closed_loop(
        m,
        solver.backend(),
        ExactPlant(sc),
        steps=steps,
        window=window,
        realization=realization,
        start=start,
        seed=seed,
        formulation=sc.formulation,
        c4=sc.c4,
        before_step=patch_sensor(sc),
        on_step=on_step,
        out_dir=out_dir,
        solver_overrides=solver_overrides,
        pin_past=pin_past,
        rti_backend=rti,
        step_label=label,
    )
    run.mode = mode
    return run
