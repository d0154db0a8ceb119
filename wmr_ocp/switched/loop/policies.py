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
  (:data:`RTI_OPTIONS`).

A budget or real-time step that ends at its cap is judged by its step (the backend is made
with ``capped_step``): it must bring the constraint violation down. A step that fails is
*rescued*: the model and the multipliers are put back, and the first backend solves the
step from there to convergence. After an environment event (the model changed, so the
last linearization is of another problem) a real-time step is *replanned*: solved to
convergence. The policy keeps track of which of its backends holds the latest multipliers
and hands them to the next one that solves (acados' ``SQP_RTI`` is an option of the same
solver in the same way).
"""

from __future__ import annotations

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
        if name not in POLICIES:
            raise WmrOcpError(f"the policy must be one of {', '.join(POLICIES)}, got {name!r}")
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

    def step(self, m, j: int, event: bool) -> StepSolve:
        """Solve step ``j`` (after a plan exists); ``event``: the model changed since the
        last step (an environment event)."""
        if self.step_backend is None:
            be = self._for_step(self.backend, j)
            self._hand_over(m, be)
            return StepSolve(be.solve(m), "converged")
        if event and self.real_time:  # the last linearization belongs to the old model
            be = self._for_step(self.backend, j)
            self._hand_over(m, be)
            return StepSolve(be.solve(m), "replanned")
        fast = self._for_step(self.step_backend, j)
        self._hand_over(m, fast)
        keep, lam = snapshot(m), fast.multipliers(m)
        res = fast.solve(m)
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
        return StepSolve(rescue, "rescued")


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
    if name == "rti":
        rti = solver_config("sqp", RTI_OPTIONS, warm_start=True, local_files=False)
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
    if name not in POLICIES:
        raise WmrOcpError(f"the policy must be one of {', '.join(POLICIES)}, got {name!r}")
    if not isinstance(solver, SolverConfig):
        raise WmrOcpError(
            "the solver must be a SolverConfig (solver_config('ipopt')), got "
            f"{type(solver).__name__}"
        )
    # Uno's cap is max_iterations, Fatrop counts one more, the .nl solvers cannot take
    # multipliers: the budget mode is for the solvers whose cap and status are IPOPT's,
    # and the real-time iteration hands multipliers to and from the first plan's solver.
    if name in ("budget", "rti") and REGISTRY[solver.name].plugin not in ("ipopt", "sqpmethod"):
        raise WmrOcpError(f"the {name} mode needs ipopt or sqp as the solver, got {solver.name!r}")


def default_policy(solver: SolverConfig) -> str:
    """The command line's default policy: ``budget`` where the solver has it (``ipopt``,
    ``sqp``), else ``converged``."""
    return "budget" if REGISTRY[solver.name].plugin in ("ipopt", "sqpmethod") else "converged"
