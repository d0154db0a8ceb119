"""Result objects of the plant simulator, and their CSV/JSON files."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from wmr_ocp.hilare.config import STATE_NAMES
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import write_csv, write_text

if TYPE_CHECKING:
    import pandas as pd

TRAJECTORY_COLUMNS = (
    "t",
    *STATE_NAMES,
    "u1",
    "u2",
    "mode",
    "regime1",
    "regime2",
    "F1x",
    "F1y",
    "F2x",
    "F2y",
    "surface",
)
"""Columns of ``trajectory.csv``; the first 15 are the public interface of ``wmr-ocp simulate``."""

EVENT_COLUMNS = ("t", "wheel", "from", "to", "kind")
"""Columns of ``events.csv``: regime changes (kind ``regime``) and surface changes (``surface``)."""


@dataclass(frozen=True)
class RegimeEvent:
    """Wheel ``wheel`` (1 or 2) changed regime at time ``t``."""

    t: float
    wheel: int
    from_: str
    to: str


@dataclass(frozen=True)
class SurfaceEvent:
    """The evaluation point (``""`` for the centre of mass, else the wheel) changed surface."""

    t: float
    wheel: int | str
    from_: str
    to: str


@dataclass(frozen=True)
class EnergyLedger:
    """Where the energy went, per wheel, in joules.

    Attributes
    ----------
    spent
        Drive energy spent while propelling (positive mechanical power ``u w``).
    absorbed
        Energy the drives took out while propelling with ``u w < 0`` (dissipated in the
        drive, not recovered).
    recovered
        Energy recovered by regenerative braking, ``-u w`` while braking.
    friction
        Work of the contact forces lost to sliding friction, ``-F . v_r``.
    impulse_loss
        Kinetic energy removed when a wheel's last residual slip (below the plant's
        ``slip_tol``) is taken out at the instant it starts rolling again.
    kinetic_initial, kinetic_final
        Kinetic energy at the start and the end.
    """

    spent: tuple[float, float]
    absorbed: tuple[float, float]
    recovered: tuple[float, float]
    friction: tuple[float, float]
    impulse_loss: float
    kinetic_initial: float
    kinetic_final: float

    @property
    def friction_loss(self) -> float:
        """All friction losses: sliding work and stick impulses."""
        return sum(self.friction) + self.impulse_loss

    @property
    def residual(self) -> float:
        """``energy in - (kinetic change + losses)``; zero up to integration error."""
        e_in = sum(self.spent)
        return e_in - (
            self.kinetic_final
            - self.kinetic_initial
            + sum(self.absorbed)
            + sum(self.recovered)
            + self.friction_loss
        )

    @property
    def relative_residual(self) -> float:
        """:attr:`residual` relative to the largest energy flow of the run."""
        scale = max(
            sum(self.spent),
            self.kinetic_initial,
            self.kinetic_final,
            sum(self.recovered),
            self.friction_loss,
            1e-12,
        )
        return abs(self.residual) / scale

    def summary(self) -> dict:
        """Flat dict for summary files."""
        return {
            "energy_spent": sum(self.spent),
            "energy_recovered": sum(self.recovered),
            "energy_absorbed": sum(self.absorbed),
            "friction_loss": self.friction_loss,
            "kinetic_initial": self.kinetic_initial,
            "kinetic_final": self.kinetic_final,
            "energy_balance_residual": self.residual,
            "per_wheel": {
                "spent": list(self.spent),
                "recovered": list(self.recovered),
                "absorbed": list(self.absorbed),
                "friction": list(self.friction),
            },
        }


@dataclass
class SimulationResult:
    """What a plant run produced.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times (every ``sample_dt`` and at every event; an event instant appears
        twice, before and after the switch).
    z : ndarray, shape (n, 8)
        States.
    u : ndarray, shape (n, 2)
        Applied torques (after saturation; the brake law in braking modes).
    mode : ndarray of str, shape (n,)
        Controlled mode per sample.
    regime : ndarray of str, shape (n, 2)
        Regime of each wheel per sample.
    forces : ndarray, shape (n, 4)
        Contact forces ``(F1x, F1y, F2x, F2y)``.
    surface : ndarray of str, shape (n,)
        Surface under the evaluation point(s): ``"ground"`` or a patch name.
    events, surface_events : list
        Regime changes and surface changes, in time order.
    energy : EnergyLedger
        The energy ledger.
    final_state : tuple
        State at the end.
    final_regime : tuple
        Regimes at the end.
    """

    t: np.ndarray
    z: np.ndarray
    u: np.ndarray
    mode: np.ndarray
    regime: np.ndarray
    forces: np.ndarray
    surface: np.ndarray
    events: list[RegimeEvent] = field(default_factory=list)
    surface_events: list[SurfaceEvent] = field(default_factory=list)
    energy: EnergyLedger | None = None
    final_state: tuple = ()
    final_regime: tuple = ()

    @classmethod
    def from_samples(cls, samples, **kw) -> SimulationResult:
        """Build from the plant's sample tuples (see :data:`TRAJECTORY_COLUMNS`)."""
        cols = list(zip(*samples, strict=True)) if samples else [[] for _ in TRAJECTORY_COLUMNS]
        num = lambda a, b: np.array(cols[a:b], dtype=float).T.reshape(-1, b - a)  # noqa: E731
        return cls(
            t=np.array(cols[0], dtype=float),
            z=num(1, 9),
            u=num(9, 11),
            mode=np.array(cols[11], dtype=object),
            regime=np.array(cols[12:14], dtype=object).T.reshape(-1, 2),
            forces=num(14, 18),
            surface=np.array(cols[18], dtype=object),
            **kw,
        )

    # -- tables -----------------------------------------------------------------------
    def to_frame(self) -> pd.DataFrame:
        """The trajectory as a tidy table (columns :data:`TRAJECTORY_COLUMNS`)."""
        import pandas as pd  # here: a solve that never reads the plant skips pandas

        df = pd.DataFrame(self.z, columns=list(STATE_NAMES))
        df.insert(0, "t", self.t)
        df["u1"], df["u2"] = self.u[:, 0], self.u[:, 1]
        df["mode"] = self.mode
        df["regime1"], df["regime2"] = self.regime[:, 0], self.regime[:, 1]
        for k, name in enumerate(("F1x", "F1y", "F2x", "F2y")):
            df[name] = self.forces[:, k]
        df["surface"] = self.surface
        return df

    def events_frame(self) -> pd.DataFrame:
        """Regime and surface events as one table (columns :data:`EVENT_COLUMNS`)."""
        rows = [(e.t, e.wheel, e.from_, e.to, "regime") for e in self.events]
        rows += [(e.t, e.wheel, e.from_, e.to, "surface") for e in self.surface_events]
        rows.sort(key=lambda r: r[0])
        import pandas as pd

        return pd.DataFrame(rows, columns=list(EVENT_COLUMNS))

    def summary(self) -> dict:
        """The run in a few numbers (the content of ``summary.json``)."""
        out = {
            "t_start": float(self.t[0]) if len(self.t) else None,
            "t_end": float(self.t[-1]) if len(self.t) else None,
            "final_state": dict(zip(STATE_NAMES, map(float, self.final_state), strict=True)),
            "final_regime": list(self.final_regime),
            "events": len(self.events),
            "surface_events": len(self.surface_events),
            "regime_events": [asdict(e) | {"from": e.from_} for e in self.events],
        }
        for e in out["regime_events"]:
            e.pop("from_")
        if self.energy is not None:
            out |= self.energy.summary()
        return out

    def save(self, out_dir: str | Path, extra: dict | None = None) -> Path:
        """Write ``trajectory.csv``, ``events.csv`` and ``summary.json`` (last, with the
        ``extra`` keys) to ``out_dir``, each file atomically."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / "trajectory.csv", self.to_frame())
        write_csv(out / "events.csv", self.events_frame())
        write_text(out / "summary.json", dumps_json(self.summary() | (extra or {})) + "\n")
        return out

    def first_event(self, wheel: int, to: str) -> float | None:
        """Time of the first switch of ``wheel`` to regime ``to``, or None."""
        for e in self.events:
            if e.wheel == wheel and e.to == to:
                return e.t
        return None
