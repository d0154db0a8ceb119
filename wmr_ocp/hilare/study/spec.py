"""Study files (``studies/*.toml``): what to run, validated before anything runs.

A study is a scenario (or a problem file, ``problem = "../examples/x.py"``: any switched
problem, with the methods embedded, minlp, sur and cia), a set of axes and a list of
methods; its runs are the product of the axes and the methods::

    study = "minlp_vs_embedding"
    scenario = "../models/case1.toml"     # relative to the study file
    N = [4, 8, 12]                        # grid sizes
    schemes = ["midpoint"]                # default: the scenario's scheme
    state_equations = ["hard"]            # "hard" and/or "penalty" (continuation (26))
    warm_start = [false]                  # false and/or true
    repetitions = 1
    start = "multistart:8"                # start strategy of the embedded solves (the
    seed = 0                              # default is the package's); seed of its draws
    warm_perturbation = { vx = 0.1 }      # the neighbouring problem a warm start comes
                                          # from (this is the default when warm_start
                                          # holds true and the table is absent)

    [[method]]
    name = "embedded"                     # a label, unique in the file
    formulation = "embedded"              # embedded | minlp | duty_cycle | sur | cia
    solver = "ipopt"                      # a registry name (its defaults), or a solver
                                          # file relative to this one, such as
                                          # "../solvers_cfg/bonmin.toml"
    options = { max_iter = 3000 }         # overrides of the solver's options
    N_max = 80                            # optional: skip this method on larger grids
    start = "linear"                      # optional: this method's own start strategy

    [[method]]
    name = "cia_4"
    formulation = "cia"                   # combinatorial integral approximation
    solver = "ipopt"
    max_switches = 4                      # cia only: at most 4 switches (absent: no limit)
    min_dwell = 0.5                       # cia only: minimum time in a mode [s]
    switch_times = true                   # cia only: also optimize the switching times

``embedded`` solves the ESOCP (alpha in [0, 1]); ``minlp`` solves the same discretized
problem with alpha in {0, 1}; ``duty_cycle`` and ``sur`` build a switched trajectory from
the embedded solution (the duty cycle simulated on the exact plant; sum-up rounding of
alpha followed by a re-solve of the continuous controls); ``cia`` rounds the embedded
alpha by combinatorial integral approximation under the method's switch limit and dwell
time (:func:`~wmr_ocp.switched.solving.schedules.switched_schedule`), re-solves the
continuous controls with the schedule fixed (the row's objective), and with
``switch_times`` also optimizes the switching times of its mode sequence (``J_sto``).
The keys ``max_switches``, ``min_dwell`` and ``switch_times`` belong to ``cia`` methods
only, and a ``cia`` method solves the hard state equations. A warm start first solves the
neighbouring problem (initial state moved by ``warm_perturbation``), then the study's
problem from there; with the penalty formulation that second solve is at the last ``c4``
of the continuation only.

The start strategy (:mod:`wmr_ocp.switched.solving.starts`) applies where an embedded problem is
solved cold: the ``embedded`` method, and the embedded solve that ``duty_cycle``,
``sur`` and ``cia`` start from. Every start is recorded in the run's ``starts`` column.

Every run gets a configuration hash: the run's settings, the solver's resolved options
and the loaded scenario's values (not the path of its file). A stored run with the same
hash is not run again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from wmr_ocp import __version__
from wmr_ocp.errors import ConfigError, WmrOcpError
from wmr_ocp.hilare.config import SCHEMES, STATE_NAMES, Scenario, load_scenario
from wmr_ocp.limits import intervals_problem
from wmr_ocp.switched.backends.registry import MINLP_SOLVERS, REGISTRY, solver_config
from wmr_ocp.switched.files.problemfile import ProblemFile, load_problem
from wmr_ocp.switched.solving.starts import DEFAULT_START, parse_start
from wmr_ocp.tomlreader import Table, read_toml

METHOD_FORMULATIONS = ("embedded", "minlp", "duty_cycle", "sur", "cia")
"""The ``formulation`` column of ``results.csv``."""

NLP_SOLVERS = tuple(n for n in REGISTRY if n not in MINLP_SOLVERS)

CIA_KEYS = ("max_switches", "min_dwell", "switch_times")
"""The method keys of ``cia`` methods only."""

MAX_REPETITIONS = 1000
"""Most repetitions of every configuration (the runs are listed in memory up front)."""


@dataclass(frozen=True)
class MethodSpec:
    """One ``[[method]]`` of a study file.

    Attributes
    ----------
    name : str
        Label (unique in the study).
    formulation : str
        One of :data:`METHOD_FORMULATIONS`.
    solver : str
        Registry name of the solver (for ``duty_cycle`` and ``sur``: the NLP solver of the
        embedded problem and of the re-solve).
    options : dict
        The solver's resolved options (registry defaults, then its file, then the study's
        overrides).
    N_max : int or None
        Skip this method on grids with more intervals.
    start : str or None
        The method's own start strategy (None: the study's).
    max_switches : int or None
        ``cia``: at most this many switches (None: no limit).
    min_dwell : float or None
        ``cia``: the minimum time in a mode [in the problem's time] (None: none).
    switch_times : bool
        ``cia``: also optimize the switching times of the schedule's mode sequence.
    """

    name: str
    formulation: str
    solver: str
    options: dict
    N_max: int | None = None
    start: str | None = None
    max_switches: int | None = None
    min_dwell: float | None = None
    switch_times: bool = False


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: plain data, sent to a worker process or a Dask worker."""

    study: str
    scenario: str
    scenario_file: str
    method: str
    formulation: str
    solver: str
    options: dict
    N: int
    scheme: str
    state_equations: str
    warm_start: bool
    repetition: int
    warm_perturbation: dict = field(default_factory=dict)
    start: str = ""
    seed: int = 0
    config_hash: str = ""
    max_switches: int | None = None
    min_dwell: float | None = None
    switch_times: bool = False

    def key(self) -> dict:
        """What the configuration hash is made of (everything but the file's path; the
        CIA keys only when set, so the runs of other methods keep their hashes)."""
        d = asdict(self)
        d.pop("scenario_file")
        d.pop("config_hash")
        for k in CIA_KEYS:
            if d[k] in (None, False):
                d.pop(k)
        return d


@dataclass(frozen=True)
class StudySpec:
    """A validated study file."""

    name: str
    description: str
    file: Path
    scenario: Scenario | None
    scenario_file: Path
    N: tuple[int, ...]
    schemes: tuple[str, ...]
    state_equations: tuple[str, ...]
    warm_start: tuple[bool, ...]
    repetitions: int
    methods: tuple[MethodSpec, ...]
    warm_perturbation: dict
    start: str = DEFAULT_START
    seed: int = 0
    problem: ProblemFile | None = None

    @property
    def case(self) -> str:
        """The name of the scenario or of the problem file."""
        return self.problem.name if self.problem is not None else self.scenario.name

    @property
    def T(self) -> float:
        """The horizon."""
        return self.problem.declaration().T if self.problem is not None else self.scenario.T

    def runs(self) -> list[RunSpec]:
        """Every run of the study, each with its configuration hash.

        The list is made at once (a million runs take minutes and gigabytes):
        :func:`~wmr_ocp.hilare.study.size.study_size` counts them first, from the axes.
        """
        # The scenario's values, not where its file lies: the same case in another
        # folder resumes from the same stored runs (for a problem file: its text).
        if self.problem is not None:
            fingerprint = hashlib.sha256(self.scenario_file.read_bytes()).hexdigest()
        else:
            fingerprint = repr(replace(self.scenario, source=None))
        out = []
        for N in self.N:
            for scheme in self.schemes:
                for eq in self.state_equations:
                    for warm in self.warm_start:
                        for meth in self.methods:
                            if meth.N_max is not None and N > meth.N_max:
                                continue
                            uses_start = meth.formulation != "minlp" or meth.solver == "scip"
                            for rep in range(self.repetitions):
                                run = RunSpec(
                                    study=self.name,
                                    scenario=self.case,
                                    scenario_file=str(self.scenario_file),
                                    method=meth.name,
                                    formulation=meth.formulation,
                                    solver=meth.solver,
                                    options=dict(meth.options),
                                    N=N,
                                    scheme=scheme,
                                    state_equations=eq,
                                    warm_start=warm,
                                    repetition=rep,
                                    warm_perturbation=dict(self.warm_perturbation),
                                    # MINLP runs start from the builder's point (their
                                    # hash does not depend on the embedded start), but
                                    # SCIP, which is started from the embedded solution.
                                    start=(meth.start or self.start) if uses_start else "",
                                    seed=self.seed if uses_start else 0,
                                    max_switches=meth.max_switches,
                                    min_dwell=meth.min_dwell,
                                    switch_times=meth.switch_times,
                                )
                                out.append(_with_hash(run, fingerprint))
        return out


def _with_hash(run: RunSpec, fingerprint: str) -> RunSpec:
    text = json.dumps(
        {"run": run.key(), "scenario": fingerprint, "version": __version__},
        sort_keys=True,
        default=str,
    )
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return RunSpec(**{**asdict(run), "config_hash": digest})


def _method(t: Table, base: Path, eqs: tuple[str, ...], warm: tuple[bool, ...]) -> MethodSpec:
    formulation = t.string("formulation", choices=METHOD_FORMULATIONS)
    name = t.string("name", formulation)
    solver_text = t.string("solver")
    if solver_text.endswith(".toml"):
        solver_text = str((base / solver_text).resolve())
        if not Path(solver_text).is_file():
            raise t.error("solver", f"solver file {t.data['solver']!r} not found")
    elif solver_text not in REGISTRY:
        raise t.error(
            "solver",
            f"unknown solver {solver_text!r}; allowed: {', '.join(REGISTRY)} or a .toml file",
        )
    overrides = t.table("options", required=False)
    opts = dict(overrides.data)
    overrides._asked |= set(opts)
    N_max = t.integer("N_max", None, ge=1) if t.has("N_max") else None
    start = _start(t) if t.has("start") else None
    for key in CIA_KEYS:
        if t.has(key) and formulation != "cia":
            raise t.error(
                key,
                f"is a key of cia methods (combinatorial integral approximation); this "
                f"method's formulation is {formulation!r}",
            )
    max_switches = t.integer("max_switches", None, ge=0) if t.has("max_switches") else None
    min_dwell = t.number("min_dwell", None, gt=0) if t.has("min_dwell") else None
    switch_times = t.boolean("switch_times", False)
    t.finish()
    # Which solver it is first (a mismatch with the formulation is the clearer error),
    # then its options.
    solver = solver_config(solver_text, local_files=False).name
    if formulation == "minlp" and solver not in MINLP_SOLVERS:
        raise t.error(
            "solver",
            f"{solver!r} is an NLP solver; a minlp method needs one of {', '.join(MINLP_SOLVERS)}",
        )
    if formulation != "minlp" and solver in MINLP_SOLVERS:
        raise t.error(
            "solver",
            f"a {formulation} method solves NLPs; use one of {', '.join(NLP_SOLVERS)} "
            f"(got the MINLP solver {solver!r})",
        )
    if formulation == "cia" and "penalty" in eqs:
        raise t.error(
            "formulation",
            "cia methods cost their schedules with the hard state equations; the study "
            "also asks for state_equations = 'penalty'",
        )
    if formulation == "minlp" and ("penalty" in eqs or True in warm):
        raise t.error(
            "formulation",
            "minlp methods solve the hard state equations from a cold start; the study "
            "also asks for state_equations = 'penalty' or warm_start = true",
        )
    try:
        cfg = solver_config(solver_text, opts, local_files=False)
    except ConfigError as exc:  # said again at the study's own key
        key = exc.key.split(".", 1)[-1]
        raise t.error(f"options.{key}", exc.message) from None
    return MethodSpec(
        name,
        formulation,
        cfg.name,
        dict(cfg.options),
        N_max,
        start,
        max_switches=max_switches,
        min_dwell=min_dwell,
        switch_times=switch_times,
    )


def _toml_value(v) -> str:
    """``v`` as written in TOML (``false``, not ``False``)."""
    return str(v).lower() if isinstance(v, bool) else repr(v)


def _start(t: Table) -> str:
    text = t.string("start")
    try:
        return str(parse_start(text))
    except WmrOcpError as exc:
        raise t.error("start", str(exc)) from None


def load_study(path: str | Path) -> StudySpec:
    """Load and validate a study file; nothing runs before this has passed.

    Raises
    ------
    ConfigError
        On an unknown key, an unknown solver or option, a bad ``N``, a missing scenario,
        or a method that does not fit the axes. The error names the file and the key.
    """
    path = Path(path)
    top = Table(read_toml(path), path)
    # The name is the default output folder (out/<study>): no path separators.
    name = top.file_name("study", path.stem)
    description = top.string("description", "")
    if top.has("problem") == top.has("scenario"):
        what = "both are given" if top.has("problem") else "missing"
        raise top.error(
            "scenario",
            f"{what}: give exactly one of scenario (a scenario file, models/*.toml) and "
            "problem (a problem file, examples/*.py)",
        )
    key = "problem" if top.has("problem") else "scenario"
    scen_text = top.string(key)
    scen_path = (path.parent / scen_text).resolve()
    if not scen_path.is_file():
        raise top.error(key, f"{key} file {scen_text!r} not found (looked at {scen_path})")
    if key == "problem":
        pfile = load_problem(scen_path)
        sc = None
        default_scheme, default_eq = pfile.scheme, "hard"
        states = pfile.declaration().states
    else:
        pfile = None
        sc = load_scenario(scen_path)
        default_scheme, default_eq, states = sc.scheme, sc.formulation, STATE_NAMES
    Ns = top.integers("N", ge=1)
    for i, N in enumerate(Ns):
        if problem := intervals_problem(N):
            raise top.error(f"N[{i}]", problem)
    schemes = top.strings("schemes", (default_scheme,), choices=SCHEMES)
    if not schemes:
        raise top.error("schemes", "must list at least one scheme")
    eqs = top.strings("state_equations", (default_eq,), choices=("hard", "penalty"))
    if not eqs:
        raise top.error("state_equations", "must list 'hard' and/or 'penalty'")
    warm = top.booleans("warm_start", (False,))
    # A value listed twice on an axis would run (and count) the same configuration twice.
    for key, values in (
        ("N", Ns),
        ("schemes", schemes),
        ("state_equations", eqs),
        ("warm_start", warm),
    ):
        if len(set(values)) != len(values):
            twice = next(v for v in values if values.count(v) > 1)
            raise top.error(
                key,
                f"lists {_toml_value(twice)} twice: "
                f"[{', '.join(map(_toml_value, values))}]; each value of an axis must appear once",
            )
    reps = top.integer("repetitions", 1, ge=1)
    if reps > MAX_REPETITIONS:
        raise top.error(
            "repetitions",
            f"must be at most {MAX_REPETITIONS}, got {reps}: every run of a study is listed "
            "(and hashed) before the first one starts",
        )
    start = _start(top) if top.has("start") else DEFAULT_START
    seed = top.integer("seed", 0, ge=0)
    pert_t = top.table("warm_perturbation", required=False)
    pert = {}
    for s in list(pert_t.data):
        if s not in states:
            raise pert_t.error(s, f"unknown state; allowed: {', '.join(states)}")
        pert[s] = pert_t.number(s)
    pert_t.finish()
    if True in warm and not any(pert.values()):
        pert = {"vx": 0.1} if pfile is None else {states[0]: 0.01}
    methods = tuple(_method(t, path.parent, eqs, warm) for t in top.tables("method"))
    if not methods:
        raise top.error("method", "a study needs at least one [[method]]")
    for i, meth in enumerate(methods):
        if pfile is not None and meth.formulation == "duty_cycle":
            raise top.error(
                f"method[{i}].formulation",
                "duty_cycle simulates the robot's exact plant; a problem file's study has "
                "embedded, minlp, sur and cia",
            )
    if all(m.N_max is not None and m.N_max < min(Ns) for m in methods):
        raise top.error(
            "N",
            f"no run is left: every method's N_max ({', '.join(str(m.N_max) for m in methods)}) "
            f"is below the smallest grid size N = {min(Ns)}",
        )
    names = [m.name for m in methods]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise top.error("method", f"method names must be unique; repeated: {', '.join(dup)}")
    top.finish()
    return StudySpec(
        name=name,
        description=description,
        file=path,
        scenario=sc,
        scenario_file=scen_path,
        problem=pfile,
        N=Ns,
        schemes=schemes,
        state_equations=eqs,
        warm_start=warm,
        repetitions=reps,
        methods=methods,
        warm_perturbation=pert,
        start=start,
        seed=seed,
    )
