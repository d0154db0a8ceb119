"""Typed, validated, immutable configuration loaded from the TOML files in ``models/``.

Two kinds of file:

* a **robot file** (``models/hilare.toml``): the physical parameters of the robot and of
  its nominal ground;
* a **scenario file** (``models/case1.toml`` ...): the task (initial state, target,
  horizon, grid, cost weights, penalty schedule), the plant's friction map and what the
  controller knows of it and when. A scenario names its robot file, relative to itself.

Loading checks everything at once: unknown, missing or mistyped keys and non-physical
values raise :class:`~wmr_ocp.errors.ConfigError`, which names the file and the key.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from wmr_ocp.errors import ConfigError
from wmr_ocp.hilare.friction import EVALUATE_AT, FrictionMap, Patch
from wmr_ocp.limits import MAX_HORIZON, MAX_SAMPLES, SAMPLE_DT_DEFAULT, intervals_problem
from wmr_ocp.switched.model.discretize import SCHEMES
from wmr_ocp.tomlreader import REQUIRED, Table, read_toml

STATE_NAMES: tuple[str, ...] = ("x", "y", "theta", "vx", "vy", "omega", "w1", "w2")
"""Names of the state entries, in the paper's order ``z = [x, y, theta, vx, vy, omega, w1, w2]``."""

MODES: tuple[str, ...] = ("pp", "pb", "bp", "bb")
"""The four controlled modes; the first letter is wheel 1's drive (p: propel, b: brake)."""


FORMULATIONS: tuple[str, ...] = ("hard", "penalty")
"""State equations as hard collocation constraints, or as the quadratic penalty (26)."""


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the Hilare robot (paper Sections II and V).

    Attributes
    ----------
    m_b, m_w : float
        Mass of the body and of one wheel [kg].
    L : float
        Half-width of the body: distance of each wheel from the centre of mass [m].
    r : float
        Wheel radius [m].
    g : float
        Gravity [m/s^2].
    K_b : float
        Regenerative braking coefficient of (7) [N m s].
    u_max : float
        Torque limit of every drive, propelling or braking [N m].
    I_w : float
        Wheel inertia about its axle [kg m^2] (assumed, see the robot file).
    I_v : float
        Wheel inertia about the robot's vertical axis [kg m^2] (assumed).
    I_b : float
        Body inertia about the vertical axis [kg m^2] (assumed).
    mu_s, mu_d : float
        Static and dynamic friction coefficients of the nominal ground.
    """

    m_b: float = 1.0
    m_w: float = 0.5
    L: float = 1.0
    r: float = 4.0
    g: float = 9.8
    K_b: float = 10.0
    u_max: float = 30.0
    I_w: float = 4.0
    I_v: float = 2.5
    I_b: float = 2.0 / 3.0
    mu_s: float = 0.7
    mu_d: float = 0.6

    @property
    def M(self) -> float:
        """Total mass ``m_b + 2 m_w``."""
        return self.m_b + 2.0 * self.m_w

    @property
    def J(self) -> float:
        """Total yaw inertia ``I_b + 2 I_v``."""
        return self.I_b + 2.0 * self.I_v

    @property
    def N_load(self) -> float:
        """Normal load per wheel ``(m_b / 2 + m_w) g``."""
        return (0.5 * self.m_b + self.m_w) * self.g


@dataclass(frozen=True)
class CostWeights:
    """Weights of the cost (20)-(21): ``c0`` terminal, ``c1``/``c2`` torque, ``c3`` slip."""

    c0: float = 1e3
    c1: float = 1.0
    c2: float = 1.0
    c3: float = 1e3


@dataclass(frozen=True)
class Detection:
    """A sensor event: the controller learns of a plant patch.

    When the robot's distance to ``center`` first drops below ``radius``, the controller's
    friction map gets the plant patch named ``patch`` with the estimated coefficients
    ``mu_s``, ``mu_d`` (which may be wrong, as in case 3).
    """

    patch: str
    radius: float
    mu_s: float
    mu_d: float
    center: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class ControllerSettings:
    """What the controller model assumes, and what it knows of the ground.

    Attributes
    ----------
    friction_eps : float
        Regularization speed of the smooth Coulomb law
        ``F = -mu N v_r / sqrt(|v_r|^2 + eps^2)`` [m/s]. Below about ``eps`` the model's
        friction force fades linearly to zero.
    brake_eps : float
        Smoothing width [N m] of the brake saturation. The exact clip
        ``clip(-K_b w, -u_max, u_max) = (|x + u_max| - |x - u_max|) / 2`` with
        ``x = -K_b w`` is smoothed by ``|a| ~ sqrt(a^2 + brake_eps^2)``, the same
        regularization as the friction law.
    patch_edge : float
        Width [m] of the smooth step used for a known patch's edge in the controller's
        ``mu(x, y)``.
    friction : FrictionMap
        The ground the controller believes in at the start of a run.
    detections : tuple of Detection
        Patches the controller learns of during a run, and when.
    """

    friction_eps: float = 0.05
    brake_eps: float = 1.0
    patch_edge: float = 0.05
    friction: FrictionMap = field(default_factory=lambda: FrictionMap(0.7, 0.6))
    detections: tuple[Detection, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """One task: the robot, the optimal control problem, the plant and the controller.

    Attributes
    ----------
    name : str
        Short name (the file's stem unless given).
    robot : RobotParams
        The robot.
    z0 : tuple of float
        Initial state, in the order of :data:`STATE_NAMES`.
    z_f : tuple of float
        Target state.
    free : tuple of str
        Names of target entries left out of the terminal cost.
    T : float
        Horizon [s].
    N : int
        Number of control intervals (the MPC step is ``T / N``).
    cost : CostWeights
        Weights of (20)-(21).
    formulation : {"hard", "penalty"}
        How the state equations enter the NLP.
    c4 : tuple of float
        Penalty continuation schedule of (26), strictly increasing.
    scheme : str
        Discretization scheme (one of :data:`SCHEMES`).
    plant_friction : FrictionMap
        The real ground.
    controller : ControllerSettings
        The controller's model and knowledge.
    source : pathlib.Path or None
        The file the scenario was read from.
    """

    name: str
    robot: RobotParams
    z0: tuple[float, ...]
    z_f: tuple[float, ...]
    free: tuple[str, ...] = ()
    T: float = 8.0
    N: int = 80
    cost: CostWeights = field(default_factory=CostWeights)
    formulation: str = "hard"
    c4: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0, 10000.0)
    scheme: str = "midpoint"
    plant_friction: FrictionMap = field(default_factory=lambda: FrictionMap(0.7, 0.6))
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    source: Path | None = None

    @property
    def h(self) -> float:
        """Length of one control interval, ``T / N`` [s]."""
        return self.T / self.N

    def with_(self, **changes) -> Scenario:
        """A copy with some fields changed (the object itself is immutable)."""
        return replace(self, **changes)


# ---------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------
def load_robot(path: str | Path) -> RobotParams:
    """Load and validate a robot file such as ``models/hilare.toml``.

    Raises
    ------
    ConfigError
        On a missing, unknown, mistyped or non-physical value.
    """
    top = Table(read_toml(path), path)
    robot = _robot_from_table(top)
    top.finish()
    return robot


def _robot_from_table(top: Table) -> RobotParams:
    top.string("name", "robot")
    top.string("description", "")
    body = top.table("robot")
    values = {
        "m_b": body.number("m_b", gt=0),
        "m_w": body.number("m_w", gt=0),
        "L": body.number("L", gt=0),
        "r": body.number("r", gt=0),
        "g": body.number("g", gt=0),
        "K_b": body.number("K_b", ge=0),
        "u_max": body.number("u_max", gt=0),
    }
    body.finish()
    inertia = top.table("inertia")
    for k in ("I_w", "I_v", "I_b"):
        values[k] = inertia.number(k, gt=0)
    inertia.finish()
    surface = top.table("surface")
    mu_s, mu_d = _mu_pair(surface)
    surface.finish()
    return RobotParams(**values, mu_s=mu_s, mu_d=mu_d)


def _mu_pair(t: Table, default_s=None, default_d=None) -> tuple[float, float]:
    """Read ``mu_s`` and ``mu_d`` and check ``0 <= mu_d < mu_s``."""
    mu_s = t.number("mu_s", REQUIRED if default_s is None else default_s, gt=0)
    mu_d = t.number("mu_d", REQUIRED if default_d is None else default_d, ge=0)
    if not mu_d < mu_s:
        raise t.error("mu_d", f"must be < mu_s = {mu_s} (dynamic below static), got {mu_d}")
    return mu_s, mu_d


def _patch(t: Table) -> Patch:
    name = t.string("name")
    t.string("shape", "annulus", choices=("annulus",))
    center = t.numbers("center", (0.0, 0.0), length=2)
    r1 = t.number("r1", ge=0)
    r2 = t.number("r2", gt=0)
    if not r1 < r2:
        raise t.error("r1", f"must be < r2 = {r2} (inner radius below outer), got {r1}")
    mu_s, mu_d = _mu_pair(t)
    t.finish()
    return Patch(name=name, r1=r1, r2=r2, mu_s=mu_s, mu_d=mu_d, center=center)


def _friction_map(t: Table, robot: RobotParams) -> FrictionMap:
    mu_s, mu_d = _mu_pair(t, robot.mu_s, robot.mu_d)
    where = t.string("evaluate_at", "com", choices=EVALUATE_AT)
    patches = tuple(_patch(p) for p in t.tables("patches"))
    names = [p.name for p in patches]
    for n in names:
        if names.count(n) > 1:
            raise t.error("patches", f"patch name {n!r} is used twice; names must be unique")
    t.finish()
    return FrictionMap(mu_s=mu_s, mu_d=mu_d, patches=patches, evaluate_at=where)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file such as ``models/case1.toml``.

    The robot file it names is read relative to the scenario file.

    Raises
    ------
    ConfigError
        On a missing, unknown, mistyped or non-physical value, in either file.
    """
    path = Path(path)
    top = Table(read_toml(path), path)
    # The name makes the default output folders (out/<name>-run): no path separators.
    name = top.file_name("name", path.stem)
    top.string("description", "")
    robot_file = top.string("robot")
    robot_path = (path.parent / robot_file).resolve()
    if not robot_path.is_file():
        raise top.error("robot", f"robot file {robot_file!r} not found (looked at {robot_path})")
    robot = load_robot(robot_path)

    initial = top.table("initial")
    z0 = initial.numbers("z0", length=len(STATE_NAMES))
    initial.finish()

    target = top.table("target")
    z_f = target.numbers("z_f", length=len(STATE_NAMES))
    free = target.strings("free", (), choices=STATE_NAMES)
    target.finish()

    horizon = top.table("horizon")
    T = horizon.number("T", gt=0)
    if T > MAX_HORIZON:
        raise horizon.error(
            "T",
            f"must be at most {MAX_HORIZON:g} s, got {T:g}: runs log the plant every "
            f"{SAMPLE_DT_DEFAULT} s, and {MAX_SAMPLES} samples is the limit of one run",
        )
    N = horizon.integer("N", ge=1)
    if problem := intervals_problem(N):
        raise horizon.error("N", problem)
    horizon.finish()

    c = top.table("cost", required=False)
    cost = CostWeights(
        **{k: c.number(k, getattr(CostWeights, k), ge=0) for k in ("c0", "c1", "c2", "c3")}
    )
    c.finish()

    f = top.table("formulation", required=False)
    formulation = f.string("state_equations", "hard", choices=FORMULATIONS)
    c4 = f.numbers("c4", (1.0, 10.0, 100.0, 1000.0, 10000.0), gt=0)
    if not c4:
        raise f.error("c4", "must list at least one penalty weight")
    if any(b <= a for a, b in itertools.pairwise(c4)):
        raise f.error("c4", f"must be strictly increasing (continuation), got {list(c4)}")
    scheme = f.string("scheme", "midpoint", choices=SCHEMES)
    f.finish()

    plant = top.table("plant", required=False)
    plant_friction = _friction_map(plant.table("friction", required=False), robot)
    plant.finish()

    ctl = top.table("controller", required=False)
    friction_eps = ctl.number("friction_eps", 0.05, gt=0)
    brake_eps = ctl.number("brake_eps", 1.0, gt=0)
    patch_edge = ctl.number("patch_edge", 0.05, gt=0)
    known = FrictionMap(
        mu_s=robot.mu_s,
        mu_d=robot.mu_d,
        patches=tuple(_patch(p) for p in ctl.tables("patches")),
        evaluate_at=plant_friction.evaluate_at,
    )
    detections = []
    plant_names = {p.name for p in plant_friction.patches}
    for d in ctl.tables("detections"):
        patch = d.string("patch")
        if patch not in plant_names:
            raise d.error(
                "patch",
                "names no plant patch; plant patches: "
                + (", ".join(sorted(plant_names)) or "(none)"),
            )
        radius = d.number("radius", gt=0)
        center = d.numbers("center", (0.0, 0.0), length=2)
        mu_s, mu_d = _mu_pair(d)
        d.finish()
        detections.append(Detection(patch, radius, mu_s, mu_d, center))
    ctl.finish()
    top.finish()

    controller = ControllerSettings(
        friction_eps=friction_eps,
        brake_eps=brake_eps,
        patch_edge=patch_edge,
        friction=known,
        detections=tuple(detections),
    )
    return Scenario(
        name=name,
        robot=robot,
        z0=z0,
        z_f=z_f,
        free=free,
        T=T,
        N=N,
        cost=cost,
        formulation=formulation,
        c4=c4,
        scheme=scheme,
        plant_friction=plant_friction,
        controller=controller,
        source=path,
    )


def check_state(z, where: str = "state") -> tuple[float, ...]:
    """Validate a state vector given in code (8 finite numbers)."""
    z = tuple(float(v) for v in z)
    if len(z) != len(STATE_NAMES) or not all(math.isfinite(v) for v in z):
        raise ConfigError("<memory>", where, f"must be 8 finite numbers {STATE_NAMES}, got {z}")
    return z
