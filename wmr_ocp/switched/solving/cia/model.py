"""CIA's plain data: constraints, results, relaxed weights and schedules.

See :mod:`wmr_ocp.switched.solving.cia` for the problem and the conventions (stages, switches,
the dwell time of the first and the last stage).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.results.solution import count_switches

STATUSES = ("optimal", "time_limit", "node_limit", "infeasible", "error")
"""Statuses of a CIA solve. ``time_limit`` and ``node_limit`` may come with a schedule
(the incumbent, with its bound and gap) or without one (nothing feasible was found)."""

WEIGHT_TOL = 1e-6
"""How far relaxed weights may lie outside [0, 1] and their rows from summing to 1
(an NLP solver's tolerances); the deviation uses the weights as given."""


@dataclass(frozen=True, eq=False)
class CIAConstraints:
    """Combinatorial constraints on a schedule of ``N`` intervals and ``K`` modes.

    Attributes
    ----------
    max_switches : int or None
        At most this many switches in all (None: no limit).
    max_switches_per_mode : sequence of (int or None), length K, or None
        At most this many switches *into* each mode (None entries: no limit).
    min_dwell : float or sequence of float (length K) or None
        Minimum up time of each mode (one number: the same for all). Binds every stage
        but the first and the last (see the module's conventions).
    forbidden : sequence of (int, int)
        Transitions ``(from_mode, to_mode)`` that may not happen, also not from
        ``initial_mode`` into the first interval.
    allowed : ndarray of bool, shape (N, K), or None
        Whether mode ``k`` may be active on interval ``i`` (None: every mode everywhere).
    initial_mode : int or None
        The mode active before the horizon; a different first mode is a switch.
    """

    max_switches: int | None = None
    max_switches_per_mode: Sequence[int | None] | None = None
    min_dwell: float | Sequence[float] | None = None
    forbidden: Sequence[tuple[int, int]] = ()
    allowed: np.ndarray | None = None
    initial_mode: int | None = None


@dataclass
class CIAResult:
    """Outcome of a CIA solve.

    Attributes
    ----------
    w : ndarray, shape (N, K), or None
        The schedule, one 1 per row (None when none was found).
    deviation : float
        Its deviation ``max_j max_k |sum_{i<=j} (alpha_ik - w_ik) h_i|``, evaluated from
        ``w`` (NaN without a schedule).
    switches : int
        Its switches (with the one from ``initial_mode``, if any; -1 without a schedule).
    status : str
        One of :data:`STATUSES`.
    bound : float
        A lower bound on the best deviation under the constraints (equal to
        ``deviation`` up to the tolerance when optimal; NaN when infeasible).
    gap : float
        ``(deviation - bound) / deviation`` (0 for a deviation of 0, NaN without one).
    nodes : int
        Branch-and-bound nodes (for the MILP: HiGHS's node count).
    time_s : float
        Wall time of the solve, the heuristic included.
    solver : str
        ``"bnb"`` or ``"highs"``.
    message : str
        Anything else worth saying (why it stopped, the heuristic's value).
    """

    w: np.ndarray | None
    deviation: float
    switches: int
    status: str
    bound: float
    gap: float
    nodes: int
    time_s: float
    solver: str
    message: str = ""

    @property
    def modes(self) -> np.ndarray | None:
        """The schedule as mode indices, shape (N,)."""
        return None if self.w is None else np.argmax(self.w, axis=1)

    @property
    def has_schedule(self) -> bool:
        """Whether a schedule was found (optimal or not)."""
        return self.w is not None


# --------------------------------------------------------------------------------------
# Input and schedules


def _numbers(name: str, x) -> np.ndarray:
    """``x`` as a float array; a string or other non-numbers is said by name (numpy would
    read ``"1"`` as 1.0, or fail with its own message)."""
    if isinstance(x, str | bytes):
        raise WmrOcpError(f"{name} must be numbers, got the string {x!r}")
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise WmrOcpError(f"{name} must be numbers, got {x!r}") from None


def check_time_limit(time_limit) -> float:
    """A checked time limit [s] of a CIA solve (``math.inf``: none)."""
    if isinstance(time_limit, bool) or not (isinstance(time_limit, int | float) and time_limit > 0):
        raise WmrOcpError(f"time_limit must be a number of seconds > 0, got {time_limit!r}")
    return float(time_limit)


def check_weights(alpha, h) -> tuple[np.ndarray, np.ndarray]:
    """Checked ``alpha`` (N, K) and ``h`` (N,)."""
    alpha = _numbers("alpha", alpha)
    if alpha.ndim != 2 or alpha.shape[0] < 1 or alpha.shape[1] < 1:
        raise WmrOcpError(f"alpha must be an (N, K) array of mode weights, got shape {alpha.shape}")
    if not np.all(np.isfinite(alpha)):
        raise WmrOcpError("alpha has entries that are not finite numbers")
    if alpha.min() < -WEIGHT_TOL or alpha.max() > 1 + WEIGHT_TOL:
        raise WmrOcpError(
            f"alpha must lie in [0, 1]; its entries range over [{alpha.min():.6g}, "
            f"{alpha.max():.6g}]"
        )
    rows = np.abs(alpha.sum(axis=1) - 1.0)
    if rows.max() > WEIGHT_TOL:
        i = int(np.argmax(rows))
        raise WmrOcpError(f"each row of alpha must sum to 1; row {i} sums to {alpha[i].sum():.8g}")
    n = alpha.shape[0]
    h_arr = _numbers("h", h)
    if h_arr.ndim == 0:
        h_arr = np.full(n, float(h_arr))
    if h_arr.shape != (n,):
        raise WmrOcpError(
            f"h must hold one interval length per row of alpha ({n}), got {h_arr.shape}"
        )
    if not (np.all(np.isfinite(h_arr)) and np.all(h_arr > 0)):
        raise WmrOcpError("interval lengths h must be finite numbers > 0")
    return alpha, h_arr


def as_indices(w, n_modes: int | None = None) -> np.ndarray:
    """A schedule as mode indices, shape (N,), from indices or a one-hot ``(N, K)`` array.

    Raises
    ------
    WmrOcpError
        For a 2-D schedule whose rows are not one-hot, or indices outside ``[0, K)``.
    """
    w = np.asarray(w)
    if w.ndim == 2:
        if not np.all((w == 0) | (w == 1)) or not np.all(w.sum(axis=1) == 1):
            raise WmrOcpError("a schedule's rows must hold exactly one 1 (one active mode)")
        return np.argmax(w, axis=1)
    if w.ndim != 1:
        raise WmrOcpError(f"a schedule is (N,) mode indices or (N, K) 0/1 rows, got {w.shape}")
    idx = w.astype(int)
    if not np.array_equal(idx, w) or idx.min(initial=0) < 0:
        raise WmrOcpError("mode indices must be integers >= 0")
    if n_modes is not None and idx.max(initial=0) >= n_modes:
        raise WmrOcpError(f"mode index {idx.max()} is out of range for {n_modes} modes")
    return idx


def one_hot(idx, n_modes: int) -> np.ndarray:
    """Mode indices (N,) as an ``(N, K)`` array with one 1 per row."""
    idx = np.asarray(idx, dtype=int)
    w = np.zeros((len(idx), n_modes))
    w[np.arange(len(idx)), idx] = 1.0
    return w


def deviation_of_indices(idx: np.ndarray, ah: np.ndarray, h: np.ndarray) -> float:
    """The deviation of mode indices ``idx`` against ``ah = alpha * h``."""
    d = ah.copy()
    d[np.arange(len(idx)), idx] -= h
    return float(np.max(np.abs(np.cumsum(d, axis=0))))


def evaluate_schedule(w, alpha, h, initial_mode: int | None = None) -> tuple[float, int]:
    """Deviation and switches of any schedule against relaxed weights.

    Parameters
    ----------
    w : ndarray
        The schedule: ``(N, K)`` one-hot rows or ``(N,)`` mode indices.
    alpha : ndarray, shape (N, K)
        Relaxed weights.
    h : float or ndarray, shape (N,)
        Interval lengths.
    initial_mode : int or None
        The mode before the horizon (a different first mode counts as a switch).

    Returns
    -------
    (deviation, switches)
        ``max_j max_k |sum_{i<=j} (alpha_ik - w_ik) h_i|`` and the number of switches,
        which is :func:`~wmr_ocp.switched.results.solution.count_switches` of the schedule (plus
        one for a first mode other than ``initial_mode``).
    """
    alpha, h = check_weights(alpha, h)
    idx = as_indices(w, alpha.shape[1])
    if len(idx) != alpha.shape[0]:
        raise WmrOcpError(f"the schedule has {len(idx)} intervals, alpha {alpha.shape[0]}")
    switches = count_switches(one_hot(idx, alpha.shape[1]))
    if initial_mode is not None and idx[0] != initial_mode:
        switches += 1
    return deviation_of_indices(idx, alpha * h[:, None], h), switches


def stages(w) -> list[tuple[int, int, int]]:
    """A schedule's stages as ``(mode, first interval, number of intervals)``."""
    idx = as_indices(w)
    starts = [0, *(np.flatnonzero(np.diff(idx)) + 1).tolist()]
    ends = [*starts[1:], len(idx)]
    return [(int(idx[a]), a, b - a) for a, b in zip(starts, ends, strict=True)]


def make_result(alpha, h, R, idx, status, bound, nodes, t0, solver, message="") -> CIAResult:
    """A solver's :class:`CIAResult` from mode indices ``idx`` (or None): the deviation
    and the switches evaluated from the schedule, the bound capped by it, the gap."""
    if idx is None:
        return CIAResult(
            None,
            math.nan,
            -1,
            status,
            bound,
            math.nan,
            nodes,
            time.perf_counter() - t0,
            solver,
            message,
        )
    dev, sw = evaluate_schedule(idx, alpha, h, R.initial)
    bound = min(bound, dev)  # (the schedule itself bounds the optimum from above)
    gap = 0.0 if dev <= 0 else max(0.0, (dev - bound) / dev)
    return CIAResult(
        one_hot(idx, R.K),
        dev,
        sw,
        status,
        bound,
        gap,
        nodes,
        time.perf_counter() - t0,
        solver,
        message,
    )
