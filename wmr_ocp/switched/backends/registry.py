"""The solver registry: names mapped to backends, with validated options.

A solver is chosen by its registry name (NLP: ``ipopt``, ``pounce``, ``fatrop`` (stage
structure exploited, :mod:`~.fatrop_backend`); MINLP: ``bonmin``
(branch and bound), ``bonmin_oa`` (outer approximation), ``scip``, ``mindtpy``) or by a TOML
file in ``solvers_cfg/`` that names one and sets its options::

    solver = "ipopt"
    warm_start = false
    [options]
    tol = 1e-8
    max_iter = 3000

Unknown solvers and unknown options are errors that list what exists. Every option's value
is checked too (:class:`OptionSpec`): its type, and the range or the choices that the
solver's own option documentation gives, narrowed where the installed build lacks a choice
(the casadi wheel's IPOPT has MUMPS and SPRAL, not the HSL solvers). A bad value is an
error naming the file (or ``<command line>``) and the key ``options.<name>``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from wmr_ocp.errors import ConfigError
from wmr_ocp.switched.backends.casadi_backend import CasadiBackend
from wmr_ocp.switched.backends.fatrop_backend import DEFAULT_MAX_GRADIENT, FatropBackend
from wmr_ocp.switched.backends.minlp_backends import MindtPyBackend, ScipBackend
from wmr_ocp.switched.backends.nl_backend import PyomoBackend
from wmr_ocp.switched.backends.options import (
    BLOCKSQP_OPTIONS,
    BONMIN_OPTIONS,
    CASADI_OPTIONS,
    FATROP_OPTIONS,
    IPOPT_OPTIONS,
    MINDTPY_OPTIONS,
    POUNCE_OPTIONS,
    RIPOPT_OPTIONS,
    SCIP_OPTIONS,
    SQP_OPTIONS,
    UNO_OPTIONS,
)
from wmr_ocp.switched.backends.protocol import Backend
from wmr_ocp.switched.backends.sqp_backend import StructuredSqpBackend
from wmr_ocp.tomlreader import Table, read_toml


@dataclass(frozen=True)
class SolverSpec:
    """What a registry entry is: its backend kind, plugin and the options it accepts."""

    kind: str
    plugin: str
    options: dict
    defaults: dict = field(default_factory=dict)


REGISTRY: dict[str, SolverSpec] = {
    "ipopt": SolverSpec(
        "casadi", "ipopt", IPOPT_OPTIONS | CASADI_OPTIONS, {"tol": 1e-8, "max_iter": 3000}
    ),
    "bonmin": SolverSpec("casadi", "bonmin", BONMIN_OPTIONS, {"algorithm": "B-BB"}),
    "bonmin_oa": SolverSpec("casadi", "bonmin", BONMIN_OPTIONS, {"algorithm": "B-OA"}),
    "scip": SolverSpec("scip", "scip_persistent", SCIP_OPTIONS, {"limits/time": 120.0}),
    "mindtpy": SolverSpec(
        "mindtpy",
        "mindtpy",
        MINDTPY_OPTIONS,
        {"strategy": "OA", "mip_solver": "appsi_highs", "nlp_solver": "ipopt", "time_limit": 120.0},
    ),
    "pounce": SolverSpec("pyomo", "pounce", POUNCE_OPTIONS, {"tol": 1e-8, "max_iter": 3000}),
    "ripopt": SolverSpec("pyomo", "ripopt", RIPOPT_OPTIONS, {"tol": 1e-8, "max_iter": 3000}),
    "uno": SolverSpec(
        "casadi",
        "uno",
        UNO_OPTIONS | CASADI_OPTIONS,
        {"preset": "ipopt", "primal_tolerance": 1e-8, "dual_tolerance": 1e-8, "logger": "SILENT"},
    ),
    "blocksqp": SolverSpec(
        "casadi", "blocksqp", BLOCKSQP_OPTIONS | CASADI_OPTIONS, {"max_iter": 3000}
    ),
    "fatrop": SolverSpec(
        "casadi",
        "fatrop",
        FATROP_OPTIONS | CASADI_OPTIONS,
        {"tol": 1e-8, "max_iter": 3000, "nlp_scaling_max_gradient": DEFAULT_MAX_GRADIENT},
    ),
    "sqp": SolverSpec(
        "casadi",
        "sqpmethod",
        SQP_OPTIONS | CASADI_OPTIONS,
        {
            "qpsol": "osqp",
            # CasADi's "regularize" shifts the whole Hessian by a bound on its most
            # negative eigenvalue (the bilinear alpha * u terms make it indefinite),
            # which damps every step; shifted row by row (row_shifted_hessian) it
            # converges in far fewer iterations (benchmarks/README.md).
            "convexify_strategy": "row-shift",
            "max_iter": 1000,
            "tol_pr": 1e-6,
            "tol_du": 1e-6,
            "qp_max_iter": 4000,
            "qp_tol": 1e-6,
        },
    ),
}

MINLP_SOLVERS = ("bonmin", "bonmin_oa", "scip", "mindtpy")

TIME_LIMIT_OPTION = {
    "ipopt": "max_wall_time",
    "pounce": "max_wall_time",
    "ripopt": "max_wall_time",
    "uno": "time_limit",
    "bonmin": "time_limit",
    "bonmin_oa": "time_limit",
    "scip": "limits/time",
    "mindtpy": "time_limit",
}
"""The option that limits each solver's wall (or CPU) time, in seconds."""

BOUND_KIND = {
    "scip": "global: SCIP's dual bound is valid for a nonconvex problem",
    "bonmin": "local: B-BB's bound assumes a convex problem, and this one may not be",
    "bonmin_oa": "local: outer approximation is a heuristic on a nonconvex problem",
    "mindtpy": "local: outer approximation is a heuristic on a nonconvex problem",
}
"""What the best bound of each MINLP solver is worth."""
"""Registry names of the solvers that take discrete variables."""


@dataclass(frozen=True)
class SolverConfig:
    """A solver choice with its options.

    Attributes
    ----------
    name : str
        Registry name.
    options : dict
        Options passed to the solver (the solver's own names).
    warm_start : bool
        Re-use the previous solve's multipliers (CasADi backends).
    source : str
        Where it came from (a file, or ``"<default>"``).
    capped_step : bool
        The caller asks for capped steps (the closed loop's real-time modes): a solve
        that ends at its iteration limit is judged by its step and may be used. Never
        set for ``solve``, a study or a converged step, where a capped solve is a
        failure (``iteration_limit``).
    """

    name: str
    options: dict
    warm_start: bool = False
    source: str = "<default>"
    capped_step: bool = False

    def backend(self) -> Backend:
        """A new backend for this configuration (made from it, so that a worker process
        can make its own from the same configuration)."""
        spec = REGISTRY[self.name]
        if spec.kind == "casadi" and spec.plugin == "fatrop":
            return FatropBackend(self)
        if spec.plugin == "sqpmethod" and self.options.get("qpsol") == "hpipm":
            return StructuredSqpBackend(self)  # sqpmethod has no phases: our own loop
        if spec.kind == "casadi":
            return CasadiBackend(self, spec.plugin)
        if spec.kind == "scip":
            return ScipBackend(self)
        if spec.kind == "mindtpy":
            return MindtPyBackend(self)
        return PyomoBackend(self, spec.plugin)


def _check_options(name: str, options: dict, file: str, key: str = "options") -> dict:
    spec = REGISTRY[name]
    for opt, val in options.items():
        if opt not in spec.options:
            raise ConfigError(
                file,
                f"{key}.{opt}",
                f"unknown option of solver {name!r}; allowed: {', '.join(sorted(spec.options))}",
            )
        problem = spec.options[opt].problem(val)
        if problem:
            raise ConfigError(file, f"{key}.{opt}", problem)
    return options


def solver_config(
    name_or_file: str | Path,
    overrides: dict | None = None,
    warm_start: bool | None = None,
    local_files: bool = True,
) -> SolverConfig:
    """A validated solver configuration from a registry name or a TOML file.

    A bare name also reads ``solvers_cfg/<name>.toml`` when the current folder has one
    (unless ``local_files`` is False: studies resolve a bare name to the registry's
    defaults, so that their runs do not depend on the folder they are started from).

    Raises
    ------
    ConfigError
        Unknown solver or option, or a bad value.
    """
    if overrides is not None and not isinstance(overrides, dict):
        raise ConfigError(
            "<memory>", "overrides", f"must be a dict of options, got {type(overrides).__name__}"
        )
    text = str(name_or_file)
    path = Path(text)
    if text in REGISTRY and not path.suffix:
        local = Path("solvers_cfg") / f"{text}.toml"
        if not local_files or not local.is_file():
            opts = dict(REGISTRY[text].defaults) | (overrides or {})
            _check_options(text, opts, "<command line>")
            return SolverConfig(text, opts, bool(warm_start))
        path = local
    if path.suffix != ".toml":
        raise ConfigError(
            "<command line>",
            "solver",
            f"unknown solver {text!r}; allowed: {', '.join(REGISTRY)} "
            "or a .toml file in solvers_cfg/",
        )
    top = Table(read_toml(path), path)
    name = top.string("solver", choices=tuple(REGISTRY))
    ws = top.boolean("warm_start", False)
    top.string("description", "")
    opts_table = top.table("options", required=False)
    opts = _check_options(name, dict(opts_table.data), str(path))
    opts_table._asked |= set(opts)
    opts_table.finish()
    top.finish()
    opts = dict(REGISTRY[name].defaults) | opts | (overrides or {})
    _check_options(name, opts, "<command line>")
    return SolverConfig(name, opts, ws if warm_start is None else warm_start, str(path))
