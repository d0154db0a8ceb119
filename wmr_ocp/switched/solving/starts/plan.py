"""Start strategies as data: their names, parsed; the list of starts of each; the record
of a start and the outcome of a strategy (see :mod:`wmr_ocp.switched.solving.starts`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.switched.backends.result import SolveResult

START_KINDS = ("linear", "penalty", "grid", "multistart", "auto")
"""The start strategies (see the module's text)."""

DEFAULT_START = "auto"
"""The strategy used where none is asked for (the README says what it reaches)."""

MAX_STARTS = 256

AUTO_STARTS = 8
"""``auto`` is ``auto:8``: it screens the cheap starts of ``multistart:8``."""


@dataclass(frozen=True)
class StartStrategy:
    """A parsed start strategy.

    Attributes
    ----------
    kind : str
        One of :data:`START_KINDS`.
    starts : int
        Number of starts (``multistart:K``); 1 otherwise.
    levels : int
        Coarser grids of the grid continuation (``grid:L``).
    seed : int
        Seed of the random starts.
    """

    kind: str = "linear"
    starts: int = 1
    levels: int = 3
    seed: int = 0

    def __str__(self) -> str:
        if self.kind == "multistart":
            return f"multistart:{self.starts}"
        if self.kind == "grid":
            return f"grid:{self.levels}"
        if self.kind == "auto":
            return "auto" if self.starts == AUTO_STARTS else f"auto:{self.starts}"
        return self.kind


def parse_start(text: str | StartStrategy, seed: int = 0) -> StartStrategy:
    """``"linear"``, ``"penalty"``, ``"grid"``, ``"grid:L"``, ``"multistart:K"``,
    ``"auto"`` or ``"auto:K"``.

    Raises
    ------
    WmrOcpError
        For anything else, naming what is allowed.
    """
    if isinstance(text, StartStrategy):
        return text
    allowed = (
        "allowed: linear, penalty, grid, grid:L (L >= 1), multistart:K (K >= 1), auto, "
        "auto:K (K >= 1)"
    )
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise WmrOcpError(f"the start seed must be an integer >= 0, got {seed!r}")
    head, _, arg = str(text).strip().partition(":")
    if head in ("linear", "penalty") and not arg:
        return StartStrategy(head, seed=seed)
    if head in ("grid", "multistart", "auto"):
        if head == "grid" and not arg:
            return StartStrategy("grid", seed=seed)
        if head == "auto" and not arg:
            return StartStrategy("auto", starts=AUTO_STARTS, seed=seed)
        try:
            n = int(arg)
        except ValueError:
            n = 0
        if head == "grid" and 1 <= n <= 10:
            return StartStrategy("grid", levels=n, seed=seed)
        if head != "grid" and 1 <= n <= MAX_STARTS:
            return StartStrategy(head, starts=n, seed=seed)
        limit = "1..10" if head == "grid" else f"1..{MAX_STARTS}"
        raise WmrOcpError(f"start strategy {text!r}: the number must be in {limit}; {allowed}")
    raise WmrOcpError(f"unknown start strategy {text!r}; {allowed}")


@dataclass
class StartRecord:
    """One start of a strategy: what it was and where it ended.

    Attributes
    ----------
    index : int
        Position in the strategy.
    kind : str
        ``linear``, ``penalty``, ``sequence`` (a random switched schedule), ``random``
        (random weights), ``random+penalty``, ``restart`` (a cold solve from the best
        point) or ``grid`` (a level of the grid continuation, or ``auto``'s coarse
        start: its solve on the coarse grid, then the solve on the problem's grid).
    seed : list of int or None
        The seed sequence of a random draw (``numpy.random.default_rng(seed)``).
    N : int
        Grid size it was solved on (coarser than the problem's for grid levels).
    status, normalized : str
        The solver's status and its normalized form.
    objective : float
        Objective at the end of the start (NaN if none).
    iterations : int or None
        Solver iterations, penalty stages included.
    time_s : float
        Wall time of the start.
    prepare_s : float
        The part of it spent translating and compiling (0 for structures solved
        before on the same model).
    chosen : bool
        Whether its point is the result.
    """

    index: int
    kind: str
    seed: list[int] | None
    N: int
    status: str = ""
    normalized: str = ""
    objective: float = math.nan
    iterations: int | None = None
    time_s: float = 0.0
    chosen: bool = False
    prepare_s: float = 0.0

    def to_dict(self) -> dict:
        d = asdict(self)
        d["objective"] = self.objective if math.isfinite(self.objective) else None
        return d


@dataclass
class StartOutcome:
    """What :func:`~wmr_ocp.switched.solving.solve` did.

    Attributes
    ----------
    result : SolveResult
        The chosen start's final solve (``wall_time_s`` is the strategy's whole time).
    stages : list of SolveResult
        The penalty stages of the chosen start's final solve (one entry when hard).
    records : list of StartRecord
        Every start.
    strategy : StartStrategy
        The strategy.
    """

    result: SolveResult
    stages: list[SolveResult]
    records: list[StartRecord] = field(default_factory=list)
    strategy: StartStrategy = field(default_factory=StartStrategy)

    def summary(self) -> dict:
        """JSON-ready: the strategy, its seed and every start."""
        return {
            "start_strategy": str(self.strategy),
            "start_seed": self.strategy.seed,
            "starts": [r.to_dict() for r in self.records],
        }

    def columns(self) -> dict:
        """The same for a table row: ``starts`` as JSON text."""
        from wmr_ocp.jsonout import dumps_json

        return self.summary() | {"starts": dumps_json(self.summary()["starts"], indent=None)}


def start_plan(
    strategy: StartStrategy, formulation: str = "hard"
) -> list[tuple[str, list[int] | None]]:
    """The starts of a strategy as ``(kind, seed)`` pairs, in order (not for ``grid``).

    With the penalty formulation every start already runs the continuation, so no start
    adds one: start 1 is then a random one too.
    """
    if strategy.kind in ("linear", "penalty"):
        return [(strategy.kind if formulation == "hard" else "linear", None)]
    if strategy.kind != "multistart":
        raise WmrOcpError(f"{strategy} has no list of starts")
    if formulation != "hard":
        return [("linear", None)] + [
            ("random" if i % 2 else "sequence", [strategy.seed, i])
            for i in range(1, strategy.starts)
        ]
    plan: list[tuple[str, list[int] | None]] = [("linear", None), ("penalty", None)]
    for i in range(2, strategy.starts):
        plan.append(("random+penalty" if i % 2 else "sequence", [strategy.seed, i]))
    return plan[: strategy.starts]


def make_record(
    index, kind, seed, N, res: SolveResult, iters, seconds, prepare_s: float = 0.0
) -> StartRecord:
    """The record of one finished start."""
    return StartRecord(
        index=index,
        kind=kind,
        seed=list(seed) if seed is not None else None,
        N=N,
        status=res.status,
        normalized=res.normalized,
        objective=res.objective if math.isfinite(res.objective) else math.nan,
        iterations=iters,
        time_s=seconds,
        prepare_s=prepare_s,
    )
