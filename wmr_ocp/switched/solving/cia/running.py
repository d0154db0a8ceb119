"""CIA carried over the steps of a closed loop, with a budget of switches for the run.

A closed loop applies one interval at a time, and its plan changes from step to step.
:class:`RunningCIA` rounds the weights of each step as they are applied: at step ``j`` it
solves the combinatorial integral approximation (:func:`~.bnb.cia_bnb`) of the whole
horizon again,

* the intervals before ``j`` fixed to the modes applied, with the relaxed weights they
  were applied from (so the deviation accumulated so far counts);
* interval ``j`` with the weights about to be applied, and the later ones with the
  current plan's;
* at most ``max_switches`` switches over the whole horizon, the applied ones included;

and applies the schedule's mode of interval ``j``. The budget can never be exceeded:
the applied prefix is part of every schedule the solve may return, and staying in the
current mode to the end is always one of them.

Why CIA and not sum-up rounding with a switch counter: SUR switches as soon as another
mode's accumulated deviation leads, so a counter spends the budget on the first
intervals and leaves the rest of the run in one mode. CIA sees the rest of the plan and
puts the switches where the integrated weights are matched best over the whole horizon,
and each step places them again as the plan changes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.solving.cia.bnb import cia_bnb
from wmr_ocp.switched.solving.cia.model import CIAConstraints

STEP_TIME_LIMIT = 1.0
"""Seconds of one step's CIA solve; at the limit its incumbent (feasible, within the
budget) is applied."""


def _weights(alpha) -> np.ndarray:
    """Weights clipped to [0, 1] and scaled to sum to 1 (a real-time step's weights may
    miss their constraints by more than CIA's tolerance)."""
    a = np.clip(np.asarray(alpha, dtype=float), 0.0, 1.0)
    s = a.sum()
    return a / s if s > 0 else np.full(len(a), 1.0 / len(a))


class RunningCIA:
    """CIA one interval at a time under a switch budget (see the module's text).

    Parameters
    ----------
    h : sequence of float
        The lengths of the horizon's intervals (the closed loop's grid).
    n_modes : int
        Number of modes.
    max_switches : int or None
        At most this many switches over the run (None: no limit).
    time_limit : float
        Seconds of each step's CIA solve.

    Attributes
    ----------
    modes : list of int
        The mode applied on each interval so far.
    switches : int
        The switches among them.
    time_s : float
        The time of all the steps' CIA solves.
    statuses : dict of str to int
        How many steps' solves ended in each status (``optimal``, ``time_limit``, ...).
    """

    def __init__(
        self,
        h: Sequence[float],
        n_modes: int,
        max_switches: int | None = None,
        time_limit: float = STEP_TIME_LIMIT,
    ) -> None:
        if max_switches is not None and (
            isinstance(max_switches, bool) or not isinstance(max_switches, int) or max_switches < 0
        ):
            raise WmrOcpError(f"max_switches must be an integer >= 0 or None, got {max_switches!r}")
        self.h = np.asarray(h, dtype=float)
        if self.h.ndim != 1 or not np.all(np.isfinite(self.h) & (self.h > 0)):
            raise WmrOcpError(f"h must be interval lengths > 0, one per interval, got {h!r}")
        if isinstance(n_modes, bool) or not isinstance(n_modes, int | np.integer) or n_modes < 1:
            raise WmrOcpError(f"n_modes must be an integer >= 1, got {n_modes!r}")
        self.n_modes = int(n_modes)
        self.max_switches = max_switches
        self.time_limit = float(time_limit)
        self.modes: list[int] = []
        self._alpha: list[np.ndarray] = []
        self.switches = 0
        self.time_s = 0.0
        self.statuses: dict[str, int] = {}
        self._schedule: list[int] = []  # the last solve's schedule

    def _incumbent(self, n: int) -> list[int] | None:
        """The last schedule as a start for a horizon of ``n`` intervals: cut, or the
        last mode held to the end (a receding window grows it), so it keeps the budget;
        its prefix is the applied modes when the last solve's mode was applied."""
        if not self._schedule or self._schedule[: len(self.modes)] != self.modes:
            return None
        s = self._schedule[:n]
        return s + [s[-1]] * (n - len(s))

    def step(self, alpha, future: Sequence = ()) -> np.ndarray:
        """The 0/1 weights of the next interval.

        Parameters
        ----------
        alpha
            The relaxed weights about to be applied on this interval.
        future
            The current plan's weights of the intervals after it (as many as the plan
            has; cut at the horizon's end).

        Returns
        -------
        ndarray
            One 1 at the mode to apply.
        """
        j = len(self.modes)
        if j >= len(self.h):
            raise WmrOcpError(f"RunningCIA: all {len(self.h)} intervals have been applied")
        rows = [*self._alpha, _weights(alpha), *(_weights(a) for a in future)]
        rows = rows[: len(self.h)]
        w = np.array(rows)
        allowed = np.ones(w.shape, dtype=bool)
        for i, k in enumerate(self.modes):  # the applied prefix is fixed
            allowed[i] = False
            allowed[i, k] = True
        t0 = time.perf_counter()
        res = cia_bnb(
            w,
            self.h[: len(rows)],
            CIAConstraints(max_switches=self.max_switches, allowed=allowed),
            time_limit=self.time_limit,
            incumbent=self._incumbent(len(rows)),
        )
        self.time_s += time.perf_counter() - t0
        self.statuses[res.status] = self.statuses.get(res.status, 0) + 1
        last = self.modes[-1] if self.modes else None
        if res.has_schedule:
            k = int(res.modes[j])
            self._schedule = [int(x) for x in res.modes]
        else:  # no schedule in time: stay (no switch), or the leading weight at the start
            k = last if last is not None else int(np.argmax(w[j]))
        if last is not None and k != last:
            if self.max_switches is not None and self.switches >= self.max_switches:
                k = last  # (never reached: every schedule keeps the budget)
            else:
                self.switches += 1
        self.modes.append(k)
        self._alpha.append(w[j])
        out = np.zeros(self.n_modes)
        out[k] = 1.0
        return out
