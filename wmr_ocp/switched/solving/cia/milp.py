"""CIA as a mixed-integer linear program, solved by HiGHS (see :func:`cia_milp`)."""

from __future__ import annotations

import math
import time

import numpy as np

from wmr_ocp.switched.solving.cia.heuristic import heuristic_indices
from wmr_ocp.switched.solving.cia.model import (
    CIAConstraints,
    CIAResult,
    check_time_limit,
    check_weights,
    make_result,
    one_hot,
)
from wmr_ocp.switched.solving.cia.rules import Rules, make_rules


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

    from wmr_ocp.switched.backends.output import captured_output

    t0 = time.perf_counter()
    alpha, h = check_weights(alpha, h)
    time_limit = check_time_limit(time_limit)
    N, K = alpha.shape
    R = make_rules(constraints, h, K)
    inc = heuristic_indices(alpha, h, R, t0 + 0.1 * time_limit) if warm_start else None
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
        return make_result(alpha, h, R, None, status, math.nan, nodes, t0, "highs", message)
    if status == "error" and idx is None:
        return make_result(alpha, h, R, None, status, math.nan, nodes, t0, "highs", message)
    return make_result(alpha, h, R, idx, status, max(0.0, bound), nodes, t0, "highs", message)


def _milp_point(idx: np.ndarray, h: np.ndarray, A: np.ndarray, R: Rules, ncol: int) -> np.ndarray:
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
