"""Plants of the closed loop: the interface (:class:`Plant`), and a plant that integrates
a declaration's own vector field (:class:`VectorFieldPlant`).

For a switched problem without a simulator of its own, the closed loop needs something
to run the plan on: :class:`VectorFieldPlant` integrates ``dz/dt = f_k(z, u_k)`` of the
active mode ``k`` exactly as declared (adaptive Runge-Kutta, ``scipy.integrate.solve_ivp``),
one piece of the schedule after the other. It is also the check of a rounded schedule:
the switched trajectory of a sum-up-rounded plan, without the discretization's error.

The vector field is read from the Pyomo expressions of the declaration, translated once
into a CasADi function of the state, the mode's controls and the model's Params. A field
that reads its time argument ``t`` is evaluated at the plant's own time: the plant calls
``vector_field`` with ``t`` a mutable Pyomo Param (a parameter of the CasADi function,
set at every evaluation), after checking that this gives the builder's values at the
points of a small grid. A field that depends on ``t`` in a way a Param cannot stand for
(an ``if`` on ``t``, ``math.sin(t)``, ``pyo.value(t)``) is refused in one line, since
evaluating it at one time for every time would integrate another system.

Samples are recorded every ``sample_dt`` (by default ``T / 2000``, so that the log has the
same size whatever the horizon's scale) and at the end of every piece.
"""

from __future__ import annotations

import contextlib
import math
from typing import Protocol, runtime_checkable

import numpy as np

from wmr_ocp import interrupts
from wmr_ocp.errors import UserCodeError, WmrOcpError
from wmr_ocp.limits import samples_problem
from wmr_ocp.switched.loop.vftranslate import translate_fields as _translate
from wmr_ocp.switched.model.declaration import SwitchedOCP


@runtime_checkable
class Plant(Protocol):
    """What a closed loop drives: anything with these four members (the robot's exact
    hybrid plant is one, :class:`VectorFieldPlant` another).

    Attributes
    ----------
    t : float
        The plant's time.
    """

    t: float

    def state(self) -> np.ndarray:
        """The current state, in the declaration's order."""
        ...

    def apply(self, pieces) -> None:
        """Run the pieces ``(mode, t0, t1, {control: value})`` one after the other; the
        first starts at :attr:`t`."""
        ...

    def frame(self):
        """The samples so far, a DataFrame with a column ``t`` and the states."""
        ...


SAMPLES_PER_HORIZON = 2000
"""Samples of the default spacing over the declaration's horizon (``T / 2000``)."""


@contextlib.contextmanager
def plant_call(plant, method: str, where: str):
    """A call of a plant's ``method``: an exception of a plant of the user's (not one of
    the toolkit's, whose errors are its own bugs) becomes a :class:`UserCodeError` that
    names the plant, the method and ``where`` (for example "at step 3")."""
    try:
        yield
    except (WmrOcpError, KeyboardInterrupt, MemoryError):
        raise
    except Exception as exc:
        if type(plant).__module__.split(".")[0] == "wmr_ocp":
            raise
        raise UserCodeError(
            f"the plant ({type(plant).__name__}) failed in {method}() {where}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc


def plant_frame(plant, where: str):
    """The plant's samples (``frame()``), checked for their time column ``t``."""
    with plant_call(plant, "frame", where):
        frame = plant.frame()
    if "t" not in getattr(frame, "columns", ()):
        raise UserCodeError(
            f"the plant ({type(plant).__name__}).frame() {where} has no column 't' (a "
            "pandas DataFrame of the samples: t and one column per state is needed)"
        )
    return frame


class PiecewisePlant:
    """What the plants of a declaration share: the state, and pieces run one after the
    other once :func:`check_pieces`, :func:`check_piece` and :func:`check_controls` took
    them. A subclass has ``z``, ``t``, ``modes`` and ``sample_dt``, and runs one checked
    piece in ``_piece(mode, t0, t1, u)`` (``u``: the mode's controls in the order of
    ``_control_names(mode)``)."""

    evaluations_left: int | None = None
    """A budget of vector-field evaluations over every piece still to come (None: only
    the budget of each piece, :data:`MAX_EVALUATIONS`): a check that must end in seconds
    (the continuous-time evaluation of a schedule) sets one."""

    def state(self) -> np.ndarray:
        """The current state, in the declaration's order."""
        return self.z.copy()

    def _guard(self, rhs, mode: str, t0, t1) -> PieceGuard:
        """The guard of one piece, on what is left of the plant's budget."""
        return PieceGuard(rhs, mode, t0, t1, self.evaluations_left)

    def _spent(self, guard: PieceGuard) -> None:
        if self.evaluations_left is not None:
            self.evaluations_left -= guard.limit - max(guard.left, 0)

    def apply(self, pieces) -> None:
        """Run ``(mode, t0, t1, {control: value})`` pieces one after the other.

        Raises
        ------
        WmrOcpError
            For a piece that is not ``(mode, t0, t1, controls)`` with a known mode,
            numbers ``t0 < t1`` starting where the plant is, and a dict of the mode's
            controls; for an integration that fails (the plant says why).
        """
        check_pieces(pieces)
        for piece in pieces:
            mode, t0, t1, controls = check_piece(piece, self.modes, self.t, self.sample_dt)
            u = check_controls(mode, t0, t1, controls, self._control_names(mode))
            self._piece(mode, t0, t1, u)

    def _start(self, ocp: SwitchedOCP, z0, rtol: float, atol: float, sample_dt) -> None:
        """Check the settings and start at ``t = 0`` in ``z0`` (the declaration's by
        default), with the first sample logged.

        Raises
        ------
        WmrOcpError
            For a declaration that is not a SwitchedOCP, a tolerance that is not a finite
            number > 0, a bad ``sample_dt`` (or a horizon too short to sample), or a
            ``z0`` that is not the states' finite numbers.
        """
        name = type(self).__name__
        if not isinstance(ocp, SwitchedOCP):
            raise WmrOcpError(
                f"{name} needs a SwitchedOCP (the declaration), got {type(ocp).__name__}"
            )
        for what, tol in (("rtol", rtol), ("atol", atol)):
            # scipy would warn and clip a tolerance <= 0, and a NaN one integrates for ever.
            if isinstance(tol, bool) or not (isinstance(tol, int | float) and 0 < tol < math.inf):
                raise WmrOcpError(f"{what} must be a finite number > 0, got {tol!r}")
        T = float(ocp.T)
        if sample_dt is None:
            sample_dt = T / SAMPLES_PER_HORIZON
            if not sample_dt > 0:  # T of a few denormals
                raise WmrOcpError(
                    f"a horizon of T = {T:g} is too short to sample (T / "
                    f"{SAMPLES_PER_HORIZON} is 0 in floating point); rescale time"
                )
        elif not (isinstance(sample_dt, int | float) and 0 < sample_dt < math.inf):
            raise WmrOcpError(f"sample_dt must be a finite number > 0 [s], got {sample_dt!r}")
        if problem := samples_problem(T, sample_dt):
            raise WmrOcpError(f"{name} over the horizon T: {problem}")
        self.states = tuple(ocp.states)
        self.modes = tuple(k.name for k in ocp.modes)
        self.rtol, self.atol, self.sample_dt = rtol, atol, sample_dt
        self.t = 0.0
        try:
            self.z = np.array(ocp.z0 if z0 is None else z0, dtype=float)
        except (TypeError, ValueError):
            raise WmrOcpError(
                f"z0 needs {len(self.states)} numbers (the states {', '.join(self.states)}), "
                f"got {z0!r}"
            ) from None
        if self.z.shape != (len(self.states),):
            raise WmrOcpError(f"z0 needs {len(self.states)} entries, got {self.z.shape}")
        if not np.all(np.isfinite(self.z)):
            raise WmrOcpError(f"z0 must be finite numbers, got {self.z.tolist()}")
        self._t = [0.0]
        self._z = [self.z.copy()]
        self._mode: list[str | None] = [None]

    def _control_names(self, mode: str) -> tuple[str, ...]:
        raise NotImplementedError

    def _piece(self, mode: str, t0: float, t1: float, u: np.ndarray) -> None:
        raise NotImplementedError


class VectorFieldPlant(PiecewisePlant):
    """Integrates a declaration's vector field under a schedule of modes and controls.

    Parameters
    ----------
    ocp
        The declaration.
    z0
        Initial state (the declaration's by default).
    rtol, atol
        Tolerances of the integration.
    sample_dt
        Spacing of the recorded samples (the pieces' ends are always recorded); by
        default ``T / 2000``.

    Raises
    ------
    WmrOcpError
        For a ``sample_dt`` that is not a finite number > 0, or that would log more than
        :data:`wmr_ocp.limits.MAX_SAMPLES` samples over the horizon.
    UserCodeError
        For a vector field that depends on ``t`` in a way the plant cannot evaluate at
        its own time (and for the errors :func:`~wmr_ocp.switched.model.declaration.build_model`
        reports).
    """

    def __init__(
        self,
        ocp: SwitchedOCP,
        z0=None,
        rtol: float = 1e-9,
        atol: float = 1e-10,
        sample_dt: float | None = None,
    ) -> None:
        self._start(ocp, z0, rtol, atol, sample_dt)
        self._f, self._controls, self._p, self._t_at = _translate(ocp)

    def _params(self, t: float) -> np.ndarray:
        """The Params' values, with the time at ``t`` for a field that reads it."""
        if self._t_at is not None:
            self._p[self._t_at] = t
        return self._p

    def _control_names(self, mode: str) -> tuple[str, ...]:
        return self._controls[mode]

    def _piece(self, mode: str, t0: float, t1: float, u: np.ndarray) -> None:
        from scipy.integrate import solve_ivp  # here: importing the loop skips scipy

        n = max(1, int(np.ceil((t1 - t0) / self.sample_dt)))
        grid = np.linspace(t0, t1, n + 1)
        f = self._f[mode]
        # An overflow ends in a clear line (PieceGuard), not in numpy's warnings.
        rhs = self._guard(lambda t, y, f=f, u=u: f(y, u, self._params(t)), mode, t0, t1)
        with np.errstate(over="ignore", invalid="ignore"):
            sol = solve_ivp(
                rhs,
                (t0, t1),
                self.z,
                t_eval=grid,
                rtol=self.rtol,
                atol=self.atol,
            )
        self._spent(rhs)
        if not sol.success:
            raise rhs.failure(sol.message)
        self._t += sol.t[1:].tolist()
        self._z += [y for y in sol.y.T[1:]]
        self._mode += [mode] * (len(sol.t) - 1)
        self.t, self.z = float(t1), sol.y[:, -1].copy()

    def frame(self):
        """The samples so far: ``t``, the states, and the mode of the piece each ends."""
        import pandas as pd

        df = pd.DataFrame(np.array(self._z), columns=list(self.states))
        df.insert(0, "t", self._t)
        df["mode"] = self._mode
        return df


MAX_EVALUATIONS = 200_000
"""Most evaluations of the vector field in one piece (10-20 s at 50-100 µs each; about
33,000 steps of RK45): an integration that needs more is one whose state overflows
slowly, or a horizon far longer than the dynamics' time scale (T = 1e9 of an oscillator
of period 1)."""


def check_pieces(pieces) -> None:
    """Raise a WmrOcpError unless ``pieces`` is a list (or tuple) of pieces."""
    if not isinstance(pieces, list | tuple):
        raise WmrOcpError(
            "a piece must be (mode, t0, t1, {control: value}), in a list of pieces; got "
            f"{type(pieces).__name__}"
        )


def check_controls(mode: str, t0: float, t1: float, controls: dict, names) -> np.ndarray:
    """A piece's controls as an array in the order of ``names`` (the mode's controls;
    those not given are 0).

    Raises
    ------
    WmrOcpError
        For a control the mode does not have (a typo would silently run at 0) or a value
        that is not a finite number.
    """
    if unknown := sorted(set(controls) - set(names), key=str):
        raise WmrOcpError(
            f"mode {mode} has no control {unknown[0]!r}; its controls: {', '.join(names) or 'none'}"
        )
    try:
        u = np.array([controls.get(c, 0.0) for c in names], dtype=float)
    except (TypeError, ValueError):
        u = np.array([math.nan])
    if not np.all(np.isfinite(u)):
        raise WmrOcpError(
            f"piece [{t0}, {t1}] of mode {mode}: the controls must be finite numbers, got "
            f"{controls!r}"
        )
    return u


def check_piece(piece, modes, t: float, sample_dt: float) -> tuple:
    """A piece ``(mode, t0, t1, {control: value})`` of a plant's schedule, checked.

    Parameters
    ----------
    piece
        The piece as given.
    modes
        The plant's modes.
    t
        The plant's time, where the piece must start.
    sample_dt
        The plant's spacing of samples (the piece must not log too many).

    Returns
    -------
    (mode, t0, t1, controls)
        With ``t0`` and ``t1`` as floats.

    Raises
    ------
    WmrOcpError
        For a piece that is not ``(mode, t0, t1, controls)`` with a known mode, numbers
        ``t0 < t1`` starting where the plant is, and a dict of controls.
    """
    if not (isinstance(piece, tuple | list) and len(piece) == 4):
        raise WmrOcpError(f"a piece must be (mode, t0, t1, {{control: value}}), got {piece!r}")
    mode, t0, t1, controls = piece
    if not isinstance(controls, dict) or not all(
        isinstance(x, int | float | np.floating | np.integer) and not isinstance(x, bool)
        for x in (t0, t1)
    ):
        raise WmrOcpError(
            f"a piece must be (mode, t0, t1, {{control: value}}) with numbers t0 "
            f"and t1, got {piece!r}"
        )
    if mode not in modes:
        raise WmrOcpError(f"unknown mode {mode!r}; modes: {', '.join(modes)}")
    # The loop's pieces end on the exact grid, so a piece starts where the last
    # ended; the tolerance is relative to the piece (horizons of any scale).
    if not t1 > t0 or abs(t0 - t) > 1e-9 * (t1 - t0):
        raise WmrOcpError(f"piece [{t0}, {t1}] does not start at the plant's t = {t}")
    if problem := samples_problem(t1 - t0, sample_dt):
        raise WmrOcpError(f"piece [{t0}, {t1}] of mode {mode}: {problem}")
    return mode, float(t0), float(t1), controls


class PieceGuard:
    """The right-hand side ``rhs(t, y)`` of one piece of mode ``mode`` on [t0, t1]. It
    stops an integration that would not end (adaptive steps can creep for hours), notes
    where the state or the field stopped being finite (the integration then fails: a
    step is never accepted with them; a trial step may still recover), and reads an
    interrupt. ``rhs`` may be replaced between the segments of a piece (the exact plant
    of regimes), which share the budget of :data:`MAX_EVALUATIONS`."""

    def __init__(self, rhs, mode: str, t0, t1, budget: int | None = None) -> None:
        self.rhs, self.mode, self.t0, self.t1 = rhs, mode, t0, t1
        # ``budget``: what is left of the plant's own budget, where it has one.
        self.limit = MAX_EVALUATIONS if budget is None else min(MAX_EVALUATIONS, budget)
        self.left = self.limit
        self.nonfinite: float | None = None
        self.last: tuple[float, float] | None = None  # (t, largest |z|) of the last call
        # CasADi runs Python's signal handlers inside its calls and drops the
        # KeyboardInterrupt they raise: the interrupt is read from the record instead.
        self.interrupt = interrupts.solver_call().__enter__()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        self.left -= 1
        if self.left < 0:
            raise WmrOcpError(
                f"integrating mode {self.mode!r} on [{self.t0:g}, {self.t1:g}]: more than "
                f"{self.limit} evaluations of the vector field (at t = {t:g}): the "
                "piece is far longer than the dynamics' time scale, or its state overflows "
                "slowly; rescale time"
            )
        self.last = (t, float(np.max(np.abs(y), initial=0.0)))
        try:
            dz = np.asarray(self.rhs(t, y), dtype=float).ravel()
        except SystemError:
            # The signal handler ran inside CasADi's own Python code (DM.__array__), and
            # its KeyboardInterrupt came out of SWIG as "returned a result with an
            # exception set": still the interrupt.
            self.interrupt.check()
            raise
        if self.nonfinite is None and not (np.isfinite(y).all() and np.isfinite(dz).all()):
            self.nonfinite = t
        self.interrupt.check()
        return dz

    def failure(self, message: str) -> WmrOcpError:
        """The error of a failed integration of the piece, with the integrator's
        ``message`` (and where the state stopped being finite, if it did)."""
        why = message
        if self.nonfinite is not None:
            why = (
                f"the state or the vector field is no longer finite from t = "
                f"{self.nonfinite:g} (an overflow, or a field that is not defined "
                f"there, such as the sqrt of a negative number); {why}"
            )
        elif self.last is not None and "step size" in message:
            # scipy's steps shrank to nothing: mostly a state that blows up in finite
            # time (dz/dt = z^2), which stays finite up to there
            t, size = self.last
            why = (
                f"the steps shrank to nothing at t = {t:g} with |z| up to {size:.3g}: a "
                f"state that grows without bound there (a blow-up in finite time), or a "
                f"field that is not smooth; {why}"
            )
        return WmrOcpError(
            f"integration of mode {self.mode} on [{self.t0}, {self.t1}] failed: {why}"
        )
