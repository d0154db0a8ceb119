"""What every solver backend is: :class:`Backend`, one interface for every solver.

A backend solves a Pyomo model in place (the solution loaded into its variables) and
returns a :class:`~wmr_ocp.switched.backends.result.SolveResult`. Backends that keep a
translation per model structure (the CasADi ones) also keep the last multipliers, so that
a warm start can use them and a caller can take them, put them back or hand them to
another backend of the same NLP (the closed loop's step policies do); they are
``Multipliers``, a pair ``(lam_x, lam_g)`` of arrays. Backends that
write the model out at every solve (.nl files, SCIP, MindtPy) keep nothing:
:class:`Stateless` gives them the same methods, doing nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, TypeAlias, runtime_checkable

import numpy as np
import pyomo.environ as pyo

if TYPE_CHECKING:
    from wmr_ocp.switched.backends.registry import SolverConfig
    from wmr_ocp.switched.backends.result import SolveResult

Multipliers: TypeAlias = tuple[np.ndarray, np.ndarray]
"""``(lam_x, lam_g)``: the bound and constraint multipliers of one NLP structure."""


@runtime_checkable
class Backend(Protocol):
    """The interface of a solver backend (made by
    :meth:`~wmr_ocp.switched.backends.registry.SolverConfig.backend`).

    Attributes
    ----------
    name : str
        Its registry name.
    config : SolverConfig
        The configuration it was made from (a worker process makes its own backend from
        it).
    translations : int
        How many translations (or model write-outs) it made: one per structure for a
        backend that caches them.
    """

    name: str
    config: SolverConfig
    translations: int

    def solve(self, model: pyo.Block) -> SolveResult:
        """Solve ``model`` from its current values and load the result into it."""
        ...

    def prepare(self, model: pyo.Block) -> None:
        """Translate (and compile) for the model's current structure now, before a solve
        (for example to hand it multipliers)."""
        ...

    def multipliers(self, model: pyo.Block) -> Multipliers | None:
        """The last multipliers of the model's current structure, or None."""
        ...

    def set_multipliers(self, model: pyo.Block, lam: Multipliers | None) -> None:
        """Use ``lam`` as the next warm start (ignored if they do not fit the NLP)."""
        ...

    def forget_multipliers(self, model: pyo.Block) -> None:
        """Drop every multiplier of the model: its next solve is a cold start."""
        ...


class Stateless:
    """The multiplier methods of a backend that keeps nothing between solves.

    Parameters
    ----------
    config
        The configuration the backend is made from.
    """

    def __init__(self, config: SolverConfig) -> None:
        self.config = config
        self.name = config.name
        self.options = dict(config.options)
        self.translations = 0

    def prepare(self, model: pyo.Block) -> None:
        """Nothing to prepare: the model is written out at each solve."""

    def multipliers(self, model: pyo.Block) -> Multipliers | None:
        """None: nothing is kept."""
        return None

    def set_multipliers(self, model: pyo.Block, lam: Multipliers | None) -> None:
        """Ignored: the solver takes no multipliers."""

    def forget_multipliers(self, model: pyo.Block) -> None:
        """Nothing to forget."""
