"""Combinatorial integral approximation (CIA): the best binary schedule for relaxed weights.

Sum-up rounding (:func:`~wmr_ocp.switched.rounding.sum_up_rounding`) turns the relaxed mode
weights ``alpha`` of an embedded solution into one active mode per interval, greedily. CIA
(Sager, Jung, Kirches 2011; Jung's thesis 2013; Bürger et al.'s pycombina 2020) asks for
the schedule ``w`` that is closest to ``alpha`` in the integrated sense,

    minimize  max_j max_k | sum_{i <= j} (alpha_ik - w_ik) h_i |        (the deviation)

over all schedules with one active mode per interval, under combinatorial constraints that
SUR cannot respect (:class:`CIAConstraints`): at most so many switches in all, at most so
many switches into each mode, a minimum dwell (up) time per mode, forbidden transitions,
modes not allowed on some intervals, and the mode active before the horizon. Since the
states of the switched system differ from those of the relaxed one by at most a constant
times the deviation (the approximation theorem behind SUR and CIA), the smallest deviation
under the constraints gives the closest switched trajectory that the constraints allow.

Two exact solvers, with the same constraints and the same result (:class:`CIAResult`):

* :func:`cia_bnb`, a depth-first branch and bound in the manner of pycombina's CombinaBnB:
  a partial schedule's lower bound is its current maximum deviation, children are visited
  best bound first, a node is pruned when its bound reaches the incumbent, and the
  incumbent comes first from a heuristic that respects the constraints
  (:func:`heuristic_schedule`). Two rules of its own make it work on long grids: a partial
  schedule that cannot switch any more is completed at once (the rest of its deviation
  is read from suffix extremes of the accumulated weights), and a partial schedule is
  dropped when another one reached the same accumulated deviation, on the same interval,
  in the same mode and dwell state, with no more switches and no larger bound
  (dominance; this is what keeps the tree polynomial on a uniform grid);
* :func:`cia_milp`, the mixed-integer linear program, solved by HiGHS.

Both stop at a time limit (and a node limit) and report the best bound and the gap.
:func:`evaluate_schedule` and :func:`schedule_violations` judge any schedule.

Conventions
-----------
* A schedule is an ``(N, K)`` array with one 1 per row (as sum-up rounding returns), or
  ``(N,)`` mode indices; a *stage* is a maximal run of intervals in one mode, and a
  *switch* is a change of mode between consecutive intervals (the count of
  :func:`~wmr_ocp.switched.solution.count_switches`), plus one at the first interval if the
  mode before the horizon (``initial_mode``) is given and differs.
* The minimum dwell time of a mode binds every stage of it but the first and the last:
  the first may have begun before the horizon (unless ``initial_mode`` is given and
  differs from it: then it begins at ``t_0`` and is bound too), and the horizon cuts the
  last. A bound stage lasts at least the dwell time, in whole intervals (pycombina's MILP
  counts the intervals whose start lies within the dwell time, which can be one interval
  short of it).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.solution import count_switches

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


def _weights(alpha, h) -> tuple[np.ndarray, np.ndarray]:
    """Checked ``alpha`` (N, K) and ``h`` (N,)."""
    alpha = np.asarray(alpha, dtype=float)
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
    h_arr = np.asarray(h, dtype=float)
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


def _deviation_idx(idx: np.ndarray, ah: np.ndarray, h: np.ndarray) -> float:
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
        which is :func:`~wmr_ocp.switched.solution.count_switches` of the schedule (plus
        one for a first mode other than ``initial_mode``).
    """
    alpha, h = _weights(alpha, h)
    idx = as_indices(w, alpha.shape[1])
    if len(idx) != alpha.shape[0]:
        raise WmrOcpError(f"the schedule has {len(idx)} intervals, alpha {alpha.shape[0]}")
    switches = count_switches(one_hot(idx, alpha.shape[1]))
    if initial_mode is not None and idx[0] != initial_mode:
        switches += 1
    return _deviation_idx(idx, alpha * h[:, None], h), switches


def stages(w) -> list[tuple[int, int, int]]:
    """A schedule's stages as ``(mode, first interval, number of intervals)``."""
    idx = as_indices(w)
    starts = [0, *(np.flatnonzero(np.diff(idx)) + 1).tolist()]
    ends = [*starts[1:], len(idx)]
    return [(int(idx[a]), a, b - a) for a, b in zip(starts, ends, strict=True)]


# --------------------------------------------------------------------------------------
# Constraints in normalized form


@dataclass(frozen=True, eq=False)
class _Rules:
    """:class:`CIAConstraints` as arrays for ``N`` intervals and ``K`` modes."""

    N: int
    K: int
    max_sw: int  # a number above any possible count stands for "no limit"
    per_mode: tuple[int, ...]
    dwell: np.ndarray  # (K,), 0 for none
    forbid: np.ndarray  # (K, K) bool
    allowed: np.ndarray  # (N, K) bool
    initial: int | None
    need: np.ndarray  # (N, K): intervals a bound stage of k starting at i must last
    run: np.ndarray  # (N + 1, K): consecutive allowed intervals of k from i on
    limits_switches: bool = field(default=False)
    limits_per_mode: bool = field(default=False)

    def switch_budget_left(self, sw: int, per: tuple[int, ...], mode: int) -> bool:
        """Whether a schedule in ``mode`` with these counts may still switch at all."""
        if sw >= self.max_sw:
            return False
        return any(per[k] < self.per_mode[k] for k in range(self.K) if k != mode)


def _rules(c: CIAConstraints | None, h: np.ndarray, K: int) -> _Rules:
    """Check ``c`` against the problem's size and bring it into array form."""
    c = c or CIAConstraints()
    N = len(h)
    big = N + 2  # more switches than N intervals can have

    def count(name, v):
        if v is None:
            return big
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise WmrOcpError(f"CIAConstraints.{name}: must be an integer >= 0 or None, got {v!r}")
        return int(v)

    max_sw = count("max_switches", c.max_switches)
    if c.max_switches_per_mode is None:
        per = (big,) * K
    else:
        if len(c.max_switches_per_mode) != K:
            raise WmrOcpError(
                f"CIAConstraints.max_switches_per_mode: needs {K} entries (one per mode), "
                f"got {len(c.max_switches_per_mode)}"
            )
        per = tuple(count("max_switches_per_mode", v) for v in c.max_switches_per_mode)
    if c.min_dwell is None:
        dwell = np.zeros(K)
    else:
        dwell = np.asarray(c.min_dwell, dtype=float)
        if dwell.ndim == 0:
            dwell = np.full(K, float(dwell))
        if dwell.shape != (K,) or not np.all(np.isfinite(dwell)) or np.any(dwell < 0):
            raise WmrOcpError(
                f"CIAConstraints.min_dwell: must be a number >= 0 or {K} of them, got "
                f"{c.min_dwell!r}"
            )
    forbid = np.zeros((K, K), dtype=bool)
    for pair in c.forbidden:
        if len(pair) != 2 or not all(isinstance(x, int | np.integer) for x in pair):
            raise WmrOcpError(f"CIAConstraints.forbidden: pairs of mode indices, got {pair!r}")
        a, b = (int(x) for x in pair)
        if not (0 <= a < K and 0 <= b < K) or a == b:
            raise WmrOcpError(
                f"CIAConstraints.forbidden: ({a}, {b}) is not a transition between two of "
                f"the {K} modes"
            )
        forbid[a, b] = True
    if c.allowed is None:
        allowed = np.ones((N, K), dtype=bool)
    else:
        allowed = np.asarray(c.allowed)
        if allowed.shape != (N, K):
            raise WmrOcpError(
                f"CIAConstraints.allowed: must have shape {(N, K)}, got {allowed.shape}"
            )
        allowed = allowed.astype(bool)
    initial = c.initial_mode
    if initial is not None:
        if isinstance(initial, bool) or not isinstance(initial, int | np.integer):
            raise WmrOcpError(f"CIAConstraints.initial_mode: a mode index or None, got {initial!r}")
        if not 0 <= initial < K:
            raise WmrOcpError(f"CIAConstraints.initial_mode: {initial} is not one of {K} modes")
        initial = int(initial)

    # need[i, k]: the smallest L with h_i + ... + h_{i+L-1} >= dwell_k (within a tolerance
    # of rounding), or the rest of the horizon if it is shorter: a stage started there
    # then has to run to the end.
    tol = 1e-9 * float(h.sum())
    H = np.concatenate(([0.0], np.cumsum(h)))
    need = np.ones((N, K), dtype=int)
    for k in range(K):
        if dwell[k] > 0:
            j = np.searchsorted(H, H[:N] + dwell[k] - tol, side="left")
            need[:, k] = np.maximum(1, np.minimum(j, N) - np.arange(N))
    run = np.zeros((N + 1, K), dtype=int)
    for i in range(N - 1, -1, -1):
        run[i] = np.where(allowed[i], run[i + 1] + 1, 0)
    return _Rules(
        N,
        K,
        max_sw,
        per,
        dwell,
        forbid,
        allowed,
        initial,
        need,
        run,
        limits_switches=max_sw < big,
        limits_per_mode=any(p < big for p in per),
    )


def schedule_violations(w, h, constraints: CIAConstraints | None) -> list[str]:
    """What a schedule violates of ``constraints`` (an empty list: nothing).

    Parameters
    ----------
    w : ndarray
        ``(N, K)`` one-hot rows or ``(N,)`` mode indices; with indices, ``K`` is read
        from ``constraints`` where it says (``allowed``, ``max_switches_per_mode``) and
        from the schedule otherwise.
    h : float or ndarray, shape (N,)
        Interval lengths.
    constraints : CIAConstraints or None
        The constraints.
    """
    w = np.asarray(w)
    c = constraints or CIAConstraints()
    if w.ndim == 2:
        K = w.shape[1]
    elif c.allowed is not None:
        K = np.asarray(c.allowed).shape[1]
    elif c.max_switches_per_mode is not None:
        K = len(c.max_switches_per_mode)
    elif c.min_dwell is not None and np.ndim(c.min_dwell) == 1:
        K = len(c.min_dwell)
    else:
        K = int(w.max()) + 1
        K = max([K, *(max(p) + 1 for p in c.forbidden), (c.initial_mode or 0) + 1])
    idx = as_indices(w, K)
    h = np.broadcast_to(np.asarray(h, dtype=float), idx.shape)
    R = _rules(c, np.asarray(h, dtype=float), K)
    out = []
    bad = np.flatnonzero(~R.allowed[np.arange(R.N), idx])
    if bad.size:
        out.append(f"mode not allowed on intervals {bad[:10].tolist()}")
    st = stages(idx)
    prev = [R.initial] if R.initial is not None else []
    seq = prev + [m for m, _, _ in st]
    trans = [(a, b) for a, b in itertools.pairwise(seq) if a != b]
    if len(trans) > R.max_sw:
        out.append(f"{len(trans)} switches, at most {R.max_sw} allowed")
    into = np.bincount([b for _, b in trans], minlength=K)
    for k in range(K):
        if into[k] > R.per_mode[k]:
            out.append(f"{into[k]} switches into mode {k}, at most {R.per_mode[k]} allowed")
    for a, b in trans:
        if R.forbid[a, b]:
            out.append(f"forbidden transition {a} -> {b}")
    tol = 1e-9 * float(h.sum())
    H = np.concatenate(([0.0], np.cumsum(h)))
    for n, (k, a, length) in enumerate(st):
        first_exempt = n == 0 and (R.initial is None or R.initial == k)
        if first_exempt or n == len(st) - 1 or R.dwell[k] <= 0:
            continue
        d = H[a + length] - H[a]
        if d < R.dwell[k] - tol:
            out.append(
                f"stage {n} (mode {k}, intervals {a}..{a + length - 1}) lasts {d:.6g} < "
                f"min dwell {R.dwell[k]:.6g}"
            )
    return out


def _feasible_idx(idx: np.ndarray, R: _Rules, H: np.ndarray) -> bool:
    """Fast feasibility of mode indices under ``R`` (the heuristic's local search)."""
    if not np.all(R.allowed[np.arange(R.N), idx]):
        return False
    cut = np.flatnonzero(np.diff(idx)) + 1
    starts = np.concatenate(([0], cut))
    modes = idx[starts]
    seq = modes if R.initial is None else np.concatenate(([R.initial], modes))
    a, b = seq[:-1], seq[1:]
    moved = a != b
    a, b = a[moved], b[moved]
    if len(b) > R.max_sw:
        return False
    if R.limits_per_mode and np.any(np.bincount(b, minlength=R.K) > np.asarray(R.per_mode)):
        return False
    if np.any(R.forbid[a, b]):
        return False
    if np.any(R.dwell > 0) and len(starts) > 2 - (R.initial is not None):
        ends = np.concatenate((cut, [R.N]))
        length = H[ends] - H[starts]
        bound = np.ones(len(starts), dtype=bool)
        bound[-1] = False
        if R.initial is None or R.initial == modes[0]:
            bound[0] = False
        tol = 1e-9 * H[-1]
        if np.any(bound & (length < R.dwell[modes] - tol)):
            return False
    return True


# --------------------------------------------------------------------------------------
# Heuristic: sum-up rounding with hysteresis under the constraints, then a local search


def _greedy(alpha: np.ndarray, h: np.ndarray, R: _Rules, theta: float) -> np.ndarray | None:
    """Sum-up rounding that switches only when another mode's accumulated deviation leads
    the current one's by more than ``theta`` (0: SUR), within the constraints; None at a
    dead end (a mode that must go on but is not allowed, say)."""
    N, K = alpha.shape
    eta = np.zeros(K)
    out = np.empty(N, dtype=int)
    cur = R.initial
    free_at = 0  # first interval at which the current stage may end
    sw, per = 0, [0] * K
    for i in range(N):
        score = eta + alpha[i] * h[i]
        stay_ok = cur is not None and R.allowed[i, cur]
        options = []
        if i >= free_at and sw < R.max_sw:
            for k in range(K):
                if k == cur or per[k] >= R.per_mode[k]:
                    continue
                if cur is not None and R.forbid[cur, k]:
                    continue
                bound = cur is not None  # a stage after a switch must dwell
                if R.run[i, k] >= (R.need[i, k] if bound else 1):
                    options.append(k)
        if cur is None:
            # the first interval with no mode before it: no switch, an exempt stage
            cands = [k for k in range(K) if R.allowed[i, k]]
            if not cands:
                return None
            cur = max(cands, key=lambda k: score[k])
            out[i] = cur
        else:
            best = max(options, key=lambda k: score[k]) if options else None
            if best is not None and (not stay_ok or score[best] > score[cur] + theta):
                sw += 1
                per[best] += 1
                cur = best
                free_at = i + R.need[i, best]
            elif not stay_ok:
                return None
            out[i] = cur
        eta = score
        eta[cur] -= h[i]
    return out


def _local_search(
    idx: np.ndarray, ah: np.ndarray, h: np.ndarray, R: _Rules, deadline: float
) -> tuple[np.ndarray, float]:
    """First-improvement descent over moves of one stage boundary and changes of one
    stage's mode, keeping the constraints; stops at a local minimum or the deadline."""
    H = np.concatenate(([0.0], np.cumsum(h)))
    best = _deviation_idx(idx, ah, h)
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        st = stages(idx)
        for n in range(1, len(st)):
            _, a, _ = st[n]  # the boundary at interval a, between stages n - 1 and n
            lo = st[n - 1][1] + 1 - (n == 1)  # may empty the previous stage ...
            hi = a + st[n][2] - 1 + (n == len(st) - 1)  # ... or this one (a merge)
            for b in range(max(lo, 0), min(hi, R.N) + 1):
                if b == a:
                    continue
                cand = idx.copy()
                if b > a:
                    cand[a:b] = st[n - 1][0]
                else:
                    cand[b:a] = st[n][0]
                if not _feasible_idx(cand, R, H):
                    continue
                d = _deviation_idx(cand, ah, h)
                if d < best - 1e-15:
                    idx, best, improved = cand, d, True
                    break
            if improved or time.perf_counter() > deadline:
                break
        if improved:
            continue
        for _, a, length in st:
            for k in range(R.K):
                if k == idx[a]:
                    continue
                cand = idx.copy()
                cand[a : a + length] = k
                if not _feasible_idx(cand, R, H):
                    continue
                d = _deviation_idx(cand, ah, h)
                if d < best - 1e-15:
                    idx, best, improved = cand, d, True
                    break
            if improved or time.perf_counter() > deadline:
                break
    return idx, best


def heuristic_schedule(
    alpha, h, constraints: CIAConstraints | None = None, time_limit: float = 2.0
) -> np.ndarray | None:
    """A good feasible schedule (mode indices, shape (N,)), or None if none was found.

    Sum-up rounding with hysteresis: the current mode is kept until another one's
    accumulated deviation leads by more than a threshold ``theta`` (``theta = 0`` is
    SUR), within the constraints (dwell times, switch budgets, forbidden transitions,
    allowed modes). A larger threshold switches less; a range of thresholds is tried,
    the feasible schedule of least deviation kept and improved by a local search that
    moves one stage boundary or changes one stage's mode at a time. Not optimal in
    general: the incumbent of :func:`cia_bnb` and the start of :func:`cia_milp`.
    """
    alpha, h = _weights(alpha, h)
    R = _rules(constraints, h, alpha.shape[1])
    return _heuristic(alpha, h, R, time.perf_counter() + time_limit)


def _heuristic(alpha, h, R: _Rules, deadline: float) -> np.ndarray | None:
    ah = alpha * h[:, None]
    T = float(h.sum())
    thetas = [0.0, *np.geomspace(0.02 * float(h.min()), T, 60).tolist()]
    best, best_d = None, math.inf
    for theta in thetas:
        idx = _greedy(alpha, h, R, theta)
        if idx is None:
            continue
        d = _deviation_idx(idx, ah, h)
        if d < best_d:
            best, best_d = idx, d
    if best is None:
        return None
    return _local_search(best, ah, h, R, deadline)[0]


# --------------------------------------------------------------------------------------
# Branch and bound


def _result(alpha, h, R, idx, status, bound, nodes, t0, solver, message="") -> CIAResult:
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


def cia_bnb(
    alpha,
    h,
    constraints: CIAConstraints | None = None,
    time_limit: float = 60.0,
    node_limit: int = 10_000_000,
    tol: float = 1e-9,
) -> CIAResult:
    """Combinatorial integral approximation by branch and bound.

    Parameters
    ----------
    alpha : ndarray, shape (N, K)
        Relaxed weights, rows summing to 1.
    h : float or ndarray, shape (N,)
        Interval lengths.
    constraints : CIAConstraints or None
        Combinatorial constraints (None: none).
    time_limit : float
        Seconds, the heuristic included (it takes at most a tenth of them).
    node_limit : int
        Most nodes to expand.
    tol : float
        Relative optimality tolerance: a schedule counts as better than the incumbent
        only if it is so by more than ``tol * max(h)``.

    Returns
    -------
    CIAResult
        ``status`` is ``optimal`` (the tree is exhausted: ``deviation`` is the least up
        to the tolerance), ``infeasible`` (exhausted without a schedule), or
        ``time_limit`` / ``node_limit`` with the incumbent (if any), the least bound of
        the open nodes and the gap.

    Notes
    -----
    Depth first, the children of a node in the order of their bounds (the deviation
    after their interval), then of sum-up rounding's preference. A node is pruned when
    its bound reaches the incumbent, when it is dominated (another partial schedule
    reached the same accumulated deviation, to ``1e-10 T``, on the same interval in the
    same mode and dwell state, with no more switches and no larger bound), and it is
    completed at once when it can switch no more.
    """
    t0 = time.perf_counter()
    alpha, h = _weights(alpha, h)
    N, K = alpha.shape
    R = _rules(constraints, h, K)
    deadline = t0 + time_limit
    inc = _heuristic(alpha, h, R, t0 + 0.1 * time_limit)
    ah = alpha * h[:, None]
    best = _deviation_idx(inc, ah, h) if inc is not None else math.inf
    best_path = None  # a linked path (mode, parent) of the best found by the tree
    eps = tol * float(h.max())

    # Suffix extremes of the accumulated weights, for completing a node in one mode:
    # from interval i on in mode c, eta_k(j) = E_k + A_k(j) - A_k(i - 1) for k != c and
    # E_c + B_c(j) - B_c(i - 1) with B = A - H (j >= i).
    A = np.cumsum(ah, axis=0)
    Hc = np.cumsum(h)
    B = A - Hc[:, None]

    def suffix(x, fn):
        return np.flip(fn.accumulate(np.flip(x, axis=0), axis=0), axis=0)

    Amax, Amin = suffix(A, np.maximum), suffix(A, np.minimum)
    Bmax, Bmin = suffix(B, np.maximum), suffix(B, np.minimum)
    A_l, B_l = A.tolist(), B.tolist()
    Amax_l, Amin_l, Bmax_l, Bmin_l = (x.tolist() for x in (Amax, Amin, Bmax, Bmin))
    ah_l, h_l = ah.tolist(), h.tolist()
    allowed_l, run_l, need_l = R.allowed.tolist(), R.run.tolist(), R.need.tolist()
    forbid_l = R.forbid.tolist()
    per_max = R.per_mode
    track_sw = R.limits_switches or R.limits_per_mode
    track_per = R.limits_per_mode
    quantum = 1e-10 * float(h.sum())

    def completion(i, eta, c):
        """Largest |eta| from interval i to the end, all in mode c (i <= N - 1)."""
        worst = 0.0
        for k in range(K):
            if k == c:
                base = eta[k] - (B_l[i - 1][k] if i else 0.0)
                lo, hi = base + Bmin_l[i][k], base + Bmax_l[i][k]
            else:
                base = eta[k] - (A_l[i - 1][k] if i else 0.0)
                lo, hi = base + Amin_l[i][k], base + Amax_l[i][k]
            worst = max(worst, -lo, hi)
        return worst

    # Dominance table: (interval, rounded eta, mode, forced intervals left) -> the
    # (switches, per-mode switches, bound) of the partial schedules that reached it.
    seen: dict = {}
    seen_cap = 3_000_000

    def dominated(key, sw, per, lb) -> bool:
        entries = seen.get(key)
        if entries is None:
            if len(seen) < seen_cap:
                seen[key] = [(sw, per, lb)]
            return False
        for s2, p2, l2 in entries:
            if l2 <= lb and s2 <= sw and all(x <= y for x, y in zip(p2, per, strict=True)):
                return True
        entries[:] = [
            e
            for e in entries
            if not (
                lb <= e[2] and sw <= e[0] and all(x <= y for x, y in zip(per, e[1], strict=True))
            )
        ]
        entries.append((sw, per, lb))
        return False

    # A node: (lb, i, eta, mode, free_at, sw, per, path); i is its last interval.
    stack: list = []
    nodes = 0
    status = "optimal"
    counter = itertools.count()

    def children(i, eta, lb, cur, free_at, sw, per, path):
        """The admissible children of a node at interval ``i`` (the next one)."""
        nonlocal best, best_path
        out = []
        ahi, hi = ah_l[i], h_l[i]
        allowed_i = allowed_l[i]
        for k in range(K):
            if not allowed_i[k]:
                continue
            if k == cur:
                nsw, nper, nfree = sw, per, free_at
            else:
                if cur is None:  # first interval, nothing before: exempt stage
                    nsw, nper, nfree = 0, per, 0
                else:
                    if i < free_at or sw >= R.max_sw or per[k] >= per_max[k]:
                        continue
                    if forbid_l[cur][k] or run_l[i][k] < need_l[i][k]:
                        continue
                    nsw = sw + 1
                    nper = (*per[:k], per[k] + 1, *per[k + 1 :]) if track_per else per
                    nfree = i + need_l[i][k]
            neta = [e + a for e, a in zip(eta, ahi, strict=True)]
            neta[k] -= hi
            nlb = max(lb, max(abs(x) for x in neta))
            if nlb >= best - eps:
                continue
            npath = (k, path)
            if i == N - 1:
                best, best_path = nlb, npath
                continue
            # No switch left: the rest is this mode to the end (if allowed there).
            if track_sw and not R.switch_budget_left(nsw, nper, k):
                if run_l[i + 1][k] >= N - i - 1:
                    val = max(nlb, completion(i + 1, neta, k))
                    if val < best - eps:
                        best, best_path = val, (("rest", k, N - i - 1), npath)
                continue
            key = (
                i,
                tuple(round(x / quantum) for x in neta),
                k,
                max(0, nfree - i - 1),
            )
            if dominated(key, nsw if track_sw else 0, nper if track_per else (), nlb):
                continue
            # sum-up rounding's preference breaks ties: the mode owed most time first
            out.append(
                (nlb, -(eta[k] + ahi[k]), next(counter), i, neta, k, nfree, nsw, nper, npath)
            )
        return out

    per0 = (0,) * K
    root_mode = R.initial
    for ch in sorted(children(0, [0.0] * K, 0.0, root_mode, 0, 0, per0, None), reverse=True):
        stack.append(ch)
    while stack:
        node = stack.pop()
        lb = node[0]
        if lb >= best - eps:
            continue
        nodes += 1
        if nodes >= node_limit:
            stack.append(node)
            status = "node_limit"
            break
        if nodes % 2048 == 0 and time.perf_counter() > deadline:
            stack.append(node)
            status = "time_limit"
            break
        _, _, _, i, eta, k, free_at, sw, per, path = node
        kids = children(i + 1, eta, lb, k, free_at, sw, per, path)
        kids.sort(reverse=True)  # the best child is popped first
        stack.extend(kids)

    if status == "optimal":
        bound = best
    else:
        bound = min([best, *(n[0] for n in stack)])
    idx = inc
    if best_path is not None:
        idx = _unwind(best_path, N)
    if idx is None:
        st = "infeasible" if status == "optimal" else status
        return _result(
            alpha, h, R, None, st, math.nan if st == "infeasible" else bound, nodes, t0, "bnb"
        )
    msg = "" if best_path is not None else "the heuristic's schedule was not improved"
    return _result(alpha, h, R, idx, status, bound, nodes, t0, "bnb", msg)


def _unwind(path, N: int) -> np.ndarray:
    """Mode indices from a linked path (mode, parent), whose head may be a completion
    ``("rest", mode, count)``."""
    modes: list[int] = []
    tail: list[int] = []
    if isinstance(path[0], tuple):
        _, k, n = path[0]
        tail = [k] * n
        path = path[1]
    while path is not None:
        modes.append(path[0])
        path = path[1]
    out = np.array(modes[::-1] + tail, dtype=int)
    assert len(out) == N
    return out


# --------------------------------------------------------------------------------------
# MILP (HiGHS)


def cia_milp(
    alpha,
    h,
    constraints: CIAConstraints | None = None,
    time_limit: float = 60.0,
    node_limit: int | None = None,
    mip_rel_gap: float = 1e-6,
    warm_start: bool = True,
    threads: int | None = None,
) -> CIAResult:
    """Combinatorial integral approximation as a MILP, solved by HiGHS.

    Variables: the binary schedule ``w_ik``, the accumulated time in each mode
    ``s_ik = s_(i-1)k + h_i w_ik``, the deviation ``eta`` (the objective), and where a
    switch count is limited ``sigma_ik >= w_ik - w_(i-1)k`` (a switch into mode ``k`` at
    interval ``i``). Rows: one mode per interval; ``|A_ik - s_ik| <= eta`` with ``A`` the
    accumulated relaxed weights; the switch budgets; ``w_(i-1)a + w_ib <= 1`` for a
    forbidden transition ``a -> b``; and, for a dwell time, ``w_jk >= w_ik - w_(i-1)k``
    for every interval ``j`` the stage started at ``i`` must cover. Modes that are not
    allowed have an upper bound of 0.

    Parameters
    ----------
    alpha, h, constraints
        As for :func:`cia_bnb`.
    time_limit : float
        Seconds (HiGHS's ``time_limit``; the heuristic start takes at most a tenth).
    node_limit : int or None
        HiGHS's ``mip_max_nodes``.
    mip_rel_gap : float
        HiGHS's relative gap at which it stops as optimal.
    warm_start : bool
        Give HiGHS the heuristic's schedule (:func:`heuristic_schedule`) as a start.
    threads : int or None
        HiGHS's ``threads``.

    Returns
    -------
    CIAResult
        With HiGHS's dual bound and its node count; ``deviation`` is evaluated from the
        rounded schedule.

    Notes
    -----
    The LP relaxation of this MILP is weak (``w = alpha`` has deviation 0), so HiGHS's
    bound rises slowly and long grids with switch limits end at the time limit with a
    gap.
    """
    import highspy

    from wmr_ocp.switched.solvers.output import captured_output

    t0 = time.perf_counter()
    alpha, h = _weights(alpha, h)
    N, K = alpha.shape
    R = _rules(constraints, h, K)
    inc = _heuristic(alpha, h, R, t0 + 0.1 * time_limit) if warm_start else None
    A = np.cumsum(alpha * h[:, None], axis=0)
    inf = highspy.kHighsInf

    # Column layout: w (N K), s (N K), eta, then sigma (N K) if switches are counted.
    def W(i, k):
        return i * K + k

    def S(i, k):
        return N * K + i * K + k

    ETA = 2 * N * K
    counted = R.limits_switches or R.limits_per_mode

    def SIG(i, k):
        return 2 * N * K + 1 + i * K + k

    ncol = 2 * N * K + 1 + (N * K if counted else 0)
    lb = np.zeros(ncol)
    ub = np.full(ncol, inf)
    ub[: N * K] = np.where(R.allowed, 1.0, 0.0).ravel()
    lb[N * K : 2 * N * K] = -inf
    if counted:
        ub[2 * N * K + 1 :] = 1.0
    rows_lo: list[float] = []
    rows_hi: list[float] = []
    starts: list[int] = []
    index: list[int] = []
    value: list[float] = []

    def row(lo, hi, entries):
        starts.append(len(index))
        rows_lo.append(lo)
        rows_hi.append(hi)
        for j, v in entries:
            index.append(j)
            value.append(v)

    for i in range(N):
        row(1.0, 1.0, [(W(i, k), 1.0) for k in range(K)])
        for k in range(K):
            prev = [(S(i - 1, k), -1.0)] if i else []
            row(0.0, 0.0, [(S(i, k), 1.0), (W(i, k), -h[i]), *prev])
            row(-inf, A[i, k], [(S(i, k), 1.0), (ETA, -1.0)])  # s - A <= eta
            row(A[i, k], inf, [(S(i, k), 1.0), (ETA, 1.0)])  # A - s <= eta
    if counted:
        for i in range(N):
            for k in range(K):
                if i == 0:
                    if R.initial is None:
                        ub[SIG(0, k)] = 0.0  # nothing before the horizon: no switch
                    else:  # sigma_0k >= w_0k - [k == initial]
                        row(
                            -1.0 if k == R.initial else 0.0,
                            inf,
                            [(SIG(0, k), 1.0), (W(0, k), -1.0)],
                        )
                else:
                    row(0.0, inf, [(SIG(i, k), 1.0), (W(i, k), -1.0), (W(i - 1, k), 1.0)])
        if R.limits_switches:
            row(-inf, R.max_sw, [(SIG(i, k), 1.0) for i in range(N) for k in range(K)])
        for k in range(K):
            if R.per_mode[k] <= N:
                row(-inf, R.per_mode[k], [(SIG(i, k), 1.0) for i in range(N)])
    for a, b in zip(*np.nonzero(R.forbid), strict=True):
        for i in range(1, N):
            row(-inf, 1.0, [(W(i - 1, a), 1.0), (W(i, b), 1.0)])
        if R.initial == a:
            ub[W(0, b)] = 0.0
    for k in range(K):
        if R.dwell[k] <= 0:
            continue
        for i in range(N):
            if i == 0:
                if R.initial is None or R.initial == k:
                    continue  # the first stage is exempt
                start = [(W(0, k), -1.0)]  # w_jk >= w_0k
            else:
                start = [(W(i, k), -1.0), (W(i - 1, k), 1.0)]
            for j in range(i + 1, i + int(R.need[i, k])):
                row(0.0, inf, [(W(j, k), 1.0), *start])

    cost = np.zeros(ncol)
    cost[ETA] = 1.0
    with captured_output():  # HiGHS prints its banner on the first construction
        hs = highspy.Highs()
    hs.setOptionValue("output_flag", False)
    remaining = max(0.01, time_limit - (time.perf_counter() - t0))
    hs.setOptionValue("time_limit", float(remaining))
    hs.setOptionValue("mip_rel_gap", float(mip_rel_gap))
    hs.setOptionValue("mip_abs_gap", 1e-12)
    hs.setOptionValue("random_seed", 0)
    if node_limit is not None:
        hs.setOptionValue("mip_max_nodes", int(node_limit))
    if threads is not None:
        hs.setOptionValue("threads", int(threads))
    hs.addVars(ncol, lb, ub)
    hs.changeColsCost(ncol, np.arange(ncol, dtype=np.int32), cost)
    ints = np.arange(N * K, dtype=np.int32)
    hs.changeColsIntegrality(N * K, ints, np.array([highspy.HighsVarType.kInteger] * (N * K)))
    nrow = len(rows_lo)
    hs.addRows(
        nrow,
        np.array(rows_lo),
        np.array(rows_hi),
        len(index),
        np.array(starts, dtype=np.int32),
        np.array(index, dtype=np.int32),
        np.array(value),
    )
    if inc is not None:
        hs.setSolution(ncol, np.arange(ncol, dtype=np.int32), _milp_point(inc, h, A, R, ncol))
    hs.run()
    ms = hs.getModelStatus()
    info = hs.getInfo()
    S_ = highspy.HighsModelStatus
    status = {
        S_.kOptimal: "optimal",
        S_.kInfeasible: "infeasible",
        S_.kTimeLimit: "time_limit",
        S_.kSolutionLimit: "node_limit",
        S_.kIterationLimit: "node_limit",
    }.get(ms, "error")
    nodes = int(info.mip_node_count)
    idx = None
    if info.primal_solution_status == 2 and status != "infeasible":  # a feasible point
        x = np.asarray(hs.getSolution().col_value)
        idx = np.argmax(x[: N * K].reshape(N, K), axis=1)
    if idx is None and inc is not None and status != "infeasible":
        idx = inc
    bound = float(info.mip_dual_bound) if math.isfinite(info.mip_dual_bound) else 0.0
    message = f"HiGHS: {hs.modelStatusToString(ms)}, gap {info.mip_gap:.3g}"
    if status == "infeasible":
        return _result(alpha, h, R, None, status, math.nan, nodes, t0, "highs", message)
    if status == "error" and idx is None:
        return _result(alpha, h, R, None, status, math.nan, nodes, t0, "highs", message)
    return _result(alpha, h, R, idx, status, max(0.0, bound), nodes, t0, "highs", message)


def _milp_point(idx: np.ndarray, h: np.ndarray, A: np.ndarray, R: _Rules, ncol: int) -> np.ndarray:
    """The MILP's variables at a schedule (HiGHS's start)."""
    N, K = R.N, R.K
    w = one_hot(idx, K)
    s = np.cumsum(w * h[:, None], axis=0)
    x = np.zeros(ncol)
    x[: N * K] = w.ravel()
    x[N * K : 2 * N * K] = s.ravel()
    x[2 * N * K] = float(np.max(np.abs(A - s)))
    if ncol > 2 * N * K + 1:
        prev = np.vstack([one_hot([R.initial], K) if R.initial is not None else w[:1], w[:-1]])
        x[2 * N * K + 1 :] = np.maximum(0.0, w - prev).ravel()
    return x


def cia(
    alpha,
    h,
    constraints: CIAConstraints | None = None,
    method: str = "bnb",
    time_limit: float = 60.0,
    **options,
) -> CIAResult:
    """Combinatorial integral approximation with ``method`` ``"bnb"`` (:func:`cia_bnb`)
    or ``"milp"`` (:func:`cia_milp`); ``options`` go to the solver."""
    if method == "bnb":
        return cia_bnb(alpha, h, constraints, time_limit=time_limit, **options)
    if method == "milp":
        return cia_milp(alpha, h, constraints, time_limit=time_limit, **options)
    raise WmrOcpError(f"unknown CIA method {method!r}; allowed: 'bnb', 'milp'")


__all__ = [
    "STATUSES",
    "CIAConstraints",
    "CIAResult",
    "as_indices",
    "cia",
    "cia_bnb",
    "cia_milp",
    "evaluate_schedule",
    "heuristic_schedule",
    "one_hot",
    "schedule_violations",
    "stages",
]
