"""The Hilare robot as a declaration for the generic switched-OCP builder.

This is the controller's model (paper Section IV): the same equations as the plant
(:mod:`wmr_ocp.hilare.equations`), with the two smoothings an NLP needs:

* friction: the regularized Coulomb law ``F = -mu_d N v_r / sqrt(|v_r|^2 + eps^2)`` with
  ``eps = friction_eps`` of the scenario (0.05 m/s by default). The controller uses the
  dynamic coefficient, so it never plans on more traction than a sliding wheel has;
* the brake saturation, smoothed by :func:`wmr_ocp.hilare.smooth_brake_torque`.

The friction coefficient is a smooth function of position: the ground's ``mu_d`` plus,
for every patch the controller knows or may learn of, ``active * (mu_patch - mu_ground)``
times a smooth indicator of the annulus (tanh steps of width ``patch_edge``). All numbers
(coefficients, radii, centres, the ``active`` flags) are mutable Params, so learning of a
patch during MPC is a parameter change, never a rebuild.

Cost: (20) with the soft terminal term (21), the weights of the scenario.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.hilare import equations as hilare
from wmr_ocp.hilare.config import MODES, STATE_NAMES, Detection, Scenario
from wmr_ocp.hilare.friction import Patch
from wmr_ocp.hilare.plant.schedule import ControlPlan, Segment
from wmr_ocp.switched.model import Mode, SwitchedOCP, build_model
from wmr_ocp.switched.model.discretize import discretization, discretize, initialize_linear
from wmr_ocp.switched.results.solution import Solution, solved_metrics


def detection_slot(d: Detection) -> str:
    """The name of the controller model's patch slot that a detection switches on."""
    return f"detected {d.patch}"


def patch_slots(sc: Scenario) -> dict[str, tuple[Patch, bool]]:
    """The patches the controller model carries, by slot name: (patch with the
    controller's coefficients, active from the start). Known patches are active (slot:
    the patch's name); patches it may detect carry the detection's estimates and start
    inactive (slot: :func:`detection_slot`)."""
    slots = {p.name: (p, True) for p in sc.controller.friction.patches}
    plant = {p.name: p for p in sc.plant_friction.patches}
    for d in sc.controller.detections:
        geo = plant[d.patch]
        patch = Patch(geo.name, geo.r1, geo.r2, d.mu_s, d.mu_d, geo.center)
        slots[detection_slot(d)] = (patch, False)
    return slots


def hilare_ocp(sc: Scenario) -> SwitchedOCP:
    """The WMR's embedded problem for scenario ``sc``."""
    p = sc.robot
    ctl = sc.controller
    eps, beps = ctl.friction_eps, ctl.brake_eps
    slots = patch_slots(sc)
    w_edge = ctl.patch_edge

    def declare(m):
        m.mu_ground = pyo.Param(initialize=ctl.friction.mu_d, mutable=True)
        m.P = pyo.Set(initialize=list(slots), ordered=True, doc="patch slots by name")

        def per_slot(get):
            return pyo.Param(m.P, initialize={n: get(*v) for n, v in slots.items()}, mutable=True)

        m.patch_mu = per_slot(lambda s, a: s.mu_d)
        m.patch_active = per_slot(lambda s, a: float(a))
        m.patch_r1 = per_slot(lambda s, a: s.r1)
        m.patch_r2 = per_slot(lambda s, a: s.r2)
        m.patch_cx = per_slot(lambda s, a: s.center[0])
        m.patch_cy = per_slot(lambda s, a: s.center[1])

        def mu_rule(m, t):
            mu = m.mu_ground
            for i in m.P:
                rho = pyo.sqrt(
                    (m.zc["x", t] - m.patch_cx[i]) ** 2
                    + (m.zc["y", t] - m.patch_cy[i]) ** 2
                    + 1e-12
                )
                inside = (
                    0.25
                    * (1 + pyo.tanh((rho - m.patch_r1[i]) / w_edge))
                    * (1 + pyo.tanh((m.patch_r2[i] - rho) / w_edge))
                )
                mu = mu + m.patch_active[i] * (m.patch_mu[i] - m.mu_ground) * inside
            return mu

        m.mu = pyo.Expression(m.t, rule=mu_rule)

        def force_rule(m, i, t):
            z = [m.zc[s, t] for s in STATE_NAMES]
            s = hilare.slip_velocities(z, p)
            k = i // 2
            f = hilare.smooth_coulomb_force(
                s[2 * k], s[2 * k + 1], m.mu[t], p.N_load, eps, sqrt=pyo.sqrt
            )
            return f[i % 2]

        m.F = pyo.Expression(range(4), m.t, rule=force_rule)
        m.brake = pyo.Expression(
            [1, 2],
            m.t,
            rule=lambda m, i, t: hilare.smooth_brake_torque(
                m.zc[f"w{i}", t], p, beps, sqrt=pyo.sqrt
            ),
        )

    def torque(m, mode, t, u, wheel):
        if mode[wheel - 1] == "p":
            return u[f"u{wheel}"]
        return m.brake[wheel, t]

    def vector_field(m, mode, t, z, u):
        zz = [z[s] for s in STATE_NAMES]
        F = [m.F[i, t] for i in range(4)]
        return hilare.state_derivative(
            zz, (torque(m, mode, t, u, 1), torque(m, mode, t, u, 2)), F, p, sin=pyo.sin, cos=pyo.cos
        )

    c = sc.cost

    def running_cost(m, mode, t, z, u):
        e = 0.0
        if mode[0] == "p":
            e = e + c.c1 * u["u1"] ** 2
        if mode[1] == "p":
            e = e + c.c2 * u["u2"] ** 2
        return e

    def path_cost(m, t, z):
        s = hilare.slip_velocities([z[n] for n in STATE_NAMES], p)
        return c.c3 * (s[0] ** 2 + s[1] ** 2 + s[2] ** 2 + s[3] ** 2)

    lim = (-p.u_max, p.u_max)
    modes = tuple(Mode(k, {f"u{w}": lim for w in (1, 2) if k[w - 1] == "p"}) for k in MODES)
    target = tuple(None if n in sc.free else v for n, v in zip(STATE_NAMES, sc.z_f, strict=True))
    return SwitchedOCP(
        states=STATE_NAMES,
        modes=modes,
        vector_field=vector_field,
        running_cost=running_cost,
        z0=sc.z0,
        T=sc.T,
        target=target,
        terminal="soft",
        terminal_weight=c.c0,
        path_cost=path_cost,
        declare=declare,
        # The scenario's values stand for every number the declaration puts into the
        # expressions (the translation cache's key).
        key=hashlib.sha256(repr(replace(sc, source=None)).encode()).hexdigest(),
    )


def build_wmr_model(
    sc: Scenario, N: int | None = None, scheme: str | None = None
) -> pyo.ConcreteModel:
    """Declare, discretize and initialize the WMR's ESOCP for scenario ``sc``.

    Parameters
    ----------
    sc
        The scenario (horizon, weights, controller knowledge).
    N, scheme
        Grid and scheme; the scenario's by default.
    """
    m = build_model(hilare_ocp(sc))
    discretize(m, sc.N if N is None else N, sc.scheme if scheme is None else scheme)
    initialize_linear(m)
    return m


def state_bounds(sc: Scenario, margin: float = 0.05) -> dict[str, tuple[float, float]]:
    """Bounds that every trajectory of the controller model keeps on ``[0, T]``.

    The smooth friction force of a wheel is below ``mu N`` in magnitude (``mu``: the
    largest dynamic coefficient the controller may use, ground or patch) and a torque is
    at most ``u_max``. So the speed grows by at most ``2 mu N / M`` per second (the
    turning term ``omega x v`` only rotates the body-frame velocity), the yaw rate by
    ``2 L mu N / J``, a wheel's spin by ``(r mu N + u_max) / I_w``; positions and heading
    move at most by these bounds integrated over ``[0, T]``. The implicit midpoint
    rule keeps these bounds exactly (it conserves ``|v|^2`` under the rotation, so
    ``|v_j| - |v_{j-1}| <= h |F| / M``). They are loose, but valid, so they can be given
    to a global solver without changing the problem; ``margin`` widens them by 5 %.
    """
    p, T = sc.robot, sc.T
    z0 = dict(zip(STATE_NAMES, sc.z0, strict=True))
    mus = [sc.controller.friction.mu_d] + [s.mu_d for s, _ in patch_slots(sc).values()]
    F = max(mus) * p.N_load
    k = 1 + margin
    v0, a = float(np.hypot(z0["vx"], z0["vy"])), 2 * F / p.M  # speed and its growth
    om0, b = abs(z0["omega"]), 2 * p.L * F / p.J
    v_max, om_max = (v0 + a * T) * k, (om0 + b * T) * k
    dist = (v0 * T + 0.5 * a * T**2) * k  # the speed bound integrated over [0, T]
    turn = (om0 * T + 0.5 * b * T**2) * k
    out = {
        "x": (z0["x"] - dist, z0["x"] + dist),
        "y": (z0["y"] - dist, z0["y"] + dist),
        "theta": (z0["theta"] - turn, z0["theta"] + turn),
        "vx": (-v_max, v_max),
        "vy": (-v_max, v_max),
        "omega": (-om_max, om_max),
    }
    for w in ("w1", "w2"):
        w_max = (abs(z0[w]) + (p.r * F + p.u_max) * T / p.I_w) * k
        out[w] = (-w_max, w_max)
    return out


def metrics(m: pyo.ConcreteModel) -> dict:
    """Numbers of a solved model: terminal error, largest defect, bang-bang share, and
    the number of mode switches (:class:`~wmr_ocp.switched.results.solution.Solution`);
    ``{}`` if no solver has loaded a point into it."""
    return solved_metrics(m)


def solution_table(m: pyo.ConcreteModel, sc: Scenario, sol: Solution | None = None):
    """The planned trajectory: the generic solution table (states at the grid points;
    weights and controls of interval ``[t_j, t_{j+1})`` in row ``j``) with the effective
    torque of each wheel, ``u1_eff`` and ``u2_eff``, after the states. ``sol``: the
    model's :class:`~wmr_ocp.switched.results.solution.Solution` if read already (its
    defect check walks every state equation)."""
    sol = Solution.from_model(m) if sol is None else sol
    df = sol.to_dataframe()
    p = sc.robot
    eff = {1: np.zeros(sol.N), 2: np.zeros(sol.N)}
    for j, t in enumerate(discretization(m).first_points):
        for wheel in (1, 2):
            brake = hilare.brake_torque(pyo.value(m.zc[f"w{wheel}", t]), p)
            eff[wheel][j] = sum(
                sol.alpha[j, i]
                * (sol.controls[(k, f"u{wheel}")][j] if k[wheel - 1] == "p" else brake)
                for i, k in enumerate(sol.modes)
            )
    at = 1 + len(STATE_NAMES)
    df.insert(at, "u1_eff", np.append(eff[1], np.nan))
    df.insert(at + 1, "u2_eff", np.append(eff[2], np.nan))
    return df


def control_plan(m: pyo.ConcreteModel) -> ControlPlan:
    """The solved model's controls as a plan on its grid (for the duty cycle or SUR): mode
    weights and per-mode torques in the order of :data:`~wmr_ocp.hilare.config.MODES` (braking
    entries are 0)."""
    sol = Solution.from_model(m)
    zero = np.zeros(sol.N)
    u1 = np.column_stack([sol.controls.get((k, "u1"), zero) for k in MODES])
    u2 = np.column_stack([sol.controls.get((k, "u2"), zero) for k in MODES])
    return ControlPlan(sol.t, sol.alpha, u1, u2)


def plant_cost(sim, schedule: list[Segment], sc: Scenario) -> dict:
    """The cost (20)-(21) of a trajectory of the exact plant under ``schedule``.

    The torque term is exact: each segment holds its torques, and only a propelling wheel
    is charged (``c1 u1^2``, ``c2 u2^2``), as in (20). The slip term ``c3 |v_r|^2`` is
    integrated by the trapezoidal rule over the plant's samples (every ``sample_dt`` and at
    every event, so its regime switches are resolved). The terminal term is (21).

    Returns
    -------
    dict with ``objective`` and its parts ``control``, ``slip``, ``terminal``, plus the
    ``terminal_error`` (2-norm over the fixed entries of the target).
    """
    p, c = sc.robot, sc.cost
    control = 0.0
    for seg in schedule:
        dt = seg.t1 - seg.t0
        u1 = float(np.clip(seg.u1, -p.u_max, p.u_max))
        u2 = float(np.clip(seg.u2, -p.u_max, p.u_max))
        control += dt * (c.c1 * u1**2 * (seg.mode[0] == "p") + c.c2 * u2**2 * (seg.mode[1] == "p"))
    slips = np.array([hilare.slip_velocities(list(z), p) for z in sim.z])
    slip = c.c3 * float(np.trapezoid(np.sum(slips**2, axis=1), sim.t))
    keep = [i for i, s in enumerate(STATE_NAMES) if s not in sc.free]
    err = np.asarray(sim.final_state)[keep] - np.asarray(sc.z_f)[keep]
    terminal = c.c0 * float(err @ err)
    return {
        "objective": control + slip + terminal,
        "control": control,
        "slip": slip,
        "terminal": terminal,
        "terminal_error": float(np.linalg.norm(err)),
    }
