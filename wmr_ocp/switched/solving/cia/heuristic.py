"""A CIA heuristic: sum-up rounding with hysteresis under the constraints, then a local
search. Not optimal in general: the incumbent of the branch and bound and the start of
the MILP."""

from __future__ import annotations

import math
import time

import numpy as np

from wmr_ocp.switched.solving.cia.model import (
    CIAConstraints,
    check_weights,
    deviation_of_indices,
    stages,
)
from wmr_ocp.switched.solving.cia.rules import Rules, feasible_indices, make_rules


def _greedy(alpha: np.ndarray, h: np.ndarray, R: Rules, theta: float) -> np.ndarray | None:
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


def _boundary_moves(idx: np.ndarray, st) -> list[np.ndarray]:
    """Schedules with one stage boundary moved anywhere within its two stages (emptying
    one of them merges its neighbours)."""
    out = []
    for n in range(1, len(st)):
        _, a, _ = st[n]  # the boundary at interval a, between stages n - 1 and n
        for b in range(st[n - 1][1], a + st[n][2] + 1):
            if b != a:
                cand = idx.copy()
                if b > a:
                    cand[a:b] = st[n - 1][0]
                else:
                    cand[b:a] = st[n][0]
                out.append(cand)
    return out


def _mode_changes(idx: np.ndarray, st, K: int) -> list[np.ndarray]:
    """Schedules with one stage given another mode."""
    out = []
    for _, a, length in st:
        for k in range(K):
            if k != idx[a]:
                cand = idx.copy()
                cand[a : a + length] = k
                out.append(cand)
    return out


def _local_search(
    idx: np.ndarray, ah: np.ndarray, h: np.ndarray, R: Rules, deadline: float
) -> tuple[np.ndarray, float]:
    """First-improvement descent over moves of one stage boundary and changes of one
    stage's mode, keeping the constraints; stops at a local minimum or the deadline."""
    H = np.concatenate(([0.0], np.cumsum(h)))
    best = deviation_of_indices(idx, ah, h)
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        st = stages(idx)
        for moves in (_boundary_moves, lambda i, s: _mode_changes(i, s, R.K)):
            for cand in moves(idx, st):
                if time.perf_counter() > deadline:
                    break
                if not feasible_indices(cand, R, H):
                    continue
                d = deviation_of_indices(cand, ah, h)
                if d < best - 1e-15:
                    idx, best, improved = cand, d, True
                    break
            if improved:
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
    alpha, h = check_weights(alpha, h)
    R = make_rules(constraints, h, alpha.shape[1])
    return heuristic_indices(alpha, h, R, time.perf_counter() + time_limit)


def heuristic_indices(alpha, h, R: Rules, deadline: float) -> np.ndarray | None:
    ah = alpha * h[:, None]
    T = float(h.sum())
    thetas = [0.0, *np.geomspace(0.02 * float(h.min()), T, 60).tolist()]
    best, best_d = None, math.inf
    for theta in thetas:
        idx = _greedy(alpha, h, R, theta)
        if idx is None:
            continue
        d = deviation_of_indices(idx, ah, h)
        if d < best_d:
            best, best_d = idx, d
    if best is None:
        return None
    return _local_search(best, ah, h, R, deadline)[0]
