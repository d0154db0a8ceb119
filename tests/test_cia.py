"""Combinatorial integral approximation: branch and bound against HiGHS's MILP against
enumeration, constraints kept, infeasible sets found, and the deviation of any schedule."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.results.solution import count_switches
from wmr_ocp.switched.solving.cia import (
    CIAConstraints,
    as_indices,
    cia,
    cia_bnb,
    cia_milp,
    evaluate_schedule,
    heuristic_schedule,
    one_hot,
    schedule_violations,
    stages,
)
from wmr_ocp.switched.solving.rounding import sum_up_rounding


def relaxed(rng, N: int, K: int, smooth: bool = False) -> np.ndarray:
    """Random relaxed weights (rows sum to 1); ``smooth`` drifts like an NLP's alpha."""
    if smooth:
        x = np.cumsum(rng.normal(size=(N, K)), axis=0) * 0.6
        a = np.exp(x)
    else:
        a = rng.random((N, K)) ** 2
    return a / a.sum(axis=1, keepdims=True)


def random_constraints(rng, N: int, K: int) -> CIAConstraints:
    pairs = [p for p in itertools.permutations(range(K), 2) if rng.random() < 0.25]
    return CIAConstraints(
        max_switches=int(rng.integers(0, 5)) if rng.random() < 0.6 else None,
        max_switches_per_mode=(
            [int(rng.integers(0, 3)) if rng.random() < 0.5 else None for _ in range(K)]
            if rng.random() < 0.4
            else None
        ),
        min_dwell=(
            (rng.uniform(0, 3, K) if rng.random() < 0.5 else float(rng.uniform(0, 3)))
            if rng.random() < 0.6
            else None
        ),
        forbidden=pairs,
        initial_mode=int(rng.integers(0, K)) if rng.random() < 0.4 else None,
        allowed=(rng.random((N, K)) < 0.8) if rng.random() < 0.3 else None,
    )


def enumerate_best(alpha, h, c: CIAConstraints) -> float:
    """The least deviation over every feasible schedule (inf if there is none)."""
    N, K = alpha.shape
    best = np.inf
    for idx in itertools.product(range(K), repeat=N):
        w = one_hot(idx, K)
        if not schedule_violations(w, h, c):
            best = min(best, evaluate_schedule(w, alpha, h, c.initial_mode)[0])
    return best


# ------------------------------------------------------------------------------------
# The deviation and switches of a schedule


def test_evaluate_schedule_by_hand():
    alpha = np.array([[0.5, 0.5], [0.2, 0.8], [0.9, 0.1]])
    h = np.array([1.0, 2.0, 1.0])
    w = np.array([0, 1, 0])
    # mode 0: 0.5 - 1 = -0.5; -0.5 + 0.4 = -0.1; -0.1 + 0.9 - 1 = -0.2
    dev, sw = evaluate_schedule(w, alpha, h)
    assert dev == pytest.approx(0.5)
    assert sw == 2 == count_switches(one_hot(w, 2))
    assert evaluate_schedule(one_hot(w, 2), alpha, h) == (dev, sw)
    assert evaluate_schedule(w, alpha, h, initial_mode=1)[1] == 3
    assert evaluate_schedule(w, alpha, h, initial_mode=0)[1] == 2


def test_switch_count_agrees_with_count_switches():
    rng = np.random.default_rng(11)
    for _ in range(20):
        idx = rng.integers(0, 3, size=15)
        alpha = relaxed(rng, 15, 3)
        assert evaluate_schedule(idx, alpha, 0.1)[1] == count_switches(one_hot(idx, 3))


def test_stages_and_indices():
    idx = np.array([1, 1, 0, 2, 2, 2])
    assert stages(idx) == [(1, 0, 2), (0, 2, 1), (2, 3, 3)]
    assert np.array_equal(as_indices(one_hot(idx, 3)), idx)
    with pytest.raises(WmrOcpError, match="exactly one 1"):
        as_indices(np.array([[1, 1], [0, 1]]))


def test_bad_input_is_an_error():
    with pytest.raises(WmrOcpError, match="sum to 1"):
        cia_bnb(np.array([[0.5, 0.6]]), 1.0)
    with pytest.raises(WmrOcpError, match=r"\(N, K\)"):
        cia_bnb(np.array([0.5, 0.5]), 1.0)
    with pytest.raises(WmrOcpError, match="interval lengths"):
        cia_bnb(np.array([[0.5, 0.5]]), -1.0)
    alpha = np.full((4, 2), 0.5)
    with pytest.raises(WmrOcpError, match="max_switches_per_mode"):
        cia_bnb(alpha, 1.0, CIAConstraints(max_switches_per_mode=[1]))
    with pytest.raises(WmrOcpError, match="forbidden"):
        cia_milp(alpha, 1.0, CIAConstraints(forbidden=[(0, 0)]))
    with pytest.raises(WmrOcpError, match="allowed"):
        cia_bnb(alpha, 1.0, CIAConstraints(allowed=np.ones((3, 2), dtype=bool)))
    with pytest.raises(WmrOcpError, match="min_dwell"):
        cia_bnb(alpha, 1.0, CIAConstraints(min_dwell=-1.0))
    with pytest.raises(WmrOcpError, match="unknown CIA method"):
        cia(alpha, 1.0, method="sur")


# ------------------------------------------------------------------------------------
# Exactness: branch and bound = MILP = enumeration


def test_bnb_and_milp_match_enumeration_on_tiny_instances():
    rng = np.random.default_rng(1)
    for _ in range(40):
        N, K = int(rng.integers(2, 8)), int(rng.integers(2, 4))
        alpha = relaxed(rng, N, K)
        h = rng.uniform(0.5, 1.5, N) if rng.random() < 0.5 else np.ones(N)
        c = random_constraints(rng, N, K)
        best = enumerate_best(alpha, h, c)
        bnb, milp = cia_bnb(alpha, h, c), cia_milp(alpha, h, c)
        if np.isinf(best):
            assert bnb.status == milp.status == "infeasible"
            continue
        assert bnb.status == milp.status == "optimal"
        assert bnb.deviation == pytest.approx(best, abs=1e-9)
        assert milp.deviation == pytest.approx(best, abs=1e-7)


@pytest.mark.parametrize("K", [2, 3])
@pytest.mark.parametrize("constrained", [False, True])
def test_bnb_and_milp_agree_up_to_20_intervals(K, constrained):
    rng = np.random.default_rng(100 * K + constrained)
    for trial in range(4):
        N = int(rng.integers(10, 21))
        alpha = relaxed(rng, N, K, smooth=True)
        h = np.full(N, 0.1) if trial % 2 else rng.uniform(0.05, 0.15, N)
        c = (
            CIAConstraints(
                max_switches=int(rng.integers(1, 5)),
                min_dwell=0.25,
                forbidden=[(0, 1)],
                max_switches_per_mode=[None] * (K - 1) + [1],
            )
            if constrained
            else None
        )
        bnb = cia_bnb(alpha, h, c, time_limit=30)
        milp = cia_milp(alpha, h, c, time_limit=30)
        assert bnb.status == "optimal" and milp.status == "optimal", (bnb, milp)
        assert bnb.deviation == pytest.approx(milp.deviation, rel=1e-6, abs=1e-9)
        assert bnb.gap == pytest.approx(0.0, abs=1e-9)
        assert bnb.bound == pytest.approx(bnb.deviation)
        assert milp.bound <= milp.deviation + 1e-9
        for r in (bnb, milp):
            assert not schedule_violations(r.w, h, c)
            assert r.switches == evaluate_schedule(r.w, alpha, h)[1]


# ------------------------------------------------------------------------------------
# Constraints are kept


def test_switch_limit_and_dwell_never_violated():
    rng = np.random.default_rng(7)
    for trial in range(25):
        N, K = int(rng.integers(20, 60)), int(rng.integers(2, 4))
        alpha = relaxed(rng, N, K, smooth=True)
        h = rng.uniform(0.05, 0.15, N)
        c = CIAConstraints(
            max_switches=int(rng.integers(0, 6)), min_dwell=float(rng.uniform(0.1, 1.0))
        )
        heur = heuristic_schedule(alpha, h, c)
        assert heur is not None and not schedule_violations(heur, h, c)
        r = cia_bnb(alpha, h, c, time_limit=5)
        assert r.has_schedule
        assert r.switches <= c.max_switches
        assert not schedule_violations(r.w, h, c), (trial, schedule_violations(r.w, h, c))
        assert r.deviation <= evaluate_schedule(heur, alpha, h)[0] + 1e-12
        # the stages that are bound (all but the first and the last) last the dwell time
        for _, a, n in stages(r.w)[1:-1]:
            assert h[a : a + n].sum() >= c.min_dwell - 1e-9
    rng = np.random.default_rng(8)
    for _ in range(5):
        N = 25
        alpha = relaxed(rng, N, 2, smooth=True)
        c = CIAConstraints(max_switches=3, min_dwell=0.3)
        r = cia_milp(alpha, 0.1, c, time_limit=10)
        assert r.has_schedule and not schedule_violations(r.w, 0.1, c)


def test_dwell_convention_first_and_last_stage_may_be_shorter():
    # Weights that want mode 1 on the first and the last interval only.
    alpha = np.array([[0, 1]] + [[1, 0]] * 6 + [[0, 1]], dtype=float)
    c = CIAConstraints(min_dwell=0.35)  # longer than three intervals of 0.1
    r = cia_bnb(alpha, 0.1, c)
    assert list(r.modes) == [1, 0, 0, 0, 0, 0, 0, 1] and r.deviation == pytest.approx(0.0)
    # Given the mode before the horizon, a first stage that differs from it is bound.
    c0 = CIAConstraints(min_dwell=0.35, initial_mode=0)
    for r in (cia_bnb(alpha, 0.1, c0), cia_milp(alpha, 0.1, c0)):
        assert r.status == "optimal"
        assert not schedule_violations(r.w, 0.1, c0)
        first = stages(r.w)[0]
        assert first[0] == 0 or first[2] >= 4
    # ... and so is a middle stage: mode 1 in the middle lasts four intervals or none.
    alpha = np.array([[1, 0]] * 3 + [[0, 1]] + [[1, 0]] * 4, dtype=float)
    for r in (cia_bnb(alpha, 0.1, c), cia_milp(alpha, 0.1, c)):
        inner = [s for s in stages(r.w)[1:-1] if s[0] == 1]
        assert all(n >= 4 for _, _, n in inner)
    assert schedule_violations([0, 0, 0, 1, 0, 0, 0, 0], 0.1, c) == [
        "stage 1 (mode 1, intervals 3..3) lasts 0.1 < min dwell 0.35"
    ]


def test_forbidden_transitions_and_per_mode_limits():
    rng = np.random.default_rng(3)
    alpha = relaxed(rng, 30, 3, smooth=True)
    c = CIAConstraints(forbidden=[(0, 2), (2, 0)], max_switches_per_mode=[1, None, 2])
    for r in (cia_bnb(alpha, 0.1, c), cia_milp(alpha, 0.1, c, time_limit=20)):
        assert r.status == "optimal"
        seq = [k for k, _, _ in stages(r.w)]
        assert not {(0, 2), (2, 0)} & set(itertools.pairwise(seq))
        assert seq[1:].count(0) <= 1 and seq[1:].count(2) <= 2


# ------------------------------------------------------------------------------------
# Against sum-up rounding, and the limits


def test_unlimited_cia_is_no_worse_than_sum_up_rounding():
    rng = np.random.default_rng(5)
    for _ in range(15):
        N, K = int(rng.integers(10, 80)), int(rng.integers(2, 4))
        alpha = relaxed(rng, N, K, smooth=bool(rng.random() < 0.5))
        h = rng.uniform(0.05, 0.15, N)
        sur = evaluate_schedule(sum_up_rounding(alpha, h), alpha, h)[0]
        r = cia_bnb(alpha, h, time_limit=10)
        assert r.status == "optimal"
        assert r.deviation <= sur + 1e-12
    # and a case where it is strictly better: SUR takes mode 1 first (a tie with mode 2,
    # broken by the order), then mode 2, and mode 0 is owed 0.7 after two intervals
    alpha = np.array([[0.1, 0.45, 0.45], [0.6, 0.1, 0.3], [0.5, 0.2, 0.3]])
    sur = sum_up_rounding(alpha, 1.0)
    assert evaluate_schedule(sur, alpha, 1.0)[0] == pytest.approx(0.7)
    for r in (cia_bnb(alpha, 1.0), cia_milp(alpha, 1.0)):
        assert r.deviation == pytest.approx(0.55) and list(r.modes) == [2, 0, 1]


def test_limits_report_the_incumbent_bound_and_gap():
    rng = np.random.default_rng(9)
    alpha = relaxed(rng, 200, 3, smooth=True)
    c = CIAConstraints(max_switches=6)
    r = cia_bnb(alpha, 0.05, c, node_limit=50)
    assert r.status == "node_limit" and r.has_schedule
    assert 0.0 <= r.bound <= r.deviation and 0.0 <= r.gap <= 1.0
    assert r.nodes == 50 and not schedule_violations(r.w, 0.05, c)
    m = cia_milp(alpha, 0.05, c, time_limit=0.5)
    assert m.status in ("time_limit", "optimal") and m.has_schedule
    assert 0.0 <= m.bound <= m.deviation + 1e-9


# ------------------------------------------------------------------------------------
# Infeasible constraint sets

INFEASIBLE = {
    # mode 0 first, mode 1 last, and 0 -> 1 forbidden with no third mode
    "forbidden path": (
        2,
        CIAConstraints(
            forbidden=[(0, 1)], allowed=np.array([[1, 0], [1, 1], [1, 1], [0, 1]], dtype=bool)
        ),
    ),
    # the allowed modes force 0, 1, 0: two switches, one allowed
    "switch budget": (
        2,
        CIAConstraints(
            max_switches=1, allowed=np.array([[1, 0], [0, 1], [1, 0], [1, 1]], dtype=bool)
        ),
    ),
    # mode 1 is allowed on one middle interval only but must dwell for two
    "dwell": (
        2,
        CIAConstraints(
            min_dwell=0.15, allowed=np.array([[1, 0], [0, 1], [1, 0], [1, 0]], dtype=bool)
        ),
    ),
    # before the horizon mode 0, which the first interval does not allow; leaving it
    # is forbidden towards mode 1 and mode 2 may not be entered
    "initial mode": (
        3,
        CIAConstraints(
            initial_mode=0,
            forbidden=[(0, 1)],
            max_switches_per_mode=[None, None, 0],
            allowed=np.array([[0, 1, 1]] + [[1, 1, 1]] * 3, dtype=bool),
        ),
    ),
    # a dwell time longer than the rest of the horizon with a forbidden way back: mode 1
    # (allowed only on interval 1, entered from the initial mode 0) would have to run
    # to the end, which interval 2 forbids
    "dwell to the end": (
        2,
        CIAConstraints(
            initial_mode=0,
            min_dwell=1.0,
            allowed=np.array([[0, 1], [0, 1], [1, 0], [1, 1]], dtype=bool),
        ),
    ),
}


@pytest.mark.parametrize("name", sorted(INFEASIBLE))
def test_infeasible_constraint_sets_are_reported(name):
    K, c = INFEASIBLE[name]
    alpha = np.full((4, K), 1.0 / K)
    assert np.isinf(enumerate_best(alpha, 0.1, c))
    for r in (cia_bnb(alpha, 0.1, c), cia_milp(alpha, 0.1, c)):
        assert r.status == "infeasible", (name, r)
        assert r.w is None and np.isnan(r.deviation) and r.switches == -1
    assert heuristic_schedule(alpha, 0.1, c) is None


def test_zero_switches_is_always_feasible():
    rng = np.random.default_rng(2)
    alpha = relaxed(rng, 12, 3)
    c = CIAConstraints(max_switches=0, min_dwell=5.0, forbidden=[(0, 1), (1, 2), (2, 0)])
    for r in (cia_bnb(alpha, 0.1, c), cia_milp(alpha, 0.1, c)):
        assert r.status == "optimal" and r.switches == 0
        best = min(evaluate_schedule([k] * 12, alpha, 0.1)[0] for k in range(3))
        assert r.deviation == pytest.approx(best)


def exact_two_mode_dp(alpha: np.ndarray, h: float, max_switches: int) -> float:
    """The least deviation for two modes on a uniform grid by dynamic programming: the
    deviation after interval j depends only on how many intervals were in mode 0, so
    the states are (count, last mode, switches used)."""
    N = len(alpha)
    A0 = np.cumsum(alpha[:, 0] * h)
    c = np.arange(N + 2)
    V = np.full((N + 2, 2, max_switches + 1), np.inf)
    V[1, 0, 0], V[0, 1, 0] = abs(A0[0] - h), abs(A0[0])
    for j in range(1, N):
        d = np.abs(A0[j] - h * c)
        W = np.full_like(V, np.inf)
        for s in range(max_switches + 1):
            into0 = V[:-1, 1, s - 1] if s else np.inf
            into1 = V[:, 0, s - 1] if s else np.inf
            W[1:, 0, s] = np.maximum(np.minimum(V[:-1, 0, s], into0), d[1:])
            W[:, 1, s] = np.maximum(np.minimum(V[:, 1, s], into1), d)
        V = W
    return float(V.min())


def test_bnb_is_exact_on_long_grids_against_dynamic_programming():
    """Where the MILP cannot prove optimality in a test's time (N = 150, a switch
    limit), an exact dynamic program for two modes on a uniform grid can."""
    rng = np.random.default_rng(21)
    for _ in range(3):
        alpha = relaxed(rng, 150, 2, smooth=True)
        for limit in (0, 1, 3, 6):
            r = cia_bnb(alpha, 0.08, CIAConstraints(max_switches=limit), time_limit=20)
            assert r.status == "optimal"
            assert r.deviation == pytest.approx(exact_two_mode_dp(alpha, 0.08, limit), abs=1e-12)


def test_a_given_incumbent_is_used_only_if_it_keeps_the_constraints():
    """``cia_bnb(incumbent=...)``: out of time at once, the result is the given schedule
    when it is feasible and better than the heuristic's, never a violating one."""
    rng = np.random.default_rng(12)
    N, K = 40, 3
    alpha = relaxed(rng, N, K, smooth=True)
    c = CIAConstraints(max_switches=3)
    best = cia_bnb(alpha, 0.1, c)
    assert best.status == "optimal"
    warm = cia_bnb(alpha, 0.1, c, time_limit=1e-9, incumbent=best.modes)
    assert warm.deviation == pytest.approx(best.deviation, abs=1e-12)
    # the optimum again, proved from it
    again = cia_bnb(alpha, 0.1, c, incumbent=best.modes)
    assert again.status == "optimal" and again.deviation == pytest.approx(best.deviation)
    unlimited = cia_bnb(alpha, 0.1).modes  # more switches than allowed: ignored
    assert count_switches(one_hot(unlimited, K)) > 3
    for bad in (unlimited, best.modes[:-1], np.full(N, K)):
        r = cia_bnb(alpha, 0.1, c, time_limit=1e-9, incumbent=bad)
        assert r.has_schedule and not schedule_violations(r.w, 0.1, c)
