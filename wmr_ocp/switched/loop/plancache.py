"""A disk cache of first plans: a closed loop of the same model, data and strategy starts
from the stored plan instead of solving it again.

The first plan of a closed loop is a cold solve with a start strategy, most of a short
run's time; it depends only on what is in the key. The key is the content, like the
translation cache's (:mod:`wmr_ocp.switched.backends.cache`, whose folder it shares, in
``plans/``; ``WMR_OCP_CACHE=off`` turns both off):

* the translation's key (declaration, grid, scheme, structure, the user's constraints;
  a model without one is never cached), the package's code and the CasADi, Pyomo,
  NumPy and Python versions with it;
* the value of every mutable Param (initial state, weights, friction, intervals on);
* every variable's bounds, fixed value and starting value (the given point);
* the start strategy and its seed, the formulation and the penalty weights;
* the solver: its name, options, warm start.

A stored plan is the chosen point (by variable name), the outcome (result, penalty
stages, every start's record) and the multipliers, so the steps after it warm-start as
after a solve. Every file is safe to delete.
"""

from __future__ import annotations

import hashlib
import pickle
from dataclasses import dataclass
from pathlib import Path

import pyomo.environ as pyo

from wmr_ocp import interrupts
from wmr_ocp.switched.backends.cache import cache_dir, cache_key, store_quietly
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.registry import SolverConfig
from wmr_ocp.switched.model.points import values_by_name
from wmr_ocp.switched.solving.starts import StartOutcome, StartStrategy


@dataclass
class StoredPlan:
    """What a plan file holds (see the module's text)."""

    values: dict[str, float | None]
    outcome: StartOutcome
    multipliers: tuple | None


def plan_folder() -> Path | None:
    """Where plans are stored, or None when the cache is off."""
    base = cache_dir()
    return None if base is None else base / "plans"


def plan_key(
    m: pyo.Block,
    solver: SolverConfig,
    strategy: StartStrategy,
    formulation: str,
    penalty_weights,
) -> str | None:
    """The content key of the first plan of ``m`` (None: not cacheable)."""
    structure = cache_key(m)
    if structure is None:
        return None
    h = hashlib.sha256()
    options = sorted((str(k), repr(v)) for k, v in solver.options.items())
    for part in (
        structure,
        str(strategy),
        strategy.seed,
        formulation,
        repr(tuple(float(w) for w in penalty_weights)),
        solver.name,
        repr(options),
        solver.warm_start,
        solver.capped_step,
    ):
        h.update(f"{part}\x00".encode())
    for q in m.component_data_objects(pyo.Param):
        if q.parent_component().mutable:
            h.update(f"{q.name}={pyo.value(q)!r}\x00".encode())
    for v in m.component_data_objects(pyo.Var):
        h.update(f"{v.name}:{v.lb!r}:{v.ub!r}:{v.fixed}:{v.value!r}\x00".encode())
    return h.hexdigest()[:32]


def load_plan(key: str | None) -> StoredPlan | None:
    """The plan stored under ``key``, or None (none, the cache off, a damaged file)."""
    folder = plan_folder()
    if key is None or folder is None:
        return None
    path = folder / f"{key}.plan"
    try:
        plan = pickle.loads(path.read_bytes())
    except Exception:  # missing, damaged or foreign: the plan is solved again
        interrupts.check()  # (not a Ctrl-C that came out as another exception)
        return None
    return plan if isinstance(plan, StoredPlan) else None


def save_plan(key: str | None, m: pyo.Block, outcome: StartOutcome, backend: Backend) -> None:
    """Store the plan in ``m`` under ``key`` (quietly skipped when the folder is not
    writable or the key is None: the cache only ever saves time)."""
    folder = plan_folder()
    if key is None or folder is None:
        return
    plan = StoredPlan(values_by_name(m), outcome, backend.multipliers(m))
    store_quietly(folder / f"{key}.plan", plan)
