"""CIA's constraints in array form, and the feasibility of a schedule under them."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.solving.cia.model import CIAConstraints, as_indices, stages


@dataclass(frozen=True, eq=False)
class Rules:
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


def make_rules(c: CIAConstraints | None, h: np.ndarray, K: int) -> Rules:
    """Check ``c`` against the problem's size and bring it into array form."""
    if c is not None and not isinstance(c, CIAConstraints):
        raise WmrOcpError(f"constraints must be a CIAConstraints or None, got {type(c).__name__}")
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
        if (
            not isinstance(pair, tuple | list)
            or len(pair) != 2
            or not all(isinstance(x, int | np.integer) for x in pair)
        ):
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
    return Rules(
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
    if constraints is not None and not isinstance(constraints, CIAConstraints):
        raise WmrOcpError(
            f"constraints must be a CIAConstraints or None, got {type(constraints).__name__}"
        )
    c = constraints or CIAConstraints()
    if w.size == 0:
        raise WmrOcpError(f"a schedule needs at least one interval, got shape {w.shape}")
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
    h_arr = np.asarray(h, dtype=float)
    if h_arr.shape not in ((), idx.shape) or not np.all(np.isfinite(h_arr) & (h_arr > 0)):
        raise WmrOcpError(
            f"h must be one interval length > 0 or one per interval ({idx.size}), got {h!r}"
        )
    h = np.broadcast_to(h_arr, idx.shape)
    R = make_rules(c, np.asarray(h, dtype=float), K)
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


def feasible_indices(idx: np.ndarray, R: Rules, H: np.ndarray) -> bool:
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
