"""The steps of the closed loop solved by a second backend (the real-time iteration, an
iteration budget, or converged steps with other options than the first step's), and
their rescue by the first backend when they fail."""

from __future__ import annotations

import dataclasses
import math

from wmr_ocp.switched.points import restore, snapshot
from wmr_ocp.switched.solvers.registry import REGISTRY


def one_off(be, extra: dict):
    """A new backend like ``be`` with the ``extra`` options its solver accepts (tests
    force failures of one step so)."""
    cfg = be.config
    known = {k: v for k, v in extra.items() if k in REGISTRY[cfg.name].options}
    return dataclasses.replace(cfg, options=cfg.options | known).backend()


def good(res) -> bool:
    """A result that may be applied: a success with a finite objective."""
    return res.success and math.isfinite(res.objective)


def real_time_step(m, rti, converged, handed_over: list):
    """One solve of ``rti`` (see :func:`~wmr_ocp.switched.horizon.run_closed_loop`). A
    backend not in ``handed_over`` (the first such step after one of ``converged``, or a
    one-off backend) first gets the multipliers of the last one in it, or of
    ``converged``.

    A failed step (a failed QP, a budget that did not bring the rows back) is rescued:
    the model and the multipliers are put back, and ``converged`` solves the step from
    the last iterate and its multipliers. Left to itself, the next QP would start from
    the same stale point with the newer state, and fail again (case 3 after its patch is
    detected: 36 failed steps in a row).

    Returns
    -------
    (result, how)
        ``how`` is ``"real_time"`` or ``"rescued"``.
    """
    if not any(b is rti for b in handed_over):
        rti.prepare(m)
        rti.set_multipliers(m, (handed_over[-1] if handed_over else converged).multipliers(m))
        handed_over[:] = [rti]
    keep, lam = snapshot(m), rti.multipliers(m)
    res = rti.solve(m)
    if good(res):
        return res, "real_time"
    restore(m, keep)
    converged.prepare(m)
    converged.set_multipliers(m, lam)
    rescue = converged.solve(m)
    handed_over.clear()  # the next QP starts from the converged multipliers
    if not good(rescue):
        restore(m, keep)
        rti.set_multipliers(m, lam)
        handed_over.append(rti)
    rescue.message = f"real-time QP failed ({res.message}); rescued: {rescue.message}".strip()
    return rescue, "rescued"
