"""CIA by a depth-first branch and bound (see :func:`cia_bnb`)."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from wmr_ocp.switched.solving.cia.heuristic import heuristic_indices
from wmr_ocp.switched.solving.cia.model import (
    CIAConstraints,
    CIAResult,
    check_time_limit,
    check_weights,
    deviation_of_indices,
    make_result,
    one_hot,
)
from wmr_ocp.switched.solving.cia.rules import make_rules, schedule_violations


def cia_bnb(
    alpha,
    h,
    constraints: CIAConstraints | None = None,
    time_limit: float = 60.0,
    node_limit: int = 10_000_000,
    tol: float = 1e-9,
    incumbent=None,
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
    incumbent : array_like of int, shape (N,), or None
        Mode indices of a known schedule, such as the last step's in a closed loop
        (:class:`~wmr_ocp.switched.solving.cia.running.RunningCIA`): the tree starts
        with it as the incumbent if it keeps the constraints and beats the heuristic's
        (its bound prunes from the first node on). Ignored otherwise. The heuristic runs
        all the same: when the weights have changed since that schedule was found, its
        schedule can be much the better start.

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
    alpha, h = check_weights(alpha, h)
    time_limit = check_time_limit(time_limit)
    N, K = alpha.shape
    R = make_rules(constraints, h, K)
    deadline = t0 + time_limit
    inc = heuristic_indices(alpha, h, R, t0 + 0.1 * time_limit)
    ah = alpha * h[:, None]
    best = deviation_of_indices(inc, ah, h) if inc is not None else math.inf
    if incumbent is not None:
        given = np.asarray(incumbent, dtype=int)
        ok = given.shape == (N,) and given.min() >= 0 and given.max() < K
        if ok and not schedule_violations(one_hot(given, K), h, constraints):
            d = deviation_of_indices(given, ah, h)
            if d < best:
                inc, best = given, d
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
        return make_result(
            alpha, h, R, None, st, math.nan if st == "infeasible" else bound, nodes, t0, "bnb"
        )
    msg = "" if best_path is not None else "the heuristic's schedule was not improved"
    return make_result(alpha, h, R, idx, status, bound, nodes, t0, "bnb", msg)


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
