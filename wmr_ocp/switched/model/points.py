"""Points of a model: take, put back, move between builds, draw at random, refine.

Plain functions on the values of a discretized model's variables, used by the start
strategies (:mod:`wmr_ocp.switched.solving.starts`) and the closed loop.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pyomo.environ as pyo

from wmr_ocp.switched.model.discretize import discretization


def stored_data(component) -> Iterable:
    """The data objects of a Pyomo component as it stores them (those
    ``component_data_objects`` yields, in the order they were made): about 2.5 times
    faster than going through its index set, which cost a real-time step's feedback
    about a millisecond on the robot at N = 80."""
    if not component.is_indexed():
        return (component,)
    data = getattr(component, "_data", None)
    return data.values() if isinstance(data, dict) else component.values()


def _var_data(m: pyo.Block) -> list:
    return [v for c in m.component_objects(pyo.Var, descend_into=True) for v in stored_data(c)]


def snapshot(m: pyo.Block) -> list:
    """The values of every variable of ``m`` (to put back with :func:`restore`)."""
    return [v.value for v in _var_data(m)]


def restore(m: pyo.Block, values: list) -> None:
    """Put back values taken by :func:`snapshot` (fixed variables are left alone)."""
    for v, x in zip(_var_data(m), values, strict=True):
        if not v.fixed:
            v.set_value(x, skip_validation=True)


def values_by_name(m: pyo.Block) -> dict[str, float | None]:
    """Variable values keyed by name (to move a point between two builds of a model)."""
    return {v.name: v.value for v in _var_data(m)}


def load_by_name(m: pyo.Block, values: dict[str, float | None]) -> None:
    """Set the variables of ``m`` named in ``values`` (others are left alone)."""
    for v in _var_data(m):
        if v.name in values and not v.fixed:
            v.set_value(values[v.name], skip_validation=True)


def randomize_controls(m: pyo.Block, seed: Sequence[int], weights: bool = True) -> None:
    """Draw the mode weights and the controls of the free intervals at random.

    Weights: uniform on [0, 1] (the mode sums hold only after the solve); controls:
    uniform on the middle third of their bounds (a standard normal if unbounded).
    Variables pinned by equal bounds or fixed keep their values.
    """
    rng = np.random.default_rng(list(seed))
    for v in m.alpha.values() if weights else ():
        a = rng.random()
        if not v.fixed and not (v.lb is not None and v.lb == v.ub):
            v.set_value(float(a))
    for v in m.u.values():
        lb, ub = v.lb, v.ub
        if lb is not None and ub is not None:
            x = rng.uniform(lb + (ub - lb) / 3, ub - (ub - lb) / 3)
        else:
            x = rng.standard_normal()
        if not v.fixed and not (lb is not None and lb == ub):
            v.set_value(float(x))


def randomize_sequence(m: pyo.Block, seed: Sequence[int], max_blocks: int = 5) -> None:
    """Draw a random switched schedule: the horizon cut into 2 to ``max_blocks`` blocks
    of intervals at random, each block one random mode (alpha 0 or 1), and the controls
    at random as in :func:`randomize_controls`. Such a start lies on the switched
    trajectories, where uniform weights lie inside the relaxation: it reaches other mode
    sequences. Pinned or fixed variables keep their values."""
    rng = np.random.default_rng(list(seed))
    elements = discretization(m).elements
    n = len(elements)
    blocks = int(rng.integers(2, max_blocks + 1)) if n > 1 else 1
    cuts = np.sort(rng.choice(np.arange(1, n), min(blocks, n) - 1, replace=False))
    modes = rng.integers(len(m.K), size=len(cuts) + 1)
    for j, (_, _, pts) in enumerate(elements):
        chosen = int(modes[np.searchsorted(cuts, j, side="right")])
        for t in pts:
            for i, k in enumerate(m.K):
                v = m.alpha[k, t]
                if not v.fixed and not (v.lb is not None and v.lb == v.ub):
                    v.set_value(1.0 if i == chosen else 0.0)
    randomize_controls(m, [*seed, 1], weights=False)


def clip_to_bounds(v, x: float) -> float:
    if v.lb is not None:
        x = max(x, v.lb)
    if v.ub is not None:
        x = min(x, v.ub)
    return x


def interpolate_solution(coarse: pyo.Block, fine: pyo.Block) -> None:
    """Put the solution of ``coarse`` on the grid of ``fine`` as a start.

    Both are discretizations of one declaration. States (and their derivatives) are
    interpolated linearly in time between the coarse model's time points; mode weights and
    controls take the value of the coarse interval that holds each fine interval's
    midpoint, on every point of the fine interval. Values are clipped into the bounds.
    """
    tc = np.array(list(coarse.t), dtype=float)
    tf = np.array(list(fine.t), dtype=float)
    for var_c, var_f in ((coarse.z, fine.z), (coarse.dz, fine.dz)):
        for s in fine.S:
            y = np.array([var_c[s, t].value or 0.0 for t in coarse.t], dtype=float)
            for t, val in zip(fine.t, np.interp(tf, tc, y).tolist(), strict=True):
                var_f[s, t].set_value(clip_to_bounds(var_f[s, t], val), skip_validation=True)
    bounds = np.array(discretization(coarse).grid)
    first = discretization(coarse).first_points
    for a, b, pts in discretization(fine).elements:
        j = int(np.clip(np.searchsorted(bounds, 0.5 * (a + b)) - 1, 0, len(first) - 1))
        tc_j = first[j]
        for t in pts:
            for k in fine.K:
                v = fine.alpha[k, t]
                v.set_value(clip_to_bounds(v, coarse.alpha[k, tc_j].value), skip_validation=True)
            for k, c in fine.KU:
                v = fine.u[k, c, t]
                v.set_value(clip_to_bounds(v, coarse.u[k, c, tc_j].value), skip_validation=True)
