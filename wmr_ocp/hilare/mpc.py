"""Hybrid MPC of the Hilare robot in closed loop against its exact plant (paper IV-D).

The loop itself is the generic one (:func:`wmr_ocp.switched.loop.run_closed_loop`, with
its step policies); this module gives it the robot's parts:

* :class:`ExactPlant`, the exact hybrid plant behind the loop's plant interface (the
  duty cycle's pieces become :class:`~wmr_ocp.hilare.plant.Segment` objects);
* :func:`patch_sensor`, the ``before_step`` hook of case 3: when the robot's distance to
  a patch's centre first falls below the detection radius, the controller model's slot of
  that patch is switched on (a Param, so the model is never rebuilt).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.config import MODES, STATE_NAMES, Scenario
from wmr_ocp.hilare.controller import build_wmr_model, detection_slot, plant_cost
from wmr_ocp.hilare.plant import HybridPlant, Segment
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import write_csv, write_text
from wmr_ocp.switched.backends import SolverConfig
from wmr_ocp.switched.loop import (
    ClosedLoopRun,
    StepPolicy,
    make_policy,
    run_closed_loop,
    step_columns,
    step_frame,
)
from wmr_ocp.switched.solving import DEFAULT_START, StartStrategy

STEP_COLUMNS = tuple(
    step_columns(MODES, [(k, f"u{i}") for k in MODES for i in (1, 2) if k[i - 1] == "p"])
)
"""The columns of ``steps.csv`` (a public interface)."""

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
    energy), the errors at ``T``, the closed loop's cost, and the loop's own numbers
    (:meth:`~wmr_ocp.switched.loop.ClosedLoopRun.summary`: steps, step times, starts)."""
    res = run.plant.result()
    zf, target = np.array(res.final_state), np.array(sc.z_f)
    keep = [i for i, s in enumerate(STATE_NAMES) if s not in sc.free]
    # The cost (20)-(21) of what the plant did (exact torques, slip, terminal error),
    # beside the first plan's objective, the same cost of the plan.
    cost = plant_cost(res, run.plant.segments, sc)["objective"]
    plan = run.steps[0]["objective"] if run.steps else None
    return (
        res.summary()
        | {
            "scenario": sc.name,
            "final_error": float(np.linalg.norm(zf[keep] - target[keep])),
            "position_error": float(np.hypot(zf[0] - target[0], zf[1] - target[1])),
            "simulated_time_s": float(res.t[-1] - res.t[0]),
            "closed_loop_cost": cost,
            "plan_objective": plan,
            "cost_ratio": cost / plan if plan else None,
        }
        | run.summary()
        | {
            "environment_events": [{"t": t, "event": w, "patch": n} for t, w, n in run.environment],
        }
    )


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


def run_mpc(
    sc: Scenario,
    solver: SolverConfig,
    out_dir: str | Path | None = None,
    steps: int | None = None,
    on_step: Callable[[dict], None] | None = None,
    step_options: Callable[[int], dict] | None = None,
    window: int | None = None,
    realization: str = "duty_cycle",
    pin_past: bool = True,
    start: str | StartStrategy = DEFAULT_START,
    seed: int = 0,
    policy: str | StepPolicy = "converged",
    delay: str = "none",
    deadline: float | None = None,
    plan_cache: str = "off",
    max_switches: int | None = None,
    compensate_delay: bool = True,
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
    step_options
        ``j -> options`` for the solves of step ``j`` (the tests force failures so).
    window
        Receding window of this many intervals, shrinking at the end. None: the paper's
        shrinking horizon to ``T``.
    realization
        ``"duty_cycle"`` (paper III-E), ``"sur"`` (sum-up rounding over the steps) or
        ``"cia"`` (CIA over the steps, with at most ``max_switches`` switches in the run).
    max_switches
        The switch budget of the ``cia`` realization (None: no limit).
    pin_past
        Give the variables of past intervals equal bounds (a smaller NLP every step).
    start, seed
        Start strategy of the first, cold step; its time is ``initial_plan_s``.
    policy
        The step policy (:data:`~wmr_ocp.switched.loop.POLICIES`): ``converged``,
        ``budget`` or ``rti`` (:mod:`wmr_ocp.switched.loop.policies`), or one made
        already by :func:`~wmr_ocp.switched.loop.make_policy` (then ``step_options`` are
        its own).
    delay, deadline, compensate_delay
        How a step's compute time reaches the plant, the time a step may take, and
        whether the ``measured`` delay is compensated
        (:class:`~wmr_ocp.switched.loop.ClosedLoop`).
    plan_cache
        ``"off"``, ``"use"`` or ``"refresh"``: the first plan from and into the plan
        cache (:mod:`wmr_ocp.switched.loop.plancache`; the command line's ``run`` uses
        it, ``--fresh-plan`` refreshes it).
    """
    if sc.scheme != "midpoint":
        raise WmrOcpError(f"MPC needs the midpoint scheme (interval switching), got {sc.scheme!r}")
    made = policy if isinstance(policy, StepPolicy) else make_policy(policy, solver, step_options)
    m = build_wmr_model(sc)
    return run_closed_loop(
        m,
        solver,
        ExactPlant(sc),
        policy=made,
        steps=steps,
        out_dir=out_dir,
        on_step=on_step,
        window=window,
        realization=realization,
        start=start,
        seed=seed,
        formulation=sc.formulation,
        penalty_weights=sc.c4,
        before_step=patch_sensor(sc),
        pin_past=pin_past,
        delay=delay,
        deadline=deadline,
        plan_cache=plan_cache,
        max_switches=max_switches,
        compensate_delay=compensate_delay,
    )
