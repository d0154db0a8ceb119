"""Step policies: how each step of a closed loop is solved, with the backends they own.

The first plan is a cold solve with a start strategy (:func:`~wmr_ocp.switched.solving.solve`)
by the policy's ``planner`` (a cold sibling of a warm IPOPT backend, else ``backend``);
the steps after it, warm-started from the previous primal-dual solution, follow the policy
(:data:`POLICIES`, the command line's ``--mode``):

* ``converged``: every step to convergence (with IPOPT, by a second backend that starts
  its barrier small, :data:`WARM_STEP_OPTIONS`; a step it fails is rescued by the first);
* ``budget``: at most :data:`BUDGET_OPTIONS` ``["max_iter"]`` iterations of the solver per
  step (``ipopt`` or ``sqp``);
* ``rti``: the real-time iteration, one SQP iteration (one QP) per step
  (:data:`RTI_OPTIONS`), its QP solved by HPIPM on the stage-ordered NLP in two phases:
  the *preparation* (linearize at the iterate the step left) is made right after each
  step, while the plant runs its interval, and the next step is only the *feedback*
  (the measurement into the QP's bounds, the QP, the step); ``rti:osqp`` is the former
  one-shot step, CasADi's ``sqpmethod`` with OSQP (:data:`RTI_QP`).

A budget or real-time step that ends at its cap is judged by its step (the backend is made
with ``capped_step``): it must bring the constraint violation down. A step that fails is
*rescued*: the model and the multipliers are put back, and the first backend solves the
step from there to convergence. After an environment event (the model changed, so the
last linearization is of another problem) a real-time step is *replanned*: by ``budget``
solved to convergence; by ``rti`` in real time, one iteration on the changed model in the
step (:data:`REPLAN_ITERATIONS`). The policy keeps
track of which of its backends holds the latest multipliers and hands them to the next
one that solves (acados' ``SQP_RTI`` is an option of the same solver in the same way).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.registry import REGISTRY, SolverConfig, solver_config
from wmr_ocp.switched.backends.result import SolveResult
from wmr_ocp.switched.model.points import load_by_name, restore, snapshot
from wmr_ocp.switched.solving.starts import StartOutcome, StartStrategy, solve

POLICIES = ("converged", "budget", "rti")
"""How the steps after the first are solved (see the module's text)."""

WARM_STEP_OPTIONS = {"mu_init": 1e-6}
"""IPOPT's options for the steps after the first (unless the solver's own set them):
warm-started next to the solution, the barrier starts small (benchmarks/README.md has
the measured effect)."""

BUDGET_OPTIONS = {"max_iter": 15}
"""The solver's options in the ``budget`` mode: at most this many iterations per step."""

RTI_OPTIONS = {"max_iter": 1, "min_iter": 1, "convexify_strategy": "regularize"}
"""The ``sqp`` solver's options in the ``rti`` mode: exactly one QP per step. CasADi's
whole-Hessian ``regularize``, not the registry's ``row-shift``, which made the loop worse
where a plant leaves the plan (benchmarks/README.md)."""

RTI_QP = {
    "hpipm": {
        "qpsol": "hpipm",
        "hpipm_mode": "robust",
        "qp_tol": 1e-6,
        "qp_max_iter": 100,
        "max_iter_ls": 0,
        "convexify_strategy": "project-reduced",
        "convexify_margin": 1e-4,
    },
    "osqp": {"qpsol": "osqp"},
}
"""The ``rti`` policy's QP solvers (``rti:NAME``; ``rti`` alone is ``rti:hpipm``) and their
``sqp`` options beside :data:`RTI_OPTIONS`: HPIPM with preparation and feedback phases
(:mod:`~wmr_ocp.switched.backends.sqp_backend`), or CasADi's ``sqpmethod`` with OSQP,
one shot per step. With HPIPM a step's first iteration is a full step (the real-time
iteration); its further ones backtrack on sqpmethod's merit function
(:meth:`~wmr_ocp.switched.backends.sqp_backend.StructuredSqpBackend.iterate`; up to 3
trials, one evaluation of the rows each, about 0.1 ms): with full steps the iterations
of a hard step (the plant sliding out of the plan) took the violation up (0.33 -> 0.58)
until a converged rescue made the step late (benchmarks/README.md). With HPIPM the
Hessian is convexified stage by stage on the condensed QP (``project-reduced``), not by
CasADi's whole-Hessian shift: that shift grows with the largest curvature anywhere (the
regularized friction laws' near zero slip, times their multipliers), so the QP's
multipliers grew about tenfold per step in the loop, the QPs needed ever more iterations
and every 6-10 steps one failed (case 1); stage by stage they stay at their converged
size and each QP takes about 7 iterations. benchmarks/README.md has the measured choice
of solver and preset."""

ITERATION_BUDGET_S = 0.05
"""The time a phased real-time step may go on iterating when its first iteration did not
take the violation down by a tenth (:meth:`StepPolicy.step`), when the closed loop does
not give one (it gives :data:`BUDGET_FRACTION` of the step's deadline): on the robot
entering an unknown patch the full Newton steps took the violation 0.34 -> 0.52 -> 0.72
-> 0.25 -> 0.43 -> 0.027 -> 2e-4, six iterations of 10-25 ms (with the machine's load),
where a converged rescue took 0.14-1.3 s and made the step late."""

BUDGET_FRACTION = 0.2
"""The part of a step's deadline that its further SQP iterations may fill (the closed
loop's budget: 20 ms of the robot's 100 ms sample). A step whose iterations used it up
is taken as it is when its last QP solved and it took the violation down at all: the
iterations go on from there at the next steps, where a converged rescue made the step
late (0.3-1.1 s). At half the deadline, as before, case 2's step that met the plant's
slide ran 3 iterations (33-48 ms) and case 3's detection 2-3 (26-45 ms), over the 25 ms
that a step at N = 80 may take (issue 20)."""

MAX_STEP_ITERATIONS = 20
"""At most this many SQP iterations in one such step, whatever the budget."""

REPLAN_ITERATIONS = 2
"""After an environment event, the ``rti`` policy's step is a real-time iteration on the
changed model (labelled ``replanned``; its feedback linearizes the changed model, and it
iterates on within its budget as any real-time step does), and the preparations of the
next :data:`REPLAN_STEPS` steps run this many SQP iterations each before they linearize,
with the interval whose control went out pinned to what the plant was sent (so that they
plan the rest from where the plant goes, not from a control it never got). Measured on
case 3 (benchmarks/README.md): without the delay the closed-loop cost fell from 1.021 to
1.012 times the converged loop's; with the measured delay, before its compensation, it
stayed at 1.033-1.041 (none: 1.037-1.038); the preparations take up to 36 ms of the
100 ms sample. (Before the
pinning, 3 such iterations in one preparation made it 1.33 times: they re-planned the
interval already sent.)"""

REPLAN_STEPS = 10
"""The preparations after an environment event that run :data:`REPLAN_ITERATIONS`."""

SMALL_VIOLATION = 0.05
"""A phased real-time step whose one iteration leaves the rows violated by at most this
much (and at most its backend's ``step_violation``) is taken as it is, even where it did
not take the violation down by a tenth (the test of
:func:`~wmr_ocp.switched.backends.casadi_plugins.budgeted_step`): the next step iterates
on from it. The first step after a converged plan does that on the robot (case 1: 1.6e-2
-> 3.7e-2, where its second iteration reached 1.1e-3): with the second iteration in the
step it took 24-39 ms, and under the measured delay the plant held the plan's first
control that long, which alone cost 5 % of the closed-loop cost (a 30 ms delay at that
step and none elsewhere: 2579.0 against 2456.7); taken as it is, the loop cost 1.6-2.0 %
more than the ideal one at delays of 8-13 ms (before the delay's compensation). Steps
that start from a linearization too far from the new solution (the robot entering an
unknown patch) leave 0.06-0.44 and still iterate (benchmarks/README.md)."""

SMALL_GROWTH = 10.0
"""... and only where it left at most this many times the violation it started from (or
1e-4): on the robot such steps took it up 2.3 times (the first step after the plan,
1.6e-2 -> 3.7e-2), 4.6 times (case 3 in the patch, 8.7e-3 -> 4.0e-2; at a limit of 3
it was rescued in one run of three, 0.4-0.6 s, late) and 1.1-1.3 times (case 3's
detection, 0.11 -> 0.12-0.14); a step that takes 1e-5 to 0.04 (4000 times) is not a
small one and iterates on."""

REPLAN_VIOLATION = 0.5
"""A replanned step's (after an environment event) one iteration is taken as it is when
it leaves the rows violated by at most this much (:data:`SMALL_VIOLATION` for the other
steps): the :data:`REPLAN_STEPS` preparations after it iterate on the changed model.
On case 3's detection the first iteration left 0.107-0.137 (from 0.111-0.113); iterated
within the step it took 25-30 ms, taken as it is 14 ms, at the same closed-loop cost
(1.0134 and 1.0139 times the ideal loop's, benchmarks/README.md)."""

STEP_SOLVES = ("converged", "real_time", "rescued", "replanned")
"""How a step was solved (the ``solve`` column of ``steps.csv``)."""


@dataclass
class StepSolve:
    """One step's solve.

    Attributes
    ----------
    result : SolveResult
        What the solve gave.
    how : str
        One of :data:`STEP_SOLVES`.
    """

    result: SolveResult
    how: str


def one_off(be: Backend, extra: dict) -> Backend:
    """A new backend like ``be`` with the ``extra`` options its solver accepts."""
    cfg = be.config
    known = {k: v for k, v in extra.items() if k in REGISTRY[cfg.name].options}
    return replace(cfg, options=cfg.options | known).backend()


class StepPolicy:
    """How the steps of a closed loop are solved (see the module's text).

    Parameters
    ----------
    name
        One of :data:`POLICIES` (the run's summary says it as ``mode``).
    backend
        The first plan's backend; it also rescues failed steps and replans after events.
    step_backend
        The backend of the steps after the first; None: ``backend`` solves them too.
    real_time
        The step backend's steps are capped real-time steps (``budget``, ``rti``): they
        are labelled ``real_time`` and replanned after an environment event.
    step_options
        ``j -> options``: other options for the solves of step ``j`` (one-off backends;
        for example a smaller iteration limit at some steps). The tests force failures so.
    planner
        The backend of the first plan's cold starts; None: ``backend``.
    """

    def __init__(
        self,
        name: str,
        backend: Backend,
        step_backend: Backend | None = None,
        *,
        real_time: bool = False,
        step_options: Callable[[int], dict] | None = None,
        planner: Backend | None = None,
    ) -> None:
        _parse(name)
        if step_options is not None and not callable(step_options):
            raise WmrOcpError(
                f"step_options must be a function j -> options or None, got "
                f"{type(step_options).__name__}"
            )
        self.name = name
        self.backend = backend
        self.planner = backend if planner is None else planner
        self.step_backend = step_backend
        self.real_time = real_time
        self.step_options = step_options
        self._holder: Backend | None = None  # whose multipliers are the latest
        self._stored = None  # a stored plan's multipliers, until a backend takes them
        self.prepare_s: list[float] = []  # the preparation phases' times (rti)
        self._replan_left = 0  # preparations that still iterate after an event
        self._budget_s = ITERATION_BUDGET_S

    @property
    def translations(self) -> int:
        """Translations the first plan's backend made (1 per structure: no rebuild per
        step); the step backend's after a stored first plan (then the first plan's
        backend never translates)."""
        if self.planner.translations or self.step_backend is None:
            return self.planner.translations
        return self.step_backend.translations

    def _options(self, j: int) -> dict:
        return (self.step_options(j) or {}) if self.step_options is not None else {}

    def _for_step(self, be: Backend, j: int) -> Backend:
        extra = self._options(j)
        return one_off(be, extra) if extra else be

    def _hand_over(self, m, be: Backend) -> None:
        """Give ``be`` the latest multipliers before it solves (unless they are its own)."""
        if be is self._holder:
            return
        holder = self._holder or self.backend
        be.prepare(m)
        lam = self._stored if self._holder is None and self._stored is not None else None
        be.set_multipliers(m, lam if lam is not None else holder.multipliers(m))
        self._stored = None
        self._holder = be

    def first(
        self,
        m,
        j: int,
        strategy: StartStrategy,
        formulation: str,
        penalty_weights: Sequence[float],
    ) -> StartOutcome:
        """A cold plan with the start strategy (the first step, and any step before which
        no plan has succeeded yet)."""
        be = self._for_step(self.planner, j)
        outcome = solve(m, be, strategy, formulation=formulation, penalty_weights=penalty_weights)
        self._holder = be
        return outcome

    @property
    def latest(self) -> Backend:
        """The backend that holds the latest multipliers."""
        return self._holder or self.backend

    def first_config(self, j: int) -> SolverConfig:
        """The configuration :meth:`first` solves step ``j`` with (a plan's key)."""
        return self._for_step(self.planner, j).config

    def use_plan(self, m, values: dict, multipliers) -> None:
        """Take a stored first plan instead of :meth:`first`: its point into ``m``, its
        multipliers for the backend that solves next (the steps after it warm-start from
        them; that backend translates then, so that the first, which may never solve
        again, does not)."""
        load_by_name(m, values)
        self._holder = None
        self._stored = multipliers

    def step(self, m, j: int, event: bool, budget_s: float | None = None) -> StepSolve:
        """Solve step ``j`` (after a plan exists); ``event``: the model changed since the
        last step (an environment event); ``budget_s``: the time a phased real-time step
        may go on iterating when its first iteration did not take the violation down by a
        tenth and left more than :data:`SMALL_VIOLATION` (None:
        :data:`ITERATION_BUDGET_S`; the closed loop gives :data:`BUDGET_FRACTION` of its
        deadline)."""
        self._budget_s = ITERATION_BUDGET_S if budget_s is None else budget_s
        return self._step(m, j, event)

    @property
    def phased(self) -> bool:
        """Whether the step backend has a preparation phase (``prepare_step``, as
        :class:`~wmr_ocp.switched.backends.sqp_backend.StructuredSqpBackend`)."""
        return callable(getattr(self.step_backend, "prepare_step", None))

    @property
    def iterates_next(self) -> bool:
        """Whether the next preparation runs SQP iterations (after a replan): the closed
        loop then pins the interval whose control went out to what the plant was sent,
        so that they plan the rest from where that control takes the plant."""
        return bool(self._replan_left and REPLAN_ITERATIONS > 0 and self.phased)

    def prepare_next(self, m) -> None:
        """The preparation phase of the next step, if the step backend has one: at the
        iterate the last step left, with the latest multipliers. The closed loop calls it
        after a step's control went to the plant: in real time it runs while the plant
        runs the interval, before the next measurement, so it is not part of a step's
        ``solve_time_s``; :attr:`prepare_s` keeps its times. In the
        :data:`REPLAN_STEPS` preparations after an environment event it first runs
        :data:`REPLAN_ITERATIONS` SQP iterations on the changed model.

        Every policy with a step backend also hands it the latest multipliers here (its
        translation too, on its first use): after a first plan from the plan cache that
        was the next step's cost (0.66-0.79 s on case 1's first real-time step, late),
        and it needs no measurement."""
        if self.step_backend is None or (self._holder is None and self._stored is None):
            return
        be = self.step_backend
        self._hand_over(m, be)
        if not self.phased:
            return
        extra = REPLAN_ITERATIONS if self._replan_left else 0
        self._replan_left = max(self._replan_left - 1, 0)
        self.prepare_s.append(be.prepare_step(m, iterations=extra))

    def _step(self, m, j: int, event: bool) -> StepSolve:
        if self.step_backend is None:
            be = self._for_step(self.backend, j)
            self._hand_over(m, be)
            return StepSolve(be.solve(m), "converged")
        if event and self.real_time and self.phased:
            # A real-time replan: the feedback linearizes the changed model itself (the
            # preparation was of the old one), and the next preparation iterates on it.
            self._replan_left = REPLAN_STEPS
            solved = self._real_time(m, j, replan=True)
            how = "replanned" if solved.how == "real_time" else solved.how
            return StepSolve(solved.result, how)
        if event and self.real_time:  # the last linearization belongs to the old model
            be = self._for_step(self.backend, j)
            self._hand_over(m, be)
            return StepSolve(be.solve(m), "replanned")
        return self._real_time(m, j)

    def _real_time(self, m, j: int, replan: bool = False) -> StepSolve:
        """A step by the step backend, rescued by the first one if it fails (``replan``:
        the step after an environment event). Its time (``wall_time_s``) is the whole
        step's: the hand-over and the copy of the point and multipliers a rescue would
        start from are part of the latency too."""
        t0 = time.perf_counter()
        fast = self._for_step(self.step_backend, j)
        self._hand_over(m, fast)
        keep, lam = snapshot(m), fast.multipliers(m)
        overhead = time.perf_counter() - t0
        res = fast.solve(m)
        if not res.success and self.phased and res.status != "QP_Failed":
            small = REPLAN_VIOLATION if replan else SMALL_VIOLATION
            if _small(res, getattr(fast, "step_violation", math.inf), small):
                res.normalized = "acceptable"
                res.message = (
                    f"{res.message}; taken as it is (at most {small:g} violated): "
                    f"{'the preparations iterate' if replan else 'the next step iterates'} on"
                )
            else:
                res = self._more_iterations(m, fast, res, self._budget_s - overhead)
        res.wall_time_s += overhead
        if res.success:
            return StepSolve(res, "real_time" if self.real_time else "converged")
        # Rescue: left to itself, the next step would start from the same stale point
        # with the newer state, and fail again, step after step.
        restore(m, keep)
        rescuer = self._for_step(self.backend, j)
        rescuer.prepare(m)
        rescuer.set_multipliers(m, lam)
        rescue = rescuer.solve(m)
        self._holder = rescuer
        if not rescue.success:
            restore(m, keep)
            fast.set_multipliers(m, lam)
            self._holder = fast
        what = "real-time step" if self.real_time else "step"
        rescue.message = f"{what} failed ({res.message}); rescued: {rescue.message}".strip()
        rescue.wall_time_s += res.wall_time_s  # the step took both
        return StepSolve(rescue, "rescued")

    @staticmethod
    def _more_iterations(m, fast: Backend, first: SolveResult, budget_s: float) -> SolveResult:
        """More SQP iterations where a real-time step's first left the rows (its QP
        solved, but the full step made the violation worse, as where the measured state
        jumped: the first step after a plan by other starts, a plant entering an unknown
        patch), each linearized where the last ended, in the same step, while another
        one fits in ``budget_s`` (one at least). They are a good step once one is good
        and together they took the violation down from where the first started, as
        :func:`~wmr_ocp.switched.backends.casadi_plugins.budgeted_step` asks of one. When
        the budget (or :data:`MAX_STEP_ITERATIONS`) is spent, the last one is taken if
        its QP solved, it left the violation below where the step started (and within
        the backend's ``step_violation``) or small by the test of a first iteration
        (:data:`SMALL_VIOLATION`, :data:`SMALL_GROWTH`, against the step's start), and
        its objective is a number: the next steps iterate on from it; otherwise the step
        has failed (and is rescued)."""
        before = first.metrics.get("violation_before")
        spent, iterations, last = first.wall_time_s, first.iterations or 0, first
        more = getattr(fast, "iterate", fast.solve)  # (backtracking, where it can)
        while True:
            res = more(m)
            spent += res.wall_time_s
            iterations += res.iterations or 0
            after = res.metrics.get("violation_after")
            down = before is not None and after is not None and after <= max(0.9 * before, 1e-4)
            if res.success and down:
                res.wall_time_s, res.iterations = spent, iterations
                res.message = (
                    f"{iterations} SQP iterations (the first: {first.message}); {res.message}"
                )
                return res
            last = res
            if res.status == "QP_Failed":
                break
            if spent + res.wall_time_s > budget_s or iterations >= MAX_STEP_ITERATIONS:
                limit = getattr(fast, "step_violation", math.inf)
                down = after is not None and before is not None and after < before
                down = down and after <= limit
                # (or small, by the test of a first iteration, against the step's start)
                res.metrics["violation_before"] = before
                down = down or _small(res, limit)
                objective = res.objective if res.objective is not None else math.nan
                if down and math.isfinite(objective):
                    # The budget is spent, the violation on its way down: the next steps
                    # go on iterating from here (a rescue would make this one late).
                    res.normalized = "acceptable"
                    res.wall_time_s, res.iterations = spent, iterations
                    spent_on = (
                        f"the {MAX_STEP_ITERATIONS} a step may take"
                        if iterations >= MAX_STEP_ITERATIONS
                        else "all the step's budget allowed"
                    )
                    res.message = (
                        f"{iterations} SQP iterations, {spent_on} (the first: "
                        f"{first.message}); constraint violation {before:.2e} -> "
                        f"{after:.2e}, the next steps iterate on"
                    )
                    return res
                break
        first.wall_time_s = spent  # the step took them all
        first.message = f"{first.message}; {iterations} SQP iterations: {last.message}"
        return first


def _small(res: SolveResult, limit: float, small: float = SMALL_VIOLATION) -> bool:
    """Whether a real-time step's rows are left violated by at most ``small``
    (:data:`SMALL_VIOLATION`) and the backend's own ``step_violation`` limit, and at most
    :data:`SMALL_GROWTH` times where the step started (a step that blew a tiny violation
    up is not small), with an objective that is a number."""
    before, after = res.metrics.get("violation_before"), res.metrics.get("violation_after")
    if after is None or before is None:
        return False
    objective = res.objective if res.objective is not None else math.nan
    ok = after <= min(small, limit) and after <= max(SMALL_GROWTH * before, 1e-4)
    return ok and math.isfinite(objective)


def _step_config(solver: SolverConfig, extra: dict, capped: bool = False) -> SolverConfig:
    """The configuration of the steps after the first: warm, IPOPT's step options."""
    opts = solver.options | extra
    if REGISTRY[solver.name].plugin == "ipopt":
        opts = WARM_STEP_OPTIONS | opts
    return replace(solver, options=opts, warm_start=True, capped_step=capped)


def make_policy(
    name: str, solver: SolverConfig, step_options: Callable[[int], dict] | None = None
) -> StepPolicy:
    """The step policy ``name`` for a solver.

    Parameters
    ----------
    name
        One of :data:`POLICIES`.
    solver
        The solver of the first plan (and of the steps, but for ``rti``, whose steps are
        CasADi's ``sqp``).
    step_options
        See :class:`StepPolicy`.

    Raises
    ------
    WmrOcpError
        For an unknown policy, or ``budget`` with a solver whose iteration cap and capped
        status are not IPOPT's (only ``ipopt`` and ``sqp`` have them).
    """
    check_policy(name, solver)
    plugin = REGISTRY[solver.name].plugin
    backend = solver.backend()
    # The first plan's starts are cold: a warm IPOPT backend would compile a cold and a
    # warm solver object per structure, and its penalty stages ended at a point whose
    # restart took 203 iterations instead of 68 (case 1: 7.1-9.5 s against 5.0-5.5 s).
    cold = plugin == "ipopt" and solver.warm_start
    kw = {"step_options": step_options}
    kw["planner"] = replace(solver, warm_start=False).backend() if cold else None
    if name.startswith("rti"):
        qp = RTI_QP[_parse(name)[1] or "hpipm"]
        rti = solver_config("sqp", RTI_OPTIONS | qp, warm_start=True, local_files=False)
        step = replace(rti, capped_step=True).backend()
        return StepPolicy(name, backend, step, real_time=True, **kw)
    if name == "budget":
        step = _step_config(solver, BUDGET_OPTIONS, capped=True).backend()
        return StepPolicy(name, backend, step, real_time=True, **kw)
    if plugin == "ipopt" and solver.warm_start:
        step = _step_config(solver, {}).backend()
        return StepPolicy(name, backend, step, **kw)
    return StepPolicy(name, backend, **kw)


def check_policy(name: str, solver: SolverConfig) -> None:
    """Whether the policy ``name`` can run with ``solver`` (see :func:`make_policy`).

    Raises
    ------
    WmrOcpError
        For an unknown policy, or ``budget`` with another solver than ``ipopt`` or
        ``sqp``.
    """
    if not isinstance(solver, SolverConfig):
        raise WmrOcpError(
            "the solver must be a SolverConfig (solver_config('ipopt')), got "
            f"{type(solver).__name__}"
        )
    base = _parse(name)[0]
    # Uno's cap is max_iterations, Fatrop counts one more, the .nl solvers cannot take
    # multipliers: the budget mode is for the solvers whose cap and status are IPOPT's,
    # and the real-time iteration hands multipliers to and from the first plan's solver.
    if base in ("budget", "rti") and REGISTRY[solver.name].plugin not in ("ipopt", "sqpmethod"):
        raise WmrOcpError(f"the {base} mode needs ipopt or sqp as the solver, got {solver.name!r}")


def _parse(name: str) -> tuple[str, str]:
    """A policy's name and its variant (``rti:osqp``: ``("rti", "osqp")``).

    Raises
    ------
    WmrOcpError
        For an unknown policy or variant.
    """
    base, _, variant = str(name).partition(":")
    if base not in POLICIES or (variant and (base != "rti" or variant not in RTI_QP)):
        raise WmrOcpError(
            f"the policy must be one of {', '.join(POLICIES)} (or rti:QP, QP one of "
            f"{', '.join(RTI_QP)}), got {name!r}"
        )
    return base, variant


def default_policy(solver: SolverConfig) -> str:
    """The command line's default policy: ``budget`` where the solver has it (``ipopt``,
    ``sqp``), else ``converged``."""
    return "budget" if REGISTRY[solver.name].plugin in ("ipopt", "sqpmethod") else "converged"
