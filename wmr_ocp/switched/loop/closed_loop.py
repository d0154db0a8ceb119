"""Hybrid MPC in closed loop for any switched problem: a shrinking or receding horizon.

A :class:`ClosedLoop` drives a *plant* (:class:`~wmr_ocp.switched.loop.plants.Plant`) with
the solutions of a model discretized by the midpoint rule (its intervals can be switched
off by a Param). The model is built and translated once; :meth:`ClosedLoop.step` runs step
``j``:

1. calls ``before_step(j, plant, m)`` (a problem's own hook: the robot's patch sensor
   sets friction Params there) and records the events it reports;
2. sets the measured state as ``z0`` and switches off the intervals before ``t_j`` (and,
   with a receding window, those past it); the past intervals' variables are pinned by
   equal bounds, so the solver drops them and the NLP shrinks without a new translation;
3. solves: the first plan with a start strategy (:func:`~wmr_ocp.switched.solving.solve`),
   the later steps by the step policy (:mod:`~wmr_ocp.switched.loop.policies`: converged,
   budget or real-time iteration, with rescue and replanning);
4. applies the first active interval to the plant, its mode weights realized by the duty
   cycle (one sub-interval per mode, ``alpha_k h`` long), by sum-up rounding carried
   over the steps, or by CIA carried over the steps with a budget of switches for the
   run (:class:`~wmr_ocp.switched.solving.cia.RunningCIA`);
5. lets the policy prepare the next step (a real-time iteration's preparation phase).

A failed, limited or non-finite solve does not end the run: the step falls back to the
last good plan's interval and is flagged. An interrupt ends it: the interrupted solve is
never applied. With a :class:`~wmr_ocp.switched.loop.logs.RunLog`, ``steps.csv`` and
``trajectory.csv`` grow as each step finishes, so a stopped run can be read up to where it
stopped. :func:`run_closed_loop` makes the policy and the log and runs every step.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.registry import SolverConfig
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.loop.logs import RunLog, step_columns
from wmr_ocp.switched.loop.plancache import load_plan, plan_key, save_plan
from wmr_ocp.switched.loop.plants import Plant, plant_call
from wmr_ocp.switched.loop.policies import BUDGET_FRACTION, StepPolicy, make_policy
from wmr_ocp.switched.model import discretization, set_formulation
from wmr_ocp.switched.model.points import clip_to_bounds
from wmr_ocp.switched.solving.cia.running import RunningCIA
from wmr_ocp.switched.solving.continuation import DEFAULT_PENALTY_WEIGHTS, check_penalty_weights
from wmr_ocp.switched.solving.rounding import RunningRounding, duty_cycle_pieces
from wmr_ocp.switched.solving.starts import (
    DEFAULT_START,
    StartOutcome,
    StartRecord,
    parse_start,
)

REALIZATIONS = ("duty_cycle", "sur", "cia")
"""How fractional mode weights reach the plant:

* ``duty_cycle`` (the default): one sub-interval per mode, ``alpha_k h`` long (paper
  III-E);
* ``sur``: one mode per interval, by sum-up rounding carried over the steps;
* ``cia``: one mode per interval, by combinatorial integral approximation of the whole
  horizon at each step (the applied intervals fixed, the rest from the current plan),
  with at most ``max_switches`` switches over the run
  (:class:`~wmr_ocp.switched.solving.cia.RunningCIA`).
"""

PLAN_CACHE = ("off", "use", "refresh")
"""What the first plan does with the plan cache (:class:`ClosedLoop`'s ``plan_cache``)."""

TIME_BASES = ("seconds", "abstract")
"""What a problem's time is: wall-clock ``seconds`` (a robot scenario's: deadlines, late
steps and the measured delay apply) or ``abstract`` units (a problem file's unless it says
otherwise: no deadline, no late step; a step's compute time is recorded only)."""

DELAYS = ("none", "measured", "one-step")
"""How the computation time of a step reaches the plant:

* ``none``: the step's control is applied from ``t_j`` exactly, as if it took no time
  (the paper's ideal, and the default);
* ``measured``: the plant goes on with the previous control for the step's measured
  compute time, then switches to the step's own (column ``delay_s``). With
  ``compensate_delay`` (the default) the step is measured ``lead_s`` before its sample
  instant (the largest compute time of the last steps) and solves from the state its
  model predicts at the instant: a step ready within its lead applies its control from
  ``t_j`` (Diehl's delay compensation, :mod:`~wmr_ocp.switched.loop.predict`);
* ``one-step``: the step solves for the state one sample ahead (its first interval fixed
  to the control already sent, so the controller's model predicts the state at
  ``t_{j+1}``), and its control is applied at the next sample: a step has a whole sample
  to compute (Diehl's real-time iteration with delay compensation).

The first plan is computed before the plant starts (``initial_plan_s``): it has no delay.
"""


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
        Translations the first backend made (1 per structure: no rebuild per step).
    start_strategy : str
        The first step's start strategy.
    starts : list of StartRecord
        The first step's starts.
    policy : str
        How the steps after the first were solved (the step policy's name; ``mode`` in
        ``summary.json``).
    grid : tuple of float
        The model's exact time grid (step ``j`` runs on ``[grid[j], grid[j + 1]]``).
    pieces : list
        What the plant was sent, ``(mode, t0, t1, {control: value})`` one after the other
        (the applied schedule; ``schedule.csv`` of a problem file's run).
    time_base : {"seconds", "abstract"}
        What the problem's time is (:data:`TIME_BASES`): wall-clock seconds (deadlines,
        late steps and the measured delay apply) or the problem's own units (a step's
        compute time is recorded and changes nothing).
    delay : str
        How the steps' compute time reached the plant (:data:`DELAYS`).
    delay_compensated : bool
        The ``measured`` delay was compensated (each step measured ahead of its instant,
        the state predicted there); False where it was asked for but the declaration has
        regimes or a field the prediction cannot evaluate at any time.
    plan_cached : bool
        The first plan was a stored one (:mod:`~wmr_ocp.switched.loop.plancache`).
    realization : str
        How the weights reached the plant (:data:`REALIZATIONS`).
    max_switches : int or None
        The switch budget of the ``cia`` realization (None: none).
    applied_switches : int
        Changes of the applied mode over the run (for the duty cycle, within the
        intervals too).
    realization_s : float
        The time of the ``cia`` realization's solves (not part of the step times).
    realization_statuses : dict of str to int
        How many of the ``cia`` realization's solves ended in each status (at
        ``time_limit`` the incumbent was applied, within the budget all the same).
    """

    plant: object
    steps: list[dict] = field(default_factory=list)
    environment: list[tuple[float, str, str]] = field(default_factory=list)
    wall_time_s: float = 0.0
    initial_plan_s: float = 0.0
    translations: int = 0
    start_strategy: str = ""
    starts: list[StartRecord] = field(default_factory=list)
    policy: str = "converged"
    grid: tuple[float, ...] = ()
    delay: str = "none"
    delay_compensated: bool = False
    plan_cached: bool = False
    realization: str = "duty_cycle"
    max_switches: int | None = None
    applied_switches: int = 0
    realization_s: float = 0.0
    realization_statuses: dict = field(default_factory=dict)
    time_base: str = "seconds"
    pieces: list = field(default_factory=list)

    def summary(self) -> dict:
        """The numbers of the run any problem has (``summary.json``): steps, failed
        (fallen back), rescued and replanned steps, step times, translations, the first
        plan's time, strategy and starts, and how the weights were realized (the
        realization, its switch budget, the switches applied, the ``cia`` solves' time
        and statuses). The real-time figures are those of the steps after the first,
        which may be planned before the plant starts."""
        rows = self.steps
        times = np.array([r["solve_time_s"] for r in rows], dtype=float)
        return {
            "steps": len(rows),
            "failed_steps": int(sum(bool(r["fallback"]) for r in rows)),
            "mode": self.policy,
            # The converged solves of a real-time policy (those that worked: a failed one
            # falls back, and is a failed step).
            "rescued_steps": int(sum(r["solve"] == "rescued" and not r["fallback"] for r in rows)),
            "replanned_steps": int(
                sum(r["solve"] == "replanned" and not r["fallback"] for r in rows)
            ),
            "wall_time_s": self.wall_time_s,
            # Of the steps after the first, as the p95 and the max (the first plan may
            # take long before the plant starts; with it the median could exceed the p95).
            "median_step_s": float(np.median(times[1:] if len(times) > 1 else times))
            if len(times)
            else None,
            "max_step_s": float(np.max(times)) if len(times) else None,
            "p95_step_s": float(np.percentile(times[1:], 95)) if len(times) > 1 else None,
            "max_step_after_first_s": float(np.max(times[1:])) if len(times) > 1 else None,
            "time_base": self.time_base,
            "delay": self.delay,
            "delay_compensated": self.delay_compensated,
            "late_steps": int(sum(bool(r["late"]) for r in rows)),
            "steps_after_first_s": float(np.sum(times[1:])),
            "translations": self.translations,
            "initial_plan_s": self.initial_plan_s,
            "plan_cached": self.plan_cached,
            "start_strategy": self.start_strategy,
            "starts": [r.to_dict() for r in self.starts],
            "realization": self.realization,
            "max_switches": self.max_switches,
            "applied_switches": self.applied_switches,
            "realization_s": self.realization_s,
            "realization_statuses": dict(self.realization_statuses),
        }


def interval_plan(m: pyo.Block, j: int) -> tuple[np.ndarray, dict[tuple[str, str], float]]:
    """Mode weights (in the order of ``m.K``) and controls of interval ``j``."""
    t = discretization(m).first_points[j]
    alpha = np.array([pyo.value(m.alpha[k, t]) for k in m.K])
    return alpha, {(k, c): float(pyo.value(m.u[k, c, t])) for k, c in m.KU}


def _split(pieces: list, cut: float) -> tuple[list, list]:
    """Pieces ``(mode, t0, t1, controls)`` up to ``cut``, and those after it (a piece
    across it in two)."""
    now, rest = [], []
    for mode, a, b, u in pieces:
        if b <= cut:
            now.append((mode, a, b, u))
        elif a >= cut:
            rest.append((mode, a, b, u))
        else:
            now.append((mode, a, cut, u))
            rest.append((mode, cut, b, u))
    return now, rest


def _pin(v, x: float) -> None:
    v.setlb(x)
    v.setub(x)
    v.set_value(x)


def _predictable(m) -> bool:
    """Whether the measured delay's prediction has a model: a declaration without regimes
    (whose fields are the plant's own to predict)."""
    ocp = getattr(m, "ocp", None)
    return ocp is not None and getattr(ocp, "regimes", None) is None


class ClosedLoop:
    """A closed loop of a discretized model and a plant, one step at a time.

    Parameters
    ----------
    m
        A model discretized by the midpoint rule (its intervals can be switched off).
    plant
        The plant (:class:`~wmr_ocp.switched.loop.plants.Plant`).
    policy
        How each step is solved (:func:`~wmr_ocp.switched.loop.policies.make_policy`).
    start, seed
        Start strategy of the first plan (``linear``, ``penalty``, ``multistart:K``,
        ``auto[:K]``).
    formulation, penalty_weights
        State equations ``"hard"`` or the penalty continuation (on the first plan; the
        later steps solve at the last weight).
    window
        Receding window of this many intervals (shrinking at the end); None: shrink to T.
    realization
        One of :data:`REALIZATIONS`.
    max_switches
        The ``cia`` realization's budget: at most this many switches over the run
        (None: no limit).
    before_step
        ``before_step(j, plant, m) -> [(t, event, name), ...]``, called before each solve;
        an event makes a real-time policy replan the step.
    log
        Where each step is written as it finishes (:class:`RunLog`), or None.
    pin_past
        Pin the past intervals' variables by equal bounds (False: keep them free).
    delay
        One of :data:`DELAYS`.
    compensate_delay
        With the ``measured`` delay: measure each step ahead of its sample instant by
        the expected compute time and solve from the state predicted at the instant
        (:mod:`~wmr_ocp.switched.loop.predict`; for a model of a declaration without
        regimes). False: measure at the instant, the control held for the whole
        compute time.
    deadline
        The longest compute time of a step after the first [s] (None: the interval's
        length, the sample). A step that misses it is *late*: the previous plan's
        interval is applied instead of its own (its result still serves the next step).
        ``math.inf``: no deadline. A part of it
        (:data:`~wmr_ocp.switched.loop.policies.BUDGET_FRACTION`) is the time a real-time
        step with a preparation phase may go on iterating (:meth:`StepPolicy.step
        <wmr_ocp.switched.loop.policies.StepPolicy.step>`).
    plan_cache
        One of :data:`PLAN_CACHE`: ``"off"`` (the default), ``"use"`` (the first plan
        is taken from the plan cache when it holds one of the same model, data,
        strategy and solver, and stored there when it is solved) or ``"refresh"``
        (solved again, and stored).
    """

    def __init__(
        self,
        m: pyo.Block,
        plant: Plant,
        policy: StepPolicy,
        *,
        start=DEFAULT_START,
        seed: int = 0,
        formulation: str = "hard",
        penalty_weights: Sequence[float] = DEFAULT_PENALTY_WEIGHTS,
        window: int | None = None,
        realization: str = "duty_cycle",
        before_step: Callable | None = None,
        log: RunLog | None = None,
        pin_past: bool = True,
        delay: str = "none",
        deadline: float | None = None,
        plan_cache: str = "off",
        max_switches: int | None = None,
        compensate_delay: bool = True,
        time_base: str = "seconds",
    ) -> None:
        if time_base not in TIME_BASES:
            raise WmrOcpError(
                f"time_base must be one of {', '.join(TIME_BASES)}, got {time_base!r}"
            )
        if time_base == "abstract" and (delay == "measured" or deadline is not None):
            # both are wall-clock seconds against the problem's time
            what = "the measured delay" if delay == "measured" else "a deadline"
            raise WmrOcpError(
                f"{what} compares compute seconds with the problem's time, which is abstract "
                "here; say that its time is wall-clock seconds (META['time'] = 'seconds', "
                "or --time seconds)"
            )
        self.time_base = time_base
        self.free_time = getattr(getattr(m, "ocp", None), "free_time", None) is not None
        if self.free_time:
            # Each step's plan sets the length of the intervals still to come (T_f / N
            # each): the clock moves with the plans. What needs the steps' times before
            # they are planned is not built for it (said, not ignored).
            bad = [
                f"{name} {value!r}"
                for name, value, ok in (
                    ("delay", delay, delay == "none"),
                    ("realization", realization, realization != "cia"),
                    (
                        "policy",
                        getattr(policy, "name", policy),
                        getattr(policy, "name", "") != "rti",
                    ),
                )
                if not ok
            ]
            if bad:
                raise WmrOcpError(
                    "a closed loop with a free final time (SwitchedOCP.free_time) runs with "
                    "delay 'none', the realizations duty_cycle or sur and the policies "
                    f"converged or budget; got {', '.join(bad)}"
                )
        if plan_cache not in PLAN_CACHE:
            raise WmrOcpError(
                f"plan_cache must be one of {', '.join(PLAN_CACHE)}, got {plan_cache!r}"
            )
        if realization not in REALIZATIONS:
            raise WmrOcpError(
                f"realization must be one of {', '.join(REALIZATIONS)}, got {realization!r}"
            )
        if max_switches is not None and realization != "cia":
            raise WmrOcpError(
                f"max_switches is the budget of the realization 'cia', not of {realization!r}"
            )
        if window is not None and (
            isinstance(window, bool) or not isinstance(window, int) or window < 1
        ):
            raise WmrOcpError(f"window must be an integer >= 1 (intervals), got {window!r}")
        if not isinstance(plant, Plant):
            raise WmrOcpError(
                "the plant must have t, state(), apply(pieces) and frame() (the Plant "
                f"protocol), got {type(plant).__name__}"
            )
        if delay not in DELAYS:
            raise WmrOcpError(f"delay must be one of {', '.join(DELAYS)}, got {delay!r}")
        if not isinstance(compensate_delay, bool):
            raise WmrOcpError(f"compensate_delay must be True or False, got {compensate_delay!r}")
        if deadline is not None and (
            isinstance(deadline, bool) or not (isinstance(deadline, int | float) and deadline > 0)
        ):
            raise WmrOcpError(f"deadline must be a number of seconds > 0, got {deadline!r}")
        if not isinstance(policy, StepPolicy):
            raise WmrOcpError(
                "policy must be a StepPolicy (make_policy(name, solver)), got "
                f"{type(policy).__name__}"
            )
        penalty_weights = check_penalty_weights(formulation, penalty_weights)
        disc = discretization(m)
        if not disc.switchable:
            raise WmrOcpError(
                "the closed loop needs a model discretized by the midpoint rule (its "
                f"intervals can be switched off), got {disc.scheme!r}"
            )
        self.strategy = parse_start(start, seed=seed)
        if self.strategy.kind == "grid":
            raise WmrOcpError(
                "the grid start strategy is for open-loop solves; use linear, penalty or "
                "multistart:K or auto[:K] for the first MPC step"
            )
        self.m, self.plant, self.policy, self.log = m, plant, policy, log
        self.formulation, self.penalty_weights = formulation, tuple(penalty_weights)
        self.window, self.realization = window, realization
        self.before_step, self.pin_past = before_step, pin_past
        self.delay, self.deadline = delay, deadline
        self.plan_cache = plan_cache
        self.disc = disc
        # The exact grid t_j = j T / N: the plant's pieces end on it, so the plant is at
        # t_j when step j starts, for every N (the points of m.t are the same numbers).
        self.times = list(disc.grid)
        # The physical instants of the steps: the grid, or under a free final time the
        # clock the plans set (re-planned steps move the instants still to come).
        self.clock = list(disc.grid)
        self.modes = list(m.K)
        self.columns = step_columns(self.modes, list(m.KU))
        self.run = ClosedLoopRun(
            plant=plant,
            grid=self.clock if self.free_time else disc.grid,
            policy=policy.name,
            delay=delay,
            realization=realization,
            max_switches=max_switches,
            time_base=time_base,
        )
        self.j = 0
        self._last_good: list | None = None
        self._pending = None  # one-step delay: the control sent for the next interval
        self._last_piece = None  # measured delay: what the plant runs until the new one
        # The measured delay's compensation: each measurement `lead` ahead of its sample
        # instant, the state predicted to it (StatePredictor); the pieces still to run.
        self._predictor = None
        if compensate_delay and delay == "measured" and _predictable(m):
            from wmr_ocp.errors import UserCodeError
            from wmr_ocp.switched.loop.predict import StatePredictor

            try:
                self._predictor = StatePredictor(m)
            except UserCodeError:  # a field the plant's time cannot be given to
                self._predictor = None
        self.run.delay_compensated = self._predictor is not None
        self._lead, self._remainder = 0.0, []
        self._rounder = RunningRounding(len(self.modes))
        self._cia = None
        if realization == "cia":  # (checks max_switches)
            self._cia = RunningCIA(np.diff(disc.grid), len(self.modes), max_switches)
        self._applied_mode: str | None = None
        first_u = {(k, c): clip_to_bounds(m.u[k, c, disc.first_points[0]], 0.0) for k, c in m.KU}
        self._fallback = (np.eye(len(self.modes))[-1], first_u)  # the last mode, controls 0
        set_formulation(m, formulation)

    @property
    def done(self) -> bool:
        """Whether every interval has been applied."""
        return self.j >= self.disc.N

    def _measure(self, j: int, z: np.ndarray) -> None:
        """The state ``z`` into the model: ``z0``, the intervals on, the past pinned."""
        m, times = self.m, self.times
        for s, v in zip(m.S, z, strict=True):
            m.z0[s].set_value(float(v))
        for i, t in enumerate(times[1:]):
            on = i >= j and (self.window is None or i < j + self.window)
            m.interval_on[t].set_value(1.0 if on else 0.0)
        # The switched-off points carry the measured state (a consistent start).
        for t in times[: j + 1]:
            for s, v in zip(m.S, z, strict=True):
                if self.pin_past:  # bounds first, so the value never lies outside them
                    _pin(m.z[s, t], float(v))
                else:
                    m.z[s, t].set_value(float(v))
        if self.pin_past:
            # Exact values (one mode, controls at 0): their rows hold exactly, and the
            # solver layer checks rows without a free variable instead of solving. Only
            # the interval that has just passed: the earlier ones stay pinned.
            for _, _, pts in self.disc.elements[max(j - 1, 0) : j]:
                for t in pts:
                    for n, k in enumerate(self.modes):
                        _pin(m.alpha[k, t], 1.0 if n == 0 else 0.0)
                    for k, c in m.KU:
                        _pin(m.u[k, c, t], clip_to_bounds(m.u[k, c, t], 0.0))
        if self.delay == "one-step" and self._pending is not None:
            # Interval j runs the control sent at the last step: fixed, the model
            # integrates the measured state to t_{j+1}, and the solve plans from there.
            self._pin_interval(j, *self._pending)

    def _pin_interval(self, j: int, alpha, controls: dict) -> None:
        """Pin interval ``j``'s weights and controls (a control already sent)."""
        m = self.m
        for t in self.disc.elements[j][2]:
            for k, a in zip(self.modes, alpha, strict=True):
                _pin(m.alpha[k, t], float(a))
            for (k, c), v in controls.items():
                _pin(m.u[k, c, t], v)

    def _first_plan(self, j: int) -> StartOutcome:
        """The first plan: from the plan cache (step 0, when it is on and holds one), or
        solved with the start strategy (and stored)."""
        key = None
        if j == 0 and self.plan_cache != "off":
            t0 = time.perf_counter()
            cfg = self.policy.first_config(j)
            key = plan_key(self.m, cfg, self.strategy, self.formulation, self.penalty_weights)
            stored = load_plan(key) if self.plan_cache == "use" else None
            if stored is not None:
                self.policy.use_plan(self.m, stored.values, stored.multipliers)
                res = replace(stored.outcome.result, wall_time_s=time.perf_counter() - t0)
                self.run.plan_cached = True
                return replace(stored.outcome, result=res)
        outcome = self.policy.first(
            self.m, j, self.strategy, self.formulation, self.penalty_weights
        )
        if key is not None and outcome.result.success:
            save_plan(key, self.m, outcome, self.policy.latest)
        return outcome

    def _solve(self, j: int, events: list) -> tuple[SolveResult, str]:
        if self._last_good is None:
            outcome = self._first_plan(j)
            if j == 0:
                self.run.initial_plan_s = outcome.result.wall_time_s
                self.run.start_strategy = str(self.strategy)
                self.run.starts = outcome.records
            return outcome.result, "converged"
        limit = self._limit(j)
        solved = self.policy.step(self.m, j, bool(events), budget_s=BUDGET_FRACTION * limit)
        return solved.result, solved.how

    def _limit(self, j: int) -> float:
        """Step ``j``'s deadline: the sample, or the ``deadline`` option; none in abstract
        time (a step's compute time then changes nothing: the budget policy iterates to
        its iteration limit, not to a share of the sample)."""
        if self.time_base == "abstract":
            return math.inf
        return (self.clock[j + 1] - self.clock[j]) if self.deadline is None else self.deadline

    def step(self) -> dict:
        """Run the next step; returns its row (the columns of ``steps.csv``)."""
        if self.done:
            raise WmrOcpError(f"the closed loop has run all {self.disc.N} steps")
        j, m = self.j, self.m
        hook = self.before_step
        events = list(hook(j, self.plant, m) or ()) if hook is not None else []
        self.run.environment += events
        # The step's time runs from its measurement: the state into the model (predicted
        # to t_j when it was measured ahead of it) and the solve.
        t0 = time.perf_counter()
        lead = self._lead
        z = self._measured(j)
        if lead > 0 and self._remainder:
            zp = self._predictor.state(z, self._remainder, self.clock[j] - self.clock[j - 1])
            # (a prediction that overflowed is no prediction: the measured state serves)
            z = zp if np.all(np.isfinite(zp)) else z
        self._measure(j, z)
        measure_s = time.perf_counter() - t0
        before = self._last_good  # the plan this step's solve may replace
        res, how = self._solve(j, events)
        step_s = res.wall_time_s + measure_s
        ok = res.success
        if ok:
            self._last_good = [interval_plan(m, i) for i in range(self.disc.N)]
            if self.free_time:
                self._scale_good = float(pyo.value(m.time_scale))
        # A step after the first must be ready by its deadline; the first plan is made
        # before the plant starts. A late step's plan is not applied (it came too late
        # for this interval), but it is the plan of the steps after it.
        limit = self._limit(j)
        late = j > 0 and step_s > limit
        ready = self._last_good if ok and not late else before
        if self.free_time and ready is not None:
            # the plan's interval length from here on: its T_f / N
            scale = self._scale_good
            self.clock[j + 1 :] = [
                self.clock[j] + (t - self.times[j]) * scale for t in self.times[j + 1 :]
            ]
        t_j, t_next = self.clock[j], self.clock[j + 1]
        h = t_next - t_j
        if self.delay == "one-step" and j > 0:
            alpha, controls = self._pending
        else:
            alpha, controls = ready[j] if ready is not None else self._fallback
        if self.delay == "one-step":
            nxt = ready if j > 0 else self._last_good
            last = j + 1 >= self.disc.N or nxt is None
            self._pending = self._fallback if last else nxt[j + 1]
        if self.realization == "sur":
            alpha = self._rounder.step(alpha, h)
        elif self.realization == "cia":
            alpha = self._cia.step(alpha, self._future(ready, j))
            self.run.realization_s = self._cia.time_s
            self.run.realization_statuses = self._cia.statuses
        delay_s = 0.0
        if self.delay == "measured" and j > 0 and not late:
            # Measured `lead` before t_j, the control is late by what the step took more.
            delay_s = min(max(step_s - lead, 0.0), h)
        pieces = self._pieces(alpha, controls, t_j, t_next, delay_s)
        prepare_s = 0.0
        if j + 1 < self.disc.N:
            # After the control went out, as in real time while the plant runs: the
            # policy's preparation of the next step (a real-time iteration's). Iterations
            # there plan from what the plant was sent, not from the plan.
            if self.policy.iterates_next:
                self._pin_interval(j, alpha, controls)
                if self.delay == "one-step" and self._pending is not None:
                    self._pin_interval(j + 1, *self._pending)  # sent for the next one
            t_prep = time.perf_counter()
            self.policy.prepare_next(m)
            prepare_s = time.perf_counter() - t_prep
        self._settle_next(j, lead, step_s, prepare_s, pieces)
        self._last_piece = pieces[-1]
        row = {
            "step": j,
            "t": t_j,
            "status": res.status,
            "normalized": res.normalized,
            "iterations": res.iterations,
            "solve_time_s": step_s,
            "objective": res.objective,
            "fallback": not ok,
            "solve": how,
            **{f"alpha_{k}": float(a) for k, a in zip(self.modes, alpha, strict=True)},
            **{f"{c}_{k}": v for (k, c), v in controls.items()},
            "late": late,
            "delay_s": delay_s,
            "lead_s": lead,
        }
        self.run.steps.append(row)
        if self.log is not None:
            self.log.write(self.plant, self.run.steps)
        self.j += 1
        return row

    def _measured(self, j: int) -> np.ndarray:
        """The plant's state at step ``j``, checked: one finite number per state (a
        plant's error named with the plant and the step, not a Pyomo or zip() one)."""
        name = type(self.plant).__name__
        with plant_call(self.plant, "state", f"at step {j}"):
            raw = self.plant.state()
        if np.iscomplexobj(raw):
            raise WmrOcpError(f"the plant ({name}) gave a complex state at step {j}: {raw!r}")
        try:
            z = np.asarray(raw, dtype=float).ravel()
        except (TypeError, ValueError) as exc:
            raise WmrOcpError(
                f"the plant ({name}) gave a state that is not numbers at step {j}: {exc}"
            ) from exc
        n = len(self.m.S)
        if z.shape != (n,):
            raise WmrOcpError(
                f"the plant ({name}) gave {z.size} state values at step {j}; the model has "
                f"{n} ({', '.join(self.m.S)})"
            )
        bad = [f"{s} = {v}" for s, v in zip(self.m.S, z, strict=True) if not np.isfinite(v)]
        if bad:
            raise WmrOcpError(
                f"the plant ({name}) gave a state that is not finite at step {j} "
                f"(t = {self.clock[j]:g}): {', '.join(bad)}"
            )
        return z

    def _settle_next(self, j, lead, step_s, prepare_s, pieces) -> None:
        """Run the plant up to the next step's measurement: ``lead`` (the predictor's)
        before the next instant, but not before this step and its preparation are done
        (one computer: it measures when it is free); the rest of the pieces after it."""
        t_j, t_next = self.clock[j], self.clock[j + 1]
        if self._predictor is not None and j > 0:
            self._predictor.record(step_s)
        cut = t_next
        if self._predictor is not None and j + 1 < self.disc.N:
            want = t_next - self._predictor.lead(self.clock[j + 2] - t_next)
            # The first plan, and the step backend's set-up after it (its translation on
            # first use), are made before the plant starts: their time does not count.
            free = t_j - lead + step_s + prepare_s if j > 0 else t_j
            cut = min(max(want, free), t_next)
        self._lead = t_next - cut
        now, self._remainder = _split([*self._remainder, *pieces], cut)
        self._apply(now, j)

    def _apply(self, pieces: list, j: int) -> None:
        """Run pieces on the plant (in step ``j``), counting the switches of the applied
        mode."""
        if not pieces:
            return
        with plant_call(self.plant, "apply", f"at step {j} (from t = {pieces[0][1]:g})"):
            self.plant.apply(pieces)
        self.run.pieces.extend(pieces)
        for mode, *_ in pieces:
            if self._applied_mode is not None and mode != self._applied_mode:
                self.run.applied_switches += 1
            self._applied_mode = mode

    def settle(self) -> None:
        """Run the rest of the last step's interval now (the measured delay's loop stops
        the plant where the next step is measured, up to half an interval before its
        instant): the plant is then at the instant, and the next step is measured there.
        :meth:`run_steps` does this when it has run its steps."""
        rest, self._remainder = self._remainder, []
        self._lead = 0.0
        self._apply(rest, len(self.run.steps) - 1)

    def _pieces(self, alpha, controls: dict, t_j: float, t_next: float, delay_s: float):
        """Interval ``j``'s pieces: the held control for ``delay_s``, then the step's own
        (its weights laid out by the duty cycle over the rest)."""
        h = t_next - t_j

        def own(start):
            return [
                (self.modes[k], a, b, {c: v for (kk, c), v in controls.items()
                                       if kk == self.modes[k]})
                for k, a, b in duty_cycle_pieces(alpha, start, t_next)
            ]  # fmt: skip

        if delay_s <= 0 or self._last_piece is None:
            return own(t_j)
        mode, _, _, held = self._last_piece
        if delay_s >= h:  # the step's control never reached this interval
            return [(mode, t_j, t_next, held)]
        return [(mode, t_j, t_j + delay_s, held), *own(t_j + delay_s)]

    def _future(self, ready, j: int) -> list:
        """The plan's weights after interval ``j`` (within the window), for the ``cia``
        realization."""
        plan = ready if ready is not None else self._last_good
        if plan is None:
            return []
        end = self.disc.N if self.window is None else min(self.disc.N, j + self.window)
        return [plan[i][0] for i in range(j + 1, end)]

    def check_steps(self, steps: int | None) -> int:
        """The number of steps ``run_steps(steps)`` runs.

        Raises
        ------
        WmrOcpError
            For a count outside 1..(steps left).
        """
        left = self.disc.N - self.j
        n = left if steps is None else steps
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= left:
            raise WmrOcpError(
                f"steps must be an integer in 1..{left} (the intervals left), got {steps!r}"
            )
        return n

    def run_steps(
        self, steps: int | None = None, on_step: Callable[[dict], None] | None = None
    ) -> ClosedLoopRun:
        """Run ``steps`` steps (all that are left by default) and close the log.

        Raises
        ------
        WmrOcpError
            For a count outside 1..(steps left).
        """
        n = self.check_steps(steps)
        t0 = time.perf_counter()
        try:
            for _ in range(n):
                row = self.step()
                if on_step is not None:
                    on_step(row)
        except BaseException:
            if self.log is not None:
                # Stopped between a step's row and its trajectory (an interrupt): both
                # files end at the last finished step. The interrupt (or fault) is said.
                self.log.close(self.plant, self.run.steps, quiet=True)
            raise
        self.settle()  # the plant to the end of the last interval run
        if self.log is not None:
            self.log.close(self.plant, self.run.steps)
        self.run.wall_time_s += time.perf_counter() - t0
        self.run.translations = self.policy.translations
        return self.run


LOOP_OPTIONS = tuple(
    p
    for p in inspect.signature(ClosedLoop.__init__).parameters
    if p not in ("self", "m", "plant", "policy")
)
"""The keyword options of :class:`ClosedLoop` that :func:`run_closed_loop` passes on."""


def run_closed_loop(
    m: pyo.Block,
    solver: SolverConfig | Backend,
    plant: Plant,
    *,
    policy: str | StepPolicy = "converged",
    steps: int | None = None,
    out_dir: str | Path | None = None,
    on_step: Callable[[dict], None] | None = None,
    step_options: Callable[[int], dict] | None = None,
    **options,
) -> ClosedLoopRun:
    """The whole closed loop of ``m`` against ``plant`` (see the module's text).

    Parameters
    ----------
    m
        A model discretized by the midpoint rule.
    solver
        The solver (a configuration, or a backend: its configuration is used).
    plant
        The plant.
    policy
        The step policy: ``converged``, ``budget`` or ``rti``
        (:func:`~wmr_ocp.switched.loop.policies.make_policy`), or one made already (then
        ``step_options`` are its own).
    steps
        Stop after this many steps (all intervals by default).
    out_dir
        Where ``steps.csv`` and ``trajectory.csv`` are written as the run goes.
    on_step
        Called with each step's row.
    step_options
        ``j -> options`` for the solves of step ``j`` (see
        :class:`~wmr_ocp.switched.loop.policies.StepPolicy`).
    **options
        Those of :class:`ClosedLoop` (``start``, ``seed``, ``formulation``,
        ``penalty_weights``, ``window``, ``realization``, ``max_switches``,
        ``before_step``, ``pin_past``, ``delay``, ``deadline``).
    """
    if not isinstance(solver, SolverConfig | Backend):
        raise WmrOcpError(
            "solver must be a SolverConfig (solver_config('ipopt')) or a backend, got "
            f"{type(solver).__name__}"
        )
    if unknown := sorted(set(options) - set(LOOP_OPTIONS)):
        raise WmrOcpError(
            f"run_closed_loop: unknown option {unknown[0]!r}; allowed: {', '.join(LOOP_OPTIONS)}"
        )
    config = solver if isinstance(solver, SolverConfig) else solver.config
    if isinstance(policy, str):
        policy = make_policy(policy, config, step_options)
    loop = ClosedLoop(m, plant, policy, **options)
    loop.check_steps(steps)  # every argument checked before a file is made
    if out_dir is not None:
        loop.log = RunLog(out_dir, loop.columns, loop.clock, loop.modes)
    return loop.run_steps(steps, on_step)
