"""Exact hybrid plant simulator of the Hilare robot (the paper's "physical system").

This is a hybrid automaton, not the smoothed controller model:

* each wheel is in a *regime*, rolling or sliding. A rolling wheel's slip is held at zero
  by constraint forces solved from the differentiated constraints
  (:func:`wmr_ocp.hilare.equations.rolling_forces`); a sliding wheel feels exact Coulomb
  friction (4);
* the transitions are located as events of :func:`scipy.integrate.solve_ivp`:
  rolling -> sliding when the constraint force leaves the static friction cone (3),
  sliding -> rolling when the slip falls to zero (to ``slip_tol``) and the force needed to
  keep it there fits the cone (5); patch edges of the friction map are events too;
* the drive energy is booked in an energy ledger integrated with the state.

The plant never imports the controller.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare import equations as hilare
from wmr_ocp.hilare.config import RobotParams
from wmr_ocp.hilare.friction import FrictionMap
from wmr_ocp.hilare.plant.contact import ROLLING, SLIDING, ContactResolution
from wmr_ocp.hilare.plant.events import EventLocation
from wmr_ocp.hilare.plant.result import EnergyLedger, RegimeEvent, SimulationResult, SurfaceEvent
from wmr_ocp.hilare.plant.schedule import Segment


@dataclass(frozen=True)
class PlantOptions:
    """Numerical settings of the plant simulator.

    Attributes
    ----------
    rtol, atol : float
        Tolerances of the integrator (DOP853).
    slip_tol : float
        Slip speed [m/s] at which a sliding wheel counts as having stopped slipping; the
        remainder is removed by a contact impulse (booked as friction loss).
    stabilize : float
        Baumgarte rate [1/s] on the rolling constraints. 0 by default: with the exact
        index-reduced law the slip is a linear invariant, which Runge-Kutta methods keep
        to round-off, whereas a Baumgarte term is a stiff mode that long steps amplify.
    sample_dt : float
        Spacing of the logged samples [s]; event instants are always logged too.
    max_events : int
        Events allowed in one segment before the run is stopped as Zeno-like.
    max_step : float
        Longest integrator step [s], so that no event hides between two steps.
    max_rhs_calls : int
        Right-hand side evaluations allowed while the simulated time advances by less than
        ``stall_span`` before the run is stopped as stalled (a guard: a healthy second of
        motion takes under a thousand, since steps are at most ``max_step`` long). The
        count restarts every ``stall_span`` of simulated time and at every event, so a
        long steady motion is never mistaken for a stall.
    stall_span : float
        Simulated time [s] over which ``max_rhs_calls`` is counted.
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    slip_tol: float = 1e-9
    stabilize: float = 0.0
    sample_dt: float = 0.01
    max_events: int = 200
    max_rhs_calls: int = 200_000
    max_step: float = 0.02
    stall_span: float = 1.0

    def __post_init__(self) -> None:
        # Options built in code get the same care as flags: a zero or NaN spacing would
        # hang or misbehave deep in the integration instead of failing here.
        for name in ("rtol", "atol", "slip_tol", "sample_dt", "max_step", "stall_span"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise WmrOcpError(f"PlantOptions.{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.stabilize) and self.stabilize >= 0):
            raise WmrOcpError(f"PlantOptions.stabilize must be >= 0, got {self.stabilize!r}")
        for name in ("max_events", "max_rhs_calls"):
            if getattr(self, name) < 1:
                raise WmrOcpError(f"PlantOptions.{name} must be >= 1, got {getattr(self, name)}")


class HybridPlant(ContactResolution, EventLocation):
    """The plant as a stateful object, advanced one schedule at a time.

    Parameters
    ----------
    robot
        Robot parameters.
    friction
        The ground.
    z0
        Initial state.
    t0
        Initial time.
    options
        Numerical settings.

    Notes
    -----
    At the start each wheel rolls if its slip is within ``slip_tol`` and the force to keep
    it rolling fits the static cone; otherwise it slides.
    """

    def __init__(
        self,
        robot: RobotParams,
        friction: FrictionMap,
        z0: Iterable[float],
        t0: float = 0.0,
        options: PlantOptions | None = None,
    ) -> None:
        self.p = robot
        self.friction = friction
        self.opt = options or PlantOptions()
        self.t = float(t0)
        self.z = [float(v) for v in z0]
        if len(self.z) != 8 or not all(math.isfinite(v) for v in self.z):
            raise WmrOcpError(f"initial state must be 8 finite numbers, got {self.z}")
        self.ledger = np.zeros(8)  # (spent, absorbed, recovered, friction) x 2 wheels
        self.impulse_loss = 0.0
        self.kinetic0 = hilare.kinetic_energy(self.z, robot)
        self.regime = [SLIDING, SLIDING]
        self.armed = [True, True]
        self.breakaway = [(0.0, 0.0), (0.0, 0.0)]
        self.events: list[RegimeEvent] = []
        self.surface_events: list[SurfaceEvent] = []
        self._samples: list[tuple] = []
        self._stall_dt = 1e-7
        self._mu = self._mu_now(self.z)
        self._surface = self._surface_names(self.z)
        s = hilare.slip_velocities(self.z, robot)
        for i in (0, 1):
            if math.hypot(s[2 * i], s[2 * i + 1]) <= self.opt.slip_tol:
                self.regime[i] = ROLLING
        seg0 = Segment(self.t, self.t + 1.0, "pp", 0.0, 0.0)
        self._resolve(seg0, log=False)
        # A wheel that starts sliding was never rolling: no breakaway direction.
        self._next_sample = self.t

    # -----------------------------------------------------------------------------------
    # Friction map
    # -----------------------------------------------------------------------------------
    def _record(self, t, z, seg: Segment, torques_forces) -> None:
        u, F = torques_forces(z)
        self._samples.append(
            (t, *z, *u, seg.mode, self.regime[0], self.regime[1], *F, "|".join(self._surface))
        )

    def advance(self, segments: Iterable[Segment]) -> None:
        """Run the plant through ``segments`` (contiguous, starting at the current time)."""
        for seg in segments:
            if abs(seg.t0 - self.t) > 1e-9 * max(1.0, abs(self.t)):
                raise WmrOcpError(
                    f"segment starts at t = {seg.t0}, but the plant is at t = {self.t}"
                )
            self._run_segment(seg)

    def _run_segment(self, seg: Segment) -> None:
        from scipy.integrate import solve_ivp  # here: the controller's imports skip scipy

        self._resolve(seg)
        n_events = 0
        t_end = seg.t1
        while self.t < t_end - 1e-13:
            # Integration error lets the slip of a rolling wheel creep away from zero over
            # long runs; project it back (an impulse booked as friction loss) at every start.
            s = hilare.slip_velocities(self.z, self.p)
            if any(
                self.regime[i] == ROLLING and math.hypot(s[2 * i], s[2 * i + 1]) > 1e-12
                for i in (0, 1)
            ):
                self._stick(self.regime)
            rhs, torques_forces = self._rhs_factory(seg)
            events, tags = self._event_functions(seg, torques_forces)
            self._record(self.t, self.z, seg, torques_forces)
            # Samples every sample_dt, and always the segment end, so that the last
            # returned point is the state at t_end when no event stops the run.
            grid = np.append(self._sample_grid(self.t, t_end), t_end)
            y0 = np.array(self.z + self.ledger.tolist())
            sol = solve_ivp(
                rhs,
                (self.t, t_end),
                y0,
                method="DOP853",
                t_eval=grid,
                events=events,
                rtol=self.opt.rtol,
                atol=self.opt.atol,
                # Events are seen only as sign changes between steps: a long step could
                # jump over a patch chord or a brief excursion past the cone.
                max_step=self.opt.max_step,
            )
            if sol.status == -1:
                raise WmrOcpError(f"plant integration failed at t = {self.t:.6f}: {sol.message}")
            ys = np.asarray(sol.y)
            for t, y in zip(sol.t, ys.T, strict=True):
                if t > self.t:
                    self._record(float(t), y[:8].tolist(), seg, torques_forces)
            if sol.status == 1:
                k = next(k for k, te in enumerate(sol.t_events) if len(te))
                t_ev = float(sol.t_events[k][0])
                y_ev = sol.y_events[k][0]
            else:
                k, t_ev, y_ev = None, t_end, ys[:, -1]
            if not np.all(np.isfinite(y_ev)):
                raise WmrOcpError(f"plant state became non-finite near t = {t_ev:.6f}")
            self.t = t_ev
            self.z = y_ev[:8].tolist()
            self.ledger = np.array(y_ev[8:])
            if k is None:
                break
            self._record(self.t, self.z, seg, torques_forces)  # state just before the event
            n_events += 1
            if n_events > self.opt.max_events:
                raise WmrOcpError(
                    f"more than {self.opt.max_events} events in the segment starting at "
                    f"t = {seg.t0}: the contact chatters (Zeno-like); check the schedule"
                )
            self._handle_event(tags[k], seg)

    def _handle_event(self, tag, seg: Segment) -> None:
        kind, i = tag
        if kind == "slide":
            self._resolve(seg, at_cone=i)
        elif kind == "roll":
            self._resolve(seg)
        elif kind == "rearm":
            self.armed[i] = True
        elif kind == "stall":
            before = list(self.regime)
            self._resolve(seg)
            if self.regime == before:
                self._stall_dt *= 2.0
        elif kind == "edge":
            old = self._surface
            self._mu = self._mu_now(self.z, nudge=1e-7)
            self._surface = self._surface_names(self.z, nudge=1e-7)
            for w, (a, b) in enumerate(zip(old, self._surface, strict=True)):
                if a != b:
                    where = "" if self.friction.evaluate_at == "com" else w + 1
                    self.surface_events.append(SurfaceEvent(self.t, where, a, b))
            self._resolve(seg)

    def _sample_grid(self, t0: float, t1: float) -> np.ndarray:
        dt = self.opt.sample_dt
        k0 = math.floor(t0 / dt + 1e-9) + 1
        k1 = math.ceil(t1 / dt - 1e-9) - 1
        if k1 < k0:
            return np.array([])
        return np.arange(k0, k1 + 1) * dt

    # -----------------------------------------------------------------------------------
    # Results
    # -----------------------------------------------------------------------------------
    def energy(self) -> EnergyLedger:
        """The energy ledger so far."""
        led = self.ledger
        return EnergyLedger(
            spent=(float(led[0]), float(led[1])),
            absorbed=(float(led[2]), float(led[3])),
            recovered=(float(led[4]), float(led[5])),
            friction=(float(led[6]), float(led[7])),
            impulse_loss=self.impulse_loss,
            kinetic_initial=self.kinetic0,
            kinetic_final=hilare.kinetic_energy(self.z, self.p),
        )

    def result(self) -> SimulationResult:
        """Everything logged so far, as a result object."""
        return SimulationResult.from_samples(
            self._samples,
            events=list(self.events),
            surface_events=list(self.surface_events),
            energy=self.energy(),
            final_state=tuple(self.z),
            final_regime=tuple(self.regime),
        )


def simulate(
    robot: RobotParams,
    friction: FrictionMap,
    z0: Iterable[float],
    segments: list[Segment],
    options: PlantOptions | None = None,
) -> SimulationResult:
    """Simulate the exact hybrid plant through a schedule.

    Parameters
    ----------
    robot
        Robot parameters.
    friction
        The ground (uniform surface and patches).
    z0
        Initial state ``[x, y, theta, vx, vy, omega, w1, w2]``.
    segments
        Contiguous schedule; the run starts at ``segments[0].t0``.
    options
        Numerical settings.

    Returns
    -------
    SimulationResult
    """
    if not segments:
        raise WmrOcpError("the schedule is empty")
    plant = HybridPlant(robot, friction, z0, segments[0].t0, options)
    plant.advance(segments)
    return plant.result()
