"""Fatrop (bundled in the casadi wheel) as a wmr_ocp solver, on a stage-ordered NLP.

Fatrop is an interior-point method like IPOPT whose linear algebra is a Riccati recursion
over the stages of an optimal control problem: each iteration costs O(N) small dense
factorizations instead of one sparse one. It needs the NLP in stage order with explicit
gap constraints; :mod:`~wmr_ocp.switched.backends.stages` makes that form of the plain
translation, and this backend solves it and writes the solution back (the copies
dropped). Everything else (caching per structure, checking rows without freedom, loading
the result) is :class:`~wmr_ocp.switched.backends.casadi_backend.CasadiBackend`'s.

Fatrop has no scaling of its own. The objective is scaled as IPOPT's default
gradient-based scaling does: by ``min(1, nlp_scaling_max_gradient / max|grad f(x0)|)``
at the start point of the first solve of a structure (kept for the later solves, so that a
re-solve is the same NLP). It is no cure on the robot's problem from a cold start, where
IPOPT converges on the very same stage-ordered NLP: Fatrop's Riccati recursion asks for a
positive definite reduced Hessian stage by stage, more than IPOPT's inertia test, so its
Hessian regularization grows large and its steps degrade to gradient steps. From a
converged point with a small barrier and bound push it converges, each iteration cheaper
than IPOPT's (benchmarks/README.md has the figures).

Fatrop does not take multipliers as a start (CasADi's interface passes it the primal point
only), so a warm start is a primal warm start with a small initial barrier parameter and
bound push.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pyomo.environ as pyo

from wmr_ocp.switched.backends.casadi_backend import CasadiBackend
from wmr_ocp.switched.backends.casadi_plugins import FATROP_FLAGS
from wmr_ocp.switched.backends.stages import StagedTranslation, pyomo_stages, stage_translation
from wmr_ocp.switched.backends.translate import Translation

DEFAULT_MAX_GRADIENT = 100.0
"""IPOPT's default ``nlp_scaling_max_gradient``."""


class FatropBackend(CasadiBackend):
    """CasADi's ``fatrop`` plugin with ``structure_detection = "manual"``.

    Parameters
    ----------
    config
        The configuration: Fatrop's options (its own names) and
        ``nlp_scaling_max_gradient``; ``warm_start`` starts with a small barrier
        parameter and bound push (a primal warm start).
    disk_cache
        As for :class:`CasadiBackend`.
    """

    def __init__(self, config, disk_cache: bool = True) -> None:
        super().__init__(config, "fatrop", disk_cache)

    def _lift(self, model, tr: Translation) -> StagedTranslation:
        stage, is_state = pyomo_stages(model, tr.variables)
        staged = stage_translation(tr, stage, is_state)
        staged.objective_scale = self._scale(staged)
        return staged

    def _scale(self, tr: StagedTranslation) -> float:
        """IPOPT's gradient-based objective scale at the model's current point."""
        max_grad = float(self.options.get("nlp_scaling_max_gradient", DEFAULT_MAX_GRADIENT))
        if max_grad <= 0 or tr.x.numel() == 0:
            return 1.0
        lbx, ubx = tr.variable_bounds()
        x0 = np.clip(tr.variable_values(), lbx, ubx)
        grad = ca.Function("grad_f", [tr.x, tr.p], [ca.gradient(tr.f, tr.x)])
        big = float(np.max(np.abs(np.array(grad(x0, tr.parameter_values()))), initial=0.0))
        return min(1.0, max_grad / big) if np.isfinite(big) and big > 0 else 1.0

    def _objective_scale(self, tr: Translation) -> float:
        return tr.objective_scale if isinstance(tr, StagedTranslation) else 1.0

    def _nlp(self, tr: StagedTranslation) -> dict:
        return {"x": tr.x, "p": tr.p, "f": tr.objective_scale * tr.f, "g": tr.g}

    def _plugin_options(self, tr: StagedTranslation, warm: bool | None = None) -> dict:
        opts = dict(self.options)
        opts.pop("nlp_scaling_max_gradient", None)
        opts.setdefault("print_level", 0)
        if self.warm_start if warm is None else warm:
            opts.setdefault("mu_init", 1e-4)
            opts.setdefault("bound_push", 1e-6)
            opts.setdefault("bound_frac", 1e-6)
        lay = tr.layout
        return {
            "structure_detection": "manual",
            "N": lay.N,
            "nx": lay.nx,
            "nu": lay.nu,
            "ng": lay.ng,
            "fatrop": opts,
            "print_time": False,
        }

    @staticmethod
    def _status(stats: dict) -> str:
        flag = (stats.get("fatrop") or {}).get("return_flag")
        if stats.get("return_status") == -1:
            return "Exception"
        if isinstance(flag, int) and 0 <= flag < len(FATROP_FLAGS):
            return FATROP_FLAGS[flag]
        return str(stats.get("return_status", "unknown"))

    @staticmethod
    def _load_duals(model, tr: StagedTranslation, lam_g: np.ndarray) -> None:
        dual = getattr(model, "dual", None)
        if isinstance(dual, pyo.Suffix) and dual.import_enabled():
            for i in np.flatnonzero(tr.layout.g_from >= 0):  # the gap rows are not Pyomo's
                dual[tr.constraints[i]] = -float(lam_g[i])
