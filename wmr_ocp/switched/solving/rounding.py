"""From mode weights to a switched schedule: sum-up rounding and the duty cycle.

They work on plain arrays of weights (rows: intervals, columns: modes), for any switched
problem:

* :func:`sum_up_rounding` picks one mode per interval so that the accumulated deviation
  from the weights stays within one interval length (Sager's SUR);
* :func:`duty_cycle_pieces` splits one interval into one sub-interval per active mode,
  lasting ``alpha_k h`` (paper III-E);
* :class:`RunningRounding` is sum-up rounding carried over the steps of a closed loop.

:func:`~wmr_ocp.switched.solving.resolve.round_and_resolve` rounds a solved model's weights
and solves again what is left free; combinatorial integral approximation, with switch
limits and dwell times, is :mod:`wmr_ocp.switched.solving.cia`.
"""

from __future__ import annotations

import math

import numpy as np

from wmr_ocp.errors import WmrOcpError


def sum_up_rounding(alpha: np.ndarray, h: float | np.ndarray = 1.0) -> np.ndarray:
    """Sum-up rounding of mode weights to one active mode per interval.

    At each interval the mode whose accumulated deviation ``sum_j (alpha_jk - omega_jk)
    h_j`` is largest is picked. The accumulated deviation stays bounded by the largest
    interval length (times a constant of order 1).

    Returns
    -------
    ndarray of the shape of ``alpha`` with one 1 per row.
    """
    try:
        alpha = np.asarray(alpha, dtype=float)
        h_arr = np.asarray(h, dtype=float)
    except (TypeError, ValueError):
        raise WmrOcpError("alpha and h must be numbers (an (N, K) array and lengths)") from None
    if alpha.ndim != 2 or alpha.shape[1] < 1:
        raise WmrOcpError(f"alpha must be an (N, K) array of mode weights, got shape {alpha.shape}")
    n, _ = alpha.shape
    if not np.all(np.isfinite(alpha)):
        # argmax of a NaN row picks a mode as if it had weight (a silent schedule).
        raise WmrOcpError("alpha has entries that are not finite numbers")
    if h_arr.shape not in ((), (n,)) or not np.all(np.isfinite(h_arr) & (h_arr > 0)):
        raise WmrOcpError(
            f"h must be one interval length > 0 or one per row of alpha ({n}), got {h!r}"
        )
    hs = np.broadcast_to(h_arr, (n,))
    rounder = RunningRounding(alpha.shape[1])
    return np.array([rounder.step(alpha[j], hs[j]) for j in range(n)]).reshape(alpha.shape)


class RunningRounding:
    """Sum-up rounding one interval at a time (a closed loop rounds as it goes).

    Parameters
    ----------
    n_modes
        Number of modes.
    """

    def __init__(self, n_modes: int) -> None:
        self.acc = np.zeros(n_modes)

    def step(self, alpha: np.ndarray, h: float) -> np.ndarray:
        """The 0/1 weights of the next interval, given its relaxed weights."""
        self.acc += np.asarray(alpha, dtype=float) * h
        k = int(np.argmax(self.acc))
        self.acc[k] -= h
        out = np.zeros_like(self.acc)
        out[k] = 1.0
        return out


def duty_cycle_pieces(
    alpha: np.ndarray, t0: float, t1: float, min_weight: float = 1e-6
) -> list[tuple[int, float, float]]:
    """One interval's weights as sub-intervals ``(mode index, start, end)``.

    Each mode with ``alpha_k >= min_weight`` gets a sub-interval of length
    ``alpha_k (t1 - t0)``, in the order of the modes (the kept weights are renormalized
    to sum to 1, and the last sub-interval ends exactly at ``t1``).

    Raises
    ------
    WmrOcpError
        If every weight is below ``min_weight``, a weight is not a finite number, or the
        interval is not ``t0 < t1`` (finite).
    """
    a = np.asarray(alpha, dtype=float)
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        # (A NaN weight would count as 0 and the others fill its time.)
        raise WmrOcpError(
            f"interval [{t0}, {t1}]: the mode weights must be finite numbers, got {alpha!r}"
        )
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise WmrOcpError(f"an interval [t0, t1] needs finite t0 < t1, got [{t0}, {t1}]")
    a = np.clip(a, 0.0, 1.0)
    a = np.where(a >= min_weight, a, 0.0)
    if a.sum() <= 0:
        raise WmrOcpError(f"interval [{t0}, {t1}]: all mode weights are below {min_weight}")
    a = a / a.sum()
    active = [k for k in range(len(a)) if a[k] > 0]
    out, t = [], float(t0)
    for n, k in enumerate(active):
        end = float(t1) if n == len(active) - 1 else t + a[k] * (t1 - t0)
        if end > t:
            out.append((k, t, end))
        t = end
    return out
