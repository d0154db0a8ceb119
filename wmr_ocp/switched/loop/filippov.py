"""The exact hybrid plant of a declaration with regimes: the piecewise field, its switches
located, and sliding motion by Filippov's convex combination.

:class:`FilippovPlant` integrates ``dz/dt = f_{k,r}(t, z, u_k)`` of the active mode ``k`` in
the regime ``r`` the signs of the switching functions ``c(z)`` select
(``scipy.integrate.solve_ivp`` with events), not the controller's smoothed field. When
``c_j`` reaches 0 (located by the integrator's root finding on its dense output: the
time is as accurate as the integration, about ``1e-10`` with the default ``rtol = 1e-10``,
inside the ``1e-9`` the tests ask) it compares the fields on both sides of the surface, with
``a = grad c_j . f_-`` and ``b = grad c_j . f_+``:

* ``a > 0`` and ``b > 0`` (or both < 0): the trajectory crosses into the other regime;
* ``a > 0 > b``: both fields push onto the surface, which is attractive; the plant slides
  on it with Filippov's convex combination ``(1 - lam) f_- + lam f_+``,
  ``lam = a / (a - b)``, which is tangent to the surface (no chattering: one event in,
  one out). It leaves when ``a`` or ``b`` reaches 0, into the side whose field no longer
  points onto the surface.

Every change is logged (:meth:`FilippovPlant.events_frame`, written as ``events.csv``):
its time, the switching function, the regimes before and after (``r-|r+`` while
sliding) and its kind (``crossing``, ``slide`` or ``leave``). A sliding motion that
reaches a second surface goes on sliding on its far side if the fields there still push
onto the first one, else leaves it by the crossing rule; a sliding motion on the
intersection of two surfaces (both sides of the second push back onto it) is not
followed (an error says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.loop.plants import SAMPLES_PER_HORIZON, PieceGuard, PiecewisePlant
from wmr_ocp.switched.loop.regimetranslate import translate_regimes
from wmr_ocp.switched.model.declaration import SwitchedOCP
from wmr_ocp.switched.model.regimes import regime_of

EVENT_COLUMNS = ("t", "function", "from", "to", "kind")
"""Columns of ``events.csv`` of a plant with regimes (kind ``crossing``, ``slide`` or
``leave``)."""

RETRIES = 2
"""Re-integrations of a segment whose samples leave its regime (each with steps
:data:`RETRY_FACTOR` times shorter)."""

RETRY_FACTOR = 16.0

SIGN_TOL = 1e-7
"""How far (relative) a sample's switching value may be on the wrong side of its regime,
or a sliding projection on the wrong sign, before the segment counts as having stepped
over an event: the integration's error, not a crossing."""

MAX_EVENTS = 10_000
"""Most integration segments in one piece (each ends at an event, whether it changes the
regime or not): more is a Zeno motion (or a chattering the plant cannot resolve), which
ends in an error rather than a run that does not end."""


@dataclass(frozen=True)
class RegimeEvent:
    """A regime change at time ``t`` on the surface of switching function ``function``."""

    t: float
    function: str
    from_: str
    to: str
    kind: str


@dataclass(frozen=True)
class _Sliding:
    """Sliding on ``c_j = 0`` between the regimes ``minus`` (``c_j < 0``) and ``plus``."""

    j: int
    minus: str
    plus: str

    @property
    def label(self) -> str:
        return f"{self.minus}|{self.plus}"


class FilippovPlant(PiecewisePlant):
    """Integrates a declaration's regimes exactly under a schedule of modes and controls.

    Parameters
    ----------
    ocp
        A declaration with regimes; it may differ from the controller's in its
        parameters (model mismatch), with the same states, modes and regimes.
    z0
        Initial state (the declaration's by default).
    rtol, atol
        Tolerances of the integration.
    sample_dt
        Spacing of the recorded samples (pieces' ends and events are always recorded); by
        default ``T / 2000``.

    Attributes
    ----------
    t : float
        The plant's time.
    regime : str
        The current regime, or ``r-|r+`` while sliding.
    events : list of RegimeEvent
        Every regime change so far.

    Raises
    ------
    WmrOcpError
        For a declaration without regimes, a bad ``z0`` or ``sample_dt``.
    UserCodeError
        For a field that depends on ``t`` in a way the plant cannot evaluate at its own
        time (:mod:`~wmr_ocp.switched.loop.regimetranslate`).
    """

    def __init__(
        self,
        ocp: SwitchedOCP,
        z0=None,
        rtol: float = 1e-10,
        atol: float = 1e-12,
        sample_dt: float | None = None,
    ) -> None:
        self._start(ocp, z0, rtol, atol, sample_dt)
        self.fns = translate_regimes(ocp)
        self.reg = ocp.regimes
        # The events are found by sign changes between accepted steps: a step longer than
        # this could step over a surface c crosses and crosses back (or over a leave of
        # the sliding) with low-order fields, whose steps grow without bound.
        self.max_step = min(self.sample_dt, float(ocp.T) / SAMPLES_PER_HORIZON)
        self.events: list[RegimeEvent] = []
        c = self._c(self.z)
        self._regime: str | None = regime_of(self.reg, c)
        self._sliding: _Sliding | None = None
        self._pending = self._regime is None  # starts on a surface: decided by the fields
        self._armed: dict[int, float] = {}  # {surface just left: its new side}
        self._label: list[str] = [self.regime]

    # -- the functions ------------------------------------------------------------------
    def _c(self, z) -> np.ndarray:
        return np.asarray(self.fns.switching(z, self.fns.p), dtype=float).ravel()

    def _grad(self, z, j: int) -> np.ndarray:
        return np.asarray(self.fns.gradient(z, self.fns.p), dtype=float)[j]

    def _f(self, mode: str, regime: str, z, u, t: float) -> np.ndarray:
        p = self.fns.params(t)
        return np.asarray(self.fns.fields[mode, regime](z, u, p), dtype=float).ravel()

    @property
    def regime(self) -> str:
        """The current regime, or ``r-|r+`` while sliding."""
        if self._sliding is not None:
            return self._sliding.label
        if self._regime is None:  # at a start on a surface, before the fields decide
            zero = [j for j, v in zip(self.reg.functions, self._c(self.z), strict=True) if v == 0]
            return "|".join(f"{j}=0" for j in zero)
        return self._regime

    def _sides(self, z, j: int, signs: np.ndarray) -> tuple[str, str]:
        """The regimes on the negative and positive side of ``c_j = 0`` at the signs."""
        lo, hi = signs.copy(), signs.copy()
        lo[j], hi[j] = -1.0, 1.0
        return regime_of(self.reg, lo), regime_of(self.reg, hi)

    def _signs(self, z) -> np.ndarray:
        """The signs of the current regime's region (from the values, 0 taken as +1)."""
        return np.where(self._c(z) < 0, -1.0, 1.0)

    # -- the plant interface (state and apply: PiecewisePlant's) ------------------------
    def _control_names(self, mode: str) -> tuple[str, ...]:
        return tuple(self.fns.controls[mode])

    def _piece(self, mode: str, t0: float, t1: float, u: np.ndarray) -> None:
        # More than MAX_EVENTS events (integration segments) in a piece, or a failed
        # integration, is a WmrOcpError of _run.
        self._run(mode, t1, u)

    def _run(self, mode: str, t1: float, u: np.ndarray) -> None:
        # One budget of evaluations for the piece's segments, a clear line where the
        # state overflows, and the interrupt read (as the plant without regimes).
        guard = self._guard(None, mode, self.t, t1)
        logged = len(self.events)
        try:
            for _ in range(MAX_EVENTS):
                if self._pending:
                    self._decide(mode, u, self.t, None)
                if self.t >= t1:
                    return
                guard.interrupt.check()
                self._segment(mode, t1, u, guard)
        finally:
            self._spent(guard)
        raise WmrOcpError(
            f"more than {MAX_EVENTS} events ({len(self.events) - logged} of them regime "
            f"changes) in the piece of mode {mode!r} before t = {t1:g}, the last at "
            f"t = {self.t:.9g}: a Zeno motion the plant cannot follow"
        )

    def _rhs(self, mode: str, u: np.ndarray):
        if self._sliding is None:
            regime = self._regime
            return lambda t, z: self._f(mode, regime, z, u, t)
        s = self._sliding

        def sliding(t, z):
            fm, fp = self._f(mode, s.minus, z, u, t), self._f(mode, s.plus, z, u, t)
            g = self._grad(z, s.j)
            a, b = g @ fm, g @ fp
            lam = a / (a - b) if a != b else 0.5
            return (1.0 - lam) * fm + lam * fp

        return sliding

    def _events(self, mode: str, u: np.ndarray, t_start: float) -> list:
        """The event functions of the segment: each switching function, and while
        sliding the two projections ``a`` and ``b``. A function that is 0 where the
        segment starts (the surface just crossed) reads as its new side's sign there, so
        that it is not found again at once."""
        z0 = self.z.copy()
        c0 = self._c(z0)
        events = []
        for j in range(len(c0)):
            if self._sliding is not None and j == self._sliding.j:
                continue
            side, offset = (-1.0 if c0[j] < 0 else 1.0), 0.0
            if j in self._armed:
                # The surface just left: its value there is 0 up to the integration's
                # error, of either sign; what counts is its change from there.
                side, offset = self._armed[j], c0[j]

            def ev(t, z, j=j, side=side, offset=offset):
                v = 0.0 if t <= t_start else self._c(z)[j] - offset
                # an exact 0 stays on its side (a motion along the surface, f = 0): the
                # integrator would take it for a new crossing at every step
                return v if v != 0.0 else side * 1e-300

            ev.terminal = True
            events.append((("c", j), ev))
        self._armed = {}  # for the segment right after its event only
        if self._sliding is not None:
            s = self._sliding

            def proj(t, z, which):
                if t <= t_start:
                    return 1e-300 if which == "a" else -1e-300
                g = self._grad(z, s.j)
                return g @ self._f(mode, s.minus if which == "a" else s.plus, z, u, t)

            for which in ("a", "b"):
                ev = lambda t, z, w=which: proj(t, z, w)  # noqa: E731
                ev.terminal = True
                events.append(((which, s.j), ev))
        return events

    def _segment(self, mode: str, t1: float, u: np.ndarray, guard: PieceGuard) -> None:
        from scipy.integrate import solve_ivp  # here: importing the loop skips scipy

        t0 = self.t
        armed = self._armed
        n = max(1, int(np.ceil((t1 - t0) / self.sample_dt)))
        grid = np.linspace(t0, t1, n + 1)
        max_step = self.max_step
        for _ in range(RETRIES + 1):
            self._armed = armed
            events = self._events(mode, u, t0)
            guard.rhs = self._rhs(mode, u)
            with np.errstate(over="ignore", invalid="ignore"):
                sol = solve_ivp(
                    guard,
                    (t0, t1),
                    self.z,
                    t_eval=grid,
                    events=[e for _, e in events] or None,
                    rtol=self.rtol,
                    atol=self.atol,
                    max_step=max_step,
                    dense_output=False,
                )
            if sol.status == -1:
                raise guard.failure(sol.message)
            hit = None
            if sol.status == 1:
                for (kind, j), te, ye in zip(
                    [k for k, _ in events], sol.t_events, sol.y_events, strict=True
                ):
                    if len(te) and (hit is None or te[0] < hit[2]):
                        hit = (kind, j, float(te[0]), ye[0].copy())
            keep = sol.t[1:] if hit is None else sol.t[1:][sol.t[1:] < hit[2]]
            zs = sol.y.T[1 : 1 + len(keep)]
            if self._consistent(mode, u, keep, zs, armed):
                break
            # A sample outside the regime (or the sliding) the segment ran in: an event
            # fell between two steps; the same segment again, with shorter steps.
            max_step = min(max_step, t1 - t0) / RETRY_FACTOR
        self._record(keep, zs, mode)
        if hit is None:
            self.t, self.z = float(t1), sol.y[:, -1].copy()
            self._record([self.t], [self.z], mode)
            return
        kind, j, te, ye = hit
        self.t, self.z = te, ye
        self._decide(mode, u, te, (kind, j))
        self._record([self.t], [self.z], mode)

    def _consistent(self, mode: str, u: np.ndarray, ts, zs, armed) -> bool:
        """Whether the samples ``zs`` of a segment stay in its regime, or while sliding
        keep ``a >= 0 >= b`` (``lam`` in [0, 1]), up to the integration's tolerance;
        the surface just left (``armed``) and the sliding surface are not judged."""
        tol = SIGN_TOL
        skip = set(armed)
        if self._sliding is not None:
            skip.add(self._sliding.j)
            signs = dict(zip(self.reg.functions, self.reg.signs[self._sliding.minus], strict=True))
        else:
            signs = dict(zip(self.reg.functions, self.reg.signs[self._regime], strict=True))
        for t, z in zip(ts, zs, strict=True):
            c = self._c(z)
            for j, name in enumerate(self.reg.functions):
                if j not in skip and signs[name] * c[j] < -tol * (1.0 + abs(c[j])):
                    return False
            if self._sliding is not None:
                s = self._sliding
                g = self._grad(z, s.j)
                a = g @ self._f(mode, s.minus, z, u, t)
                b = g @ self._f(mode, s.plus, z, u, t)
                if a < -tol * (1.0 + abs(a - b)) or b > tol * (1.0 + abs(a - b)):
                    return False
        return True

    def _record(self, ts, zs, mode: str) -> None:
        for t, z in zip(ts, zs, strict=True):
            if t <= self._t[-1] and self._mode[-1] == mode and self._label[-1] == self.regime:
                continue
            self._t.append(float(t))
            self._z.append(np.array(z, dtype=float))
            self._mode.append(mode)
            self._label.append(self.regime)

    def _decide(self, mode: str, u: np.ndarray, t: float, hit) -> None:
        """The regime after an event (or at a start on a surface)."""
        self._pending = False
        z = self.z
        before = self.regime
        if hit is not None and hit[0] in ("a", "b"):
            s = self._sliding
            self._sliding = None
            self._regime = s.minus if hit[0] == "a" else s.plus
            self._armed = {s.j: -1.0 if hit[0] == "a" else 1.0}
            self._log(t, hit[1], before, self._regime, "leave")
            return
        c = self._c(z)
        if hit is None:  # a start on one or more surfaces
            zero = [j for j, v in enumerate(c) if v == 0.0]
            if not zero:
                self._regime = regime_of(self.reg, c)
                return
            j = zero[0]
        else:
            j = hit[1]
        signs = self._signs(z)
        if self._sliding is not None:  # another function crossed while sliding
            self._cross_while_sliding(mode, u, t, z, j, signs, before)
            return
        minus, plus = self._sides(z, j, signs)
        g = self._grad(z, j)
        a = g @ self._f(mode, minus, z, u, t)
        b = g @ self._f(mode, plus, z, u, t)
        if a > 0 > b:
            self._sliding, self._regime, self._armed = _Sliding(j, minus, plus), None, {}
            self._log(t, self.reg.functions[j], before, self.regime, "slide")
            return
        if a >= 0 and b >= 0:
            new = plus
        elif a <= 0 and b <= 0:
            new = minus
        else:  # a repelling surface: each side's field points away; keep the old side
            new = self._regime if self._regime is not None else plus
        self._regime = new
        self._armed = {j: 1.0 if new == plus else -1.0}
        if new != before:
            self._log(t, self.reg.functions[j], before, new, "crossing")

    def _f_crosses(self, mode, u, z, j) -> float:
        """``grad c_j`` along the sliding motion, to tell the side it goes into."""
        g = self._grad(z, j)
        return float(g @ self._rhs(mode, u)(self.t, z))

    def _cross_while_sliding(self, mode, u, t, z, k: int, signs, before: str) -> None:
        """Sliding on ``c_j = 0``, the motion reaches ``c_k = 0``: it goes on sliding
        on the far side if both fields there still push onto ``c_j = 0``; otherwise it
        leaves ``c_j = 0`` by the crossing rule (both projections >= 0: the side
        ``c_j > 0``; both <= 0: ``c_j < 0``). A motion that the far side sends back
        onto ``c_k = 0`` would slide on the intersection of the two surfaces, which
        this plant does not follow (an error says so)."""
        s = self._sliding
        signs[k] = 1.0 if self._f_crosses(mode, u, z, k) > 0 else -1.0
        minus, plus = self._sides(z, s.j, signs)
        g = self._grad(z, s.j)
        a, b = g @ self._f(mode, minus, z, u, t), g @ self._f(mode, plus, z, u, t)
        if a > 0 > b:
            self._sliding = _Sliding(s.j, minus, plus)
            self._armed = {k: signs[k]}
            self._log(t, k, before, self.regime, "crossing")
            into = self._f_crosses(mode, u, z, k)
        else:
            # Not attracted on the far side: a repelling surface there (a < 0 < b)
            # goes on in the side c_j > 0, as at a start on a surface.
            side = -1.0 if (a <= 0 and b <= 0 and not (a == 0 and b == 0)) else 1.0
            self._sliding = None
            self._regime = minus if side < 0 else plus
            self._armed = {s.j: side, k: signs[k]}
            # Two events at one time: the crossing of c_k, then the leave of c_j.
            self._log(t, k, before, f"{minus}|{plus}", "crossing")
            self._log(t, s.j, f"{minus}|{plus}", self._regime, "leave")
            into = float(self._grad(z, k) @ self._f(mode, self._regime, z, u, t))
        if into * signs[k] < 0:
            raise WmrOcpError(
                f"at t = {self.t:.9g} the plant slides on {self.reg.functions[s.j]} = 0 "
                f"and reaches {self.reg.functions[k]} = 0, where the fields on both sides "
                "push back onto it: a motion on the intersection of two surfaces, which "
                "this plant does not follow"
            )

    def _log(self, t: float, j, before: str, after: str, kind: str) -> None:
        name = j if isinstance(j, str) else self.reg.functions[j]
        self.events.append(RegimeEvent(float(t), name, before, after, kind))

    # -- the logs ---------------------------------------------------------------------------
    def frame(self):
        """The samples so far: ``t``, the states, the mode of the piece and the regime."""
        import pandas as pd

        df = pd.DataFrame(np.array(self._z), columns=list(self.states))
        df.insert(0, "t", self._t)
        df["mode"] = self._mode
        df["regime"] = self._label
        return df

    def events_frame(self):
        """The regime changes as a table (columns :data:`EVENT_COLUMNS`)."""
        import pandas as pd

        rows = [(e.t, e.function, e.from_, e.to, e.kind) for e in self.events]
        return pd.DataFrame(rows, columns=list(EVENT_COLUMNS))
