"""Input schedules for the plant: piecewise-constant modes and torques.

The plant consumes a list of :class:`Segment` (a mode and the propelling torques, held
over ``[t0, t1)``). A controller's plan is a :class:`ControlPlan` on a grid, with mode
weights ``alpha`` per interval; :func:`duty_cycle` realizes fractional weights as the
paper does (Section III-E): each interval is split into sub-intervals, one per active
mode, lasting ``alpha_k h``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.hilare.config import MODES
from wmr_ocp.switched.solving.rounding import duty_cycle_pieces


@dataclass(frozen=True)
class Segment:
    """One piece of a schedule: ``mode`` with torques ``u1``, ``u2`` over ``[t0, t1)``.

    A braking wheel ignores its torque entry: its torque is the regenerative brake (7).
    """

    t0: float
    t1: float
    mode: str
    u1: float = 0.0
    u2: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise WmrOcpError(f"unknown mode {self.mode!r}; allowed: {', '.join(MODES)}")
        if not self.t1 > self.t0:
            raise WmrOcpError(f"segment must have t1 > t0, got [{self.t0}, {self.t1})")

    @property
    def propels(self) -> tuple[bool, bool]:
        """Whether each wheel propels (True) or brakes (False) in this segment."""
        return self.mode[0] == "p", self.mode[1] == "p"


@dataclass(frozen=True)
class ControlPlan:
    """Piecewise-constant controls on a grid, as an embedded controller computes them.

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        Grid, increasing.
    alpha : ndarray, shape (N, 4)
        Mode weights per interval, in the order of :data:`~wmr_ocp.hilare.config.MODES`; each row
        lies in [0, 1] and sums to 1.
    u1, u2 : ndarray, shape (N, 4)
        Torque of wheel 1 / wheel 2 in each mode (entries of braking wheels are ignored).
    """

    t: np.ndarray
    alpha: np.ndarray
    u1: np.ndarray
    u2: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.t) - 1
        for name in ("alpha", "u1", "u2"):
            a = getattr(self, name)
            if np.shape(a) != (n, len(MODES)):
                raise WmrOcpError(f"ControlPlan.{name} must have shape ({n}, 4), got {np.shape(a)}")
        if n < 1 or np.any(np.diff(self.t) <= 0):
            raise WmrOcpError("ControlPlan.t must be an increasing grid of at least 2 points")

    @property
    def N(self) -> int:
        """Number of intervals."""
        return len(self.t) - 1


def constant(mode: str, u1: float, u2: float, duration: float, t0: float = 0.0) -> list[Segment]:
    """A schedule of one mode and fixed torques."""
    return [Segment(t0, t0 + duration, mode, u1, u2)]


def duty_cycle(
    plan: ControlPlan, intervals: range | None = None, min_weight: float = 1e-6
) -> list[Segment]:
    """Realize a plan's mode weights as sub-intervals (paper III-E).

    Interval ``j`` of length ``h`` becomes one segment per mode with ``alpha_k >= min_weight``,
    lasting ``alpha_k h`` (the kept weights are renormalized to sum to 1), in the order
    pp, pb, bp, bb (:func:`~wmr_ocp.switched.solving.rounding.duty_cycle_pieces`).

    Parameters
    ----------
    plan
        The plan.
    intervals
        Which intervals to realize (all by default).
    min_weight
        Weights below this are dropped: they would give sub-intervals too short to matter.
    """
    out: list[Segment] = []
    for j in intervals if intervals is not None else range(plan.N):
        pieces = duty_cycle_pieces(plan.alpha[j], plan.t[j], plan.t[j + 1], min_weight)
        for k, a, b in pieces:
            out.append(Segment(a, b, MODES[k], float(plan.u1[j, k]), float(plan.u2[j, k])))
    return out
