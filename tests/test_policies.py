"""The closed loop's step policies without a solver: fallback, rescue, replanning and the
hand-over of multipliers, with a scripted backend (the tests with real solvers are in
test_mpc.py and test_generic.py)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from wmr_ocp.switched import (
    Backend,
    ClosedLoop,
    Plant,
    SolveResult,
    StepPolicy,
    SwitchedOCP,
    build_model,
    discretize,
    initialize_linear,
    solver_config,
)
from wmr_ocp.switched.loop import RunLog

from .conftest import one_third_ocp


class Clock:
    """The step the loop is at (set by its before_step hook), read by the fakes."""

    def __init__(self, events_at=()) -> None:
        self.j = 0
        self.events_at = set(events_at)

    def hook(self, j, plant, m):
        self.j = j
        return [(plant.t, "detected", "ice")] if j in self.events_at else []


class FakeBackend:
    """A backend whose solves succeed or fail as scripted, per step of the loop."""

    def __init__(self, name: str, clock: Clock, fail_at=()) -> None:
        self.config = solver_config("ipopt")
        self.name = name
        self.translations = 0
        self.clock, self.fail_at = clock, set(fail_at)
        self.solved_at: list[int] = []
        self.received: list = []  # the multipliers it was handed
        self._lam: dict[int, tuple] = {}

    def solve(self, model) -> SolveResult:
        j = self.clock.j
        self.solved_at.append(j)
        if j in self.fail_at:
            return SolveResult(self.name, "Scripted_Failure", "error", message="scripted")
        self._lam[id(model)] = (np.array([float(j)]), np.array([0.0]))
        return SolveResult(self.name, "Solve_Succeeded", "optimal", objective=float(j))

    def prepare(self, model) -> None:
        self.translations = 1

    def multipliers(self, model):
        return self._lam.get(id(model))

    def set_multipliers(self, model, lam) -> None:
        self.received.append(lam)
        if lam is not None:
            self._lam[id(model)] = lam

    def forget_multipliers(self, model) -> None:
        self._lam.pop(id(model), None)


class FakePlant:
    """Records the pieces; its state never moves."""

    def __init__(self) -> None:
        self.t = 0.0
        self.pieces: list = []

    def state(self) -> np.ndarray:
        return np.zeros(1)

    def apply(self, pieces) -> None:
        assert pieces[0][1] == self.t
        self.pieces += pieces
        self.t = pieces[-1][2]

    def frame(self):
        return pd.DataFrame({"t": [0.0] + [p[2] for p in self.pieces], "z": 0.0})


def _ocp() -> SwitchedOCP:
    return one_third_ocp(target=None)  # the 1/3 problem without a terminal target


def _model(N: int = 6):
    m = build_model(_ocp())
    discretize(m, N)
    initialize_linear(m)
    return m


def _loop(policy_fail=(), rescue_fail=(), events_at=(), real_time=True, first_fail=()):
    clock = Clock(events_at)
    first = FakeBackend("first", clock, fail_at=set(rescue_fail) | set(first_fail))
    fast = FakeBackend("fast", clock, fail_at=policy_fail)
    name = "budget" if real_time else "converged"
    policy = StepPolicy(name, first, fast, real_time=real_time)
    m = _model()
    loop = ClosedLoop(m, FakePlant(), policy, start="linear", before_step=clock.hook)
    return loop, first, fast


def test_the_fakes_are_a_backend_and_a_plant():
    clock = Clock()
    assert isinstance(FakeBackend("x", clock), Backend)
    assert isinstance(FakePlant(), Plant)
    assert isinstance(solver_config("ipopt").backend(), Backend)
    assert isinstance(solver_config("pounce").backend(), Backend)
    assert isinstance(solver_config("scip").backend(), Backend)


def test_real_time_steps_after_a_converged_first_plan():
    loop, first, fast = _loop()
    run = loop.run_steps()
    assert [r["solve"] for r in run.steps] == ["converged"] + ["real_time"] * 5
    assert first.solved_at == [0] and fast.solved_at == [1, 2, 3, 4, 5]
    # The first real-time step gets the first plan's multipliers; later ones keep their own.
    assert [lam[0][0] for lam in fast.received] == [0.0]
    assert not any(r["fallback"] for r in run.steps)


def test_a_failed_step_is_rescued_and_the_next_one_goes_on_from_the_rescue():
    loop, first, fast = _loop(policy_fail={2})
    run = loop.run_steps()
    rows = run.steps
    assert rows[2]["solve"] == "rescued" and not rows[2]["fallback"]
    assert rows[2]["status"] == "Solve_Succeeded"
    assert first.solved_at == [0, 2]  # the first plan, and the rescue of step 2
    # The rescuer got the failed step's multipliers (those of the fast step 1), and step 3
    # starts from the rescue's (step 2's).
    assert first.received[-1][0][0] == 1.0
    assert fast.received[-1][0][0] == 2.0
    assert run.summary()["rescued_steps"] == 1 and run.summary()["failed_steps"] == 0


def test_a_step_whose_rescue_fails_falls_back_to_the_last_plan():
    loop, _first, _fast = _loop(policy_fail={3}, rescue_fail={3})
    before = None
    rows = []
    while not loop.done:
        if loop.j == 3:
            before = loop._last_good[3]  # the plan the fallback must apply
        rows.append(loop.step())
    assert rows[3]["fallback"] and rows[3]["solve"] == "rescued"
    assert rows[3]["normalized"] == "error"
    alpha, controls = before
    assert [rows[3]["alpha_a"], rows[3]["alpha_b"]] == pytest.approx(alpha.tolist())
    assert rows[3]["u_a"] == pytest.approx(controls[("a", "u")])
    # After a failed rescue the fast backend goes on from its own multipliers.
    assert rows[4]["solve"] == "real_time" and not rows[4]["fallback"]
    assert loop.run.summary()["failed_steps"] == 1


def test_an_environment_event_is_replanned_to_convergence():
    loop, first, fast = _loop(events_at={3})
    run = loop.run_steps()
    assert [r["solve"] for r in run.steps][2:5] == ["real_time", "replanned", "real_time"]
    assert 3 in first.solved_at and 3 not in fast.solved_at
    assert first.received[-1][0][0] == 2.0  # the replan starts from the last fast step
    assert run.environment == [(pytest.approx(0.5), "detected", "ice")]
    assert run.summary()["replanned_steps"] == 1


class PhasedBackend(FakeBackend):
    """A fake with a preparation phase (as the structured SQP backend): each solve is one
    iteration of 0.01 s whose violations are scripted per step, ``{j: [(before, after),
    ...]}`` one pair per solve of the step (default: 0.1 -> 0.01)."""

    def __init__(self, name, clock, violations: dict) -> None:
        super().__init__(name, clock)
        self.violations = {j: list(v) for j, v in violations.items()}
        self.prepared: list[tuple[int, int]] = []  # (step, iterations)

    def prepare_step(self, model, iterations: int = 0) -> float:
        self.prepared.append((self.clock.j, iterations))
        return 0.001

    def solve(self, model) -> SolveResult:
        res = super().solve(model)
        before, after = (self.violations.get(self.clock.j) or [(0.1, 0.01)]).pop(0)
        res.wall_time_s, res.iterations = 0.01, 1
        res.metrics = {"violation_before": before, "violation_after": after}
        if after > 0.9 * before:
            res.status, res.normalized = "Maximum_Iterations_Exceeded", "error"
        else:
            res.status, res.normalized = "Maximum_Iterations_Exceeded", "acceptable"
        return res


def _phased_loop(violations=(), events_at=()):
    clock = Clock(events_at)
    first, fast = FakeBackend("first", clock), PhasedBackend("fast", clock, dict(violations))
    policy = StepPolicy("rti", first, fast, real_time=True)
    loop = ClosedLoop(_model(), FakePlant(), policy, start="linear", before_step=clock.hook)
    return loop, first, fast


def test_a_real_time_step_that_made_the_violation_worse_takes_a_second_iteration():
    """Step 2: the first iteration goes 0.1 -> 0.2, the second 0.2 -> 0.05 (below 0.9
    of where the step started): a real-time step of 2 iterations and both their times.
    Steps 3 and 4 iterate while another one fits in their budget (a fifth of the 1/6 s
    sample: 3 of 0.01 s). Step 3's leave 0.095, below where it started (0.1) but not by a
    tenth: it is taken when the budget is spent, the next steps iterate on. Step 4's
    leave 0.15, above: it is rescued, in the time of all of them."""
    loop, first, fast = _phased_loop(
        {
            2: [(0.1, 0.2), (0.2, 0.05)],
            3: [(0.1, 0.2)] + [(0.2, 0.095)] * 20,
            4: [(0.1, 0.2)] + [(0.2, 0.15)] * 20,
        }
    )
    rows = loop.run_steps().steps
    assert rows[2]["solve"] == "real_time" and rows[2]["iterations"] == 2
    assert rows[2]["solve_time_s"] == pytest.approx(0.02, abs=5e-3)  # and the hand-over
    assert rows[3]["solve"] == "real_time" and rows[3]["iterations"] == 3
    assert rows[3]["solve_time_s"] == pytest.approx(0.03, abs=5e-3)
    assert rows[4]["solve"] == "rescued" and first.solved_at == [0, 4]
    assert rows[4]["solve_time_s"] == pytest.approx(0.03, abs=5e-3)  # the rescue: 0 s
    assert fast.solved_at == [1, 2, 2] + [3] * 3 + [4] * 3 + [5]
    # Prepared after each step but the last, while the plant runs its interval.
    assert [j for j, _ in fast.prepared] == [0, 1, 2, 3, 4]


def test_an_event_is_replanned_in_real_time_by_a_phased_policy(monkeypatch):
    """With a preparation phase the event's step is a real-time iteration on the changed
    model, and the preparations after it run REPLAN_ITERATIONS iterations first (here 2,
    in the next REPLAN_STEPS = 1 of them)."""
    from wmr_ocp.switched.loop import policies

    monkeypatch.setattr(policies, "REPLAN_ITERATIONS", 2)
    monkeypatch.setattr(policies, "REPLAN_STEPS", 1)
    REPLAN_ITERATIONS = 2
    loop, first, fast = _phased_loop(events_at={3})
    rows = loop.run_steps().steps
    assert [r["solve"] for r in rows] == ["converged"] + ["real_time"] * 2 + [
        "replanned"
    ] + ["real_time"] * 2  # fmt: skip
    assert first.solved_at == [0] and 3 in fast.solved_at
    assert fast.prepared == [(0, 0), (1, 0), (2, 0), (3, REPLAN_ITERATIONS), (4, 0)]
    assert loop.run.summary()["replanned_steps"] == 1


def test_the_preparations_after_an_event_pin_the_interval_sent(monkeypatch):
    """The preparations that iterate after an event plan from what the plant was sent:
    the interval whose control went out is pinned to it when they run (and only then)."""
    from wmr_ocp.switched.loop import policies

    monkeypatch.setattr(policies, "REPLAN_STEPS", 2)
    loop, _first, fast = _phased_loop(events_at={2})
    pinned = []
    plain = fast.prepare_step

    def prepare_step(model, iterations=0):
        j = loop.j  # the step whose control just went out
        t = loop.disc.elements[j][2][0]
        u = model.u["a", "u", t]
        pinned.append((j, iterations, u.lb == u.ub, u.value))
        return plain(model, iterations)

    fast.prepare_step = prepare_step
    rows = loop.run_steps().steps
    assert [(j, it > 0, pin) for j, it, pin, _ in pinned] == [
        (0, False, False), (1, False, False), (2, True, True), (3, True, True),
        (4, False, False),
    ]  # fmt: skip
    assert rows[2]["solve"] == "replanned"
    for j, _, _, value in pinned[2:4]:  # pinned at the control the step sent
        assert value == pytest.approx(rows[j]["u_a"])


def test_a_small_violation_left_by_one_iteration_is_taken():
    """A step whose one iteration leaves at most SMALL_VIOLATION (0.01 -> 0.03: not down
    by a tenth) is taken as it is, in the time of that iteration."""
    from wmr_ocp.switched.loop.policies import SMALL_VIOLATION

    loop, first, fast = _phased_loop({2: [(0.01, 0.03)]})
    rows = loop.run_steps().steps
    assert 0.03 <= SMALL_VIOLATION
    assert rows[2]["solve"] == "real_time" and rows[2]["iterations"] == 1
    assert fast.solved_at.count(2) == 1 and first.solved_at == [0]


def test_a_converged_policy_does_not_replan():
    loop, _first, fast = _loop(events_at={3}, real_time=False)
    run = loop.run_steps()
    assert [r["solve"] for r in run.steps] == ["converged"] * 6
    assert fast.solved_at == [1, 2, 3, 4, 5]


def test_a_first_plan_that_fails_applies_the_last_mode_and_is_tried_again():
    loop, first, fast = _loop(first_fail={0})
    rows = [loop.step(), loop.step()]
    assert rows[0]["fallback"] and rows[0]["alpha_b"] == 1.0 and rows[0]["u_a"] == 0.0
    assert rows[1]["solve"] == "converged" and not rows[1]["fallback"]
    assert first.solved_at == [0, 1] and fast.solved_at == []  # the start strategy again


def test_the_loop_writes_its_rows_as_it_goes(tmp_path):
    loop, _first, _fast = _loop(policy_fail={2}, rescue_fail={2})
    loop.log = RunLog(tmp_path, loop.columns, loop.disc.grid, loop.modes)
    loop.run_steps(4)
    steps = pd.read_csv(tmp_path / "steps.csv")
    assert list(steps["solve"]) == ["converged", "real_time", "rescued", "real_time"]
    assert list(steps["fallback"]) == [False, False, True, False]
    assert loop.j == 4 and not loop.done
    loop.log = None  # its files are closed; the rest of the run in memory
    loop.run_steps()
    assert loop.done and math.isclose(loop.plant.t, 1.0)
    with pytest.raises(Exception, match="has run all 6 steps"):
        loop.step()


class SlowBackend(FakeBackend):
    """A fake whose solves take a scripted time (wall_time_s), per step."""

    def __init__(self, name, clock, seconds: dict, fail_at=()) -> None:
        super().__init__(name, clock, fail_at)
        self.seconds = seconds

    def solve(self, model) -> SolveResult:
        res = super().solve(model)
        res.wall_time_s = self.seconds.get(self.clock.j, 0.01)
        if res.success:  # a plan that differs per step: weights tell which step made it
            for k, c, t in model.u:
                if model.u[k, c, t].lb != model.u[k, c, t].ub:
                    model.u[k, c, t].set_value(min(0.99, 0.1 * self.clock.j))
        return res


def _timed_loop(seconds: dict, delay="none", deadline=None, compensate=False):
    clock = Clock()
    first = FakeBackend("first", clock)
    fast = SlowBackend("fast", clock, seconds)
    policy = StepPolicy("budget", first, fast, real_time=True)
    loop = ClosedLoop(
        _model(), FakePlant(), policy, start="linear", before_step=clock.hook, delay=delay,
        deadline=deadline, compensate_delay=compensate,
    )  # fmt: skip
    return loop


def test_a_step_that_misses_its_deadline_applies_the_previous_plan():
    """The sample is 1/6 s: step 3 takes 0.5 s. It is late: the plan of step 2 drives
    interval 3, and the loop goes on (step 4 uses step 3's plan and its own solve)."""
    loop = _timed_loop({3: 0.5})
    rows = []
    while not loop.done:
        rows.append(loop.step())
    assert [r["late"] for r in rows] == [False, False, False, True, False, False]
    assert rows[3]["u_a"] == pytest.approx(0.2)  # step 2's plan for interval 3
    assert rows[4]["u_a"] == pytest.approx(0.4)  # back on time: its own
    assert not rows[3]["fallback"]  # the solve succeeded, it was only late
    s = loop.run.summary()
    # (the policy's own part of a step, its hand-over and copies, is in the step's time)
    assert s["late_steps"] == 1 and s["max_step_after_first_s"] == pytest.approx(0.5, abs=5e-3)


def test_the_measured_delay_holds_the_previous_control_for_the_compute_time():
    loop = _timed_loop({2: 0.05}, delay="measured")
    loop.run_steps()
    rows = loop.run.steps
    d = rows[2]["delay_s"]  # the scripted 0.05 s and the policy's own part of the step
    assert d == pytest.approx(0.05, abs=5e-3) and d == rows[2]["solve_time_s"]
    assert rows[0]["delay_s"] == 0.0
    h = 1 / 6
    # Step 2's pieces: the control of step 1's last piece until 2 h + d, then its own.
    mine = [p for p in loop.plant.pieces if 2 * h - 1e-12 <= p[1] < 3 * h - 1e-12]
    assert mine[0][1] == pytest.approx(2 * h) and mine[0][2] == pytest.approx(2 * h + d)
    held = [p for p in loop.plant.pieces if p[2] == pytest.approx(2 * h)][-1]
    assert mine[0][0] == held[0] and mine[0][3] == held[3]
    assert mine[-1][2] == pytest.approx(3 * h)
    assert loop.run.summary()["delay"] == "measured"


def test_the_one_step_delay_applies_each_plan_one_sample_later():
    loop = _timed_loop({}, delay="one-step")
    loop.run_steps()
    u = [r["u_a"] for r in loop.run.steps]
    # Step j applies what step j - 1 planned for interval j (the first plan's interval 1
    # at step 1): the plan of step j shows at j + 1.
    assert u[0] == pytest.approx(0.0) and u[1] == pytest.approx(0.0)
    assert u[2:] == pytest.approx([0.1, 0.2, 0.3, 0.4])


class ModeABackend(SlowBackend):
    """A slow fake whose plans are mode a with u = 0.1 j (dz/dt = u: the plant's slope
    tells which plan drives it)."""

    def solve(self, model) -> SolveResult:
        res = super().solve(model)
        for k, t in model.alpha:
            if model.alpha[k, t].lb != model.alpha[k, t].ub:
                model.alpha[k, t].set_value(1.0 if k == "a" else 0.0)
        return res


def test_the_measured_delay_shows_in_the_plants_trajectory():
    """On a plant that integrates dz/dt = u: during step j's compute time the slope is
    step j - 1's control, after it step j's own; a step that misses its deadline leaves
    the slope of the plan before it over the whole interval."""
    from wmr_ocp.switched.loop import VectorFieldPlant

    clock = Clock()
    fast = ModeABackend("fast", clock, {2: 0.05, 3: 0.07, 4: 0.5})
    policy = StepPolicy("budget", FakeBackend("first", clock), fast, real_time=True)
    loop = ClosedLoop(
        _model(), VectorFieldPlant(_ocp()), policy, start="linear", before_step=clock.hook,
        delay="measured", compensate_delay=False,
    )  # fmt: skip
    loop.run_steps()
    df = loop.plant.frame()
    h = 1 / 6

    def z(t):
        i = int(np.argmin(np.abs(df["t"].to_numpy() - t)))
        assert df["t"][i] == pytest.approx(t, abs=1e-12)  # a piece's end: recorded
        return float(df["z"][i])

    for j, scripted in ((2, 0.05), (3, 0.07)):
        t0, d = j * h, loop.run.steps[j]["delay_s"]
        assert d == pytest.approx(scripted, abs=5e-3)  # and the policy's own part
        assert (z(t0 + d) - z(t0)) / d == pytest.approx(0.1 * (j - 1), abs=1e-7)
        assert (z(t0 + h) - z(t0 + d)) / (h - d) == pytest.approx(0.1 * j, abs=1e-7)
    late = loop.run.steps[4]
    assert late["late"] and late["delay_s"] == 0.0
    assert (z(5 * h) - z(4 * h)) / h == pytest.approx(0.3, abs=1e-7)  # step 3's plan


class MeasuredModeA(ModeABackend):
    """... which also keeps the initial state each solve was given."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.z0: dict[int, float] = {}

    def solve(self, model) -> SolveResult:
        self.z0[self.clock.j] = float(model.z0["z"].value)
        return super().solve(model)


def _plant_loop(seconds: dict, **options):
    """A loop of MeasuredModeA steps on a plant that integrates dz/dt = u, under the
    measured delay: the loop, its fast backend, and the plant's time at each step's
    measurement."""
    from wmr_ocp.switched.loop import VectorFieldPlant

    clock = Clock()
    fast = MeasuredModeA("fast", clock, seconds)
    seen = {}

    def hook(j, plant, m):
        seen[j] = plant.t
        return clock.hook(j, plant, m)

    policy = StepPolicy("budget", FakeBackend("first", clock), fast, real_time=True)
    loop = ClosedLoop(
        _model(), VectorFieldPlant(_ocp()), policy, start="linear", before_step=hook,
        delay="measured", **options,
    )  # fmt: skip
    return loop, fast, seen


def test_the_compensated_delay_measures_ahead_and_predicts_the_instant():
    """With the compensation each step is measured ``lead_s`` before its instant (at
    first a quarter of the interval, then the largest compute time of the last steps),
    from a state the controller's model predicts at the instant (here the plant's own
    field, so exactly the plant's state there); a step ready within its lead applies its
    control from the instant, a slower one holds the previous control for the rest."""
    from wmr_ocp.switched.loop.predict import FIRST_LEAD

    loop, fast, seen = _plant_loop({2: 0.05, 3: 0.03, 4: 0.5})
    rows = loop.run_steps().steps
    h = 1 / 6
    df = loop.plant.frame()

    def z(t):
        i = int(np.argmin(np.abs(df["t"].to_numpy() - t)))
        assert df["t"][i] == pytest.approx(t, abs=1e-12)  # a piece's end: recorded
        return float(df["z"][i])

    lead = [r["lead_s"] for r in rows]
    assert lead[0] == 0.0 and lead[1] == pytest.approx(FIRST_LEAD * h)
    assert lead[2] == pytest.approx(rows[1]["solve_time_s"])  # the largest so far
    assert lead[3] == pytest.approx(rows[2]["solve_time_s"]) == pytest.approx(0.05, abs=5e-3)
    for j in range(1, 6):
        assert seen[j] == pytest.approx(j * h - lead[j], abs=1e-12)  # measured ahead
        assert fast.z0.get(j, z(j * h)) == pytest.approx(z(j * h), abs=1e-9)  # predicted
    # Step 2 took more than its lead: the rest is held; step 3 took less: from 3 h.
    d2 = rows[2]["delay_s"]
    assert d2 == pytest.approx(rows[2]["solve_time_s"] - lead[2]) and d2 > 0.03
    t0 = 2 * h
    assert (z(t0 + d2) - z(t0)) / d2 == pytest.approx(0.1, abs=1e-7)  # step 1's control
    assert (z(3 * h) - z(t0 + d2)) / (h - d2) == pytest.approx(0.2, abs=1e-7)
    assert rows[3]["delay_s"] == 0.0
    assert (z(4 * h) - z(3 * h)) / h == pytest.approx(0.3, abs=1e-7)
    assert rows[4]["late"] and rows[4]["delay_s"] == 0.0


def test_the_next_measurement_waits_for_the_computer():
    """A step slower than the next lead (here step 1: 0.12 s of the 1/6 s interval, not
    late without a deadline) delays the next measurement until it and its preparation
    are done: one computer measures when it is free."""
    loop, _, seen = _plant_loop({1: 0.12}, deadline=math.inf)
    rows = loop.run_steps().steps
    h = 1 / 6
    done = h - rows[1]["lead_s"] + rows[1]["solve_time_s"]  # step 1's control went out
    assert seen[2] >= done - 1e-12 and rows[2]["lead_s"] == pytest.approx(2 * h - seen[2])
    assert rows[1]["delay_s"] == pytest.approx(rows[1]["solve_time_s"] - rows[1]["lead_s"])


def test_a_stopped_run_settles_the_plant_on_its_last_instant():
    """run_steps(n) ends with the plant at t_n (the rest of the last interval run), and
    the next step is measured there; the summary says the delay was compensated."""
    loop, _, _ = _plant_loop({})
    loop.run_steps(3)
    assert loop.plant.t == pytest.approx(3 / 6, abs=1e-12)
    rows = loop.run_steps().steps
    assert rows[3]["lead_s"] == 0.0 and rows[4]["lead_s"] > 0
    assert loop.plant.t == pytest.approx(1.0, abs=1e-12)
    assert loop.run.summary()["delay_compensated"] is True
    plain = _timed_loop({}, delay="measured")
    assert plain.run_steps().summary()["delay_compensated"] is False


def test_a_small_violation_that_grew_from_a_tiny_one_iterates():
    """A one-iteration step that took 1e-5 to 0.04 (below SMALL_VIOLATION, but 4000
    times where it started) is not taken as it is: it iterates on."""
    loop, _first, _fast = _phased_loop({2: [(1e-5, 0.04), (0.04, 1e-6)]})
    rows = loop.run_steps().steps
    assert rows[2]["solve"] == "real_time" and rows[2]["iterations"] == 2


def test_bad_delay_and_deadline_are_refused():
    from wmr_ocp.errors import WmrOcpError

    with pytest.raises(WmrOcpError, match="delay must be one of none, measured, one-step"):
        _timed_loop({}, delay="later")
    with pytest.raises(WmrOcpError, match="deadline must be a number of seconds > 0"):
        _timed_loop({}, deadline=0.0)
    with pytest.raises(WmrOcpError, match="compensate_delay must be True or False"):
        _timed_loop({}, delay="measured", compensate="yes")
