"""Running a study: independent runs in parallel, each stored the moment it finishes.

The runner knows nothing of the problem: it gets the runs as plain data (each with a
``config_hash`` that identifies its configuration) and a *job*, a module-level function
``job(payload, log_dir) -> row`` that runs one of them and returns a plain dict (with the
run's ``config_hash`` and ``study``). A job never raises for a failed solve: that is a
row with a failed status. A job that could not write a file of its own (its log) says so
in the row's :data:`WRITE_ERROR` key; the runner takes that out of the row, stores the
run and reports the file in :attr:`StudyOutcome.unwritten`.

Executors:

* ``processes`` (default): a local pool of ``workers`` processes (started by *spawn*, so
  each worker has its own fresh solvers);
* ``dask``: a Dask distributed cluster, the one at ``address`` or, without an address, a
  ``LocalCluster`` of ``workers`` single-threaded worker processes;
* ``serial``: in this process, one run after the other (for debugging).

Runs whose configuration hash is already in ``DIR/results.sqlite`` are skipped, so a
stopped study resumes where it stopped. What stands in the way of the outputs (a file
where ``logs/`` goes, a folder where ``results.csv`` goes, a read-only store, a broken
link) is said before the first run (:func:`check_out_folder`); a write that fails later
(a full disk) never loses a stored run.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from wmr_ocp.errors import FaultError, UnwrittenFileError, WmrOcpError
from wmr_ocp.outdir import atomic, file_problem, folder_problem, reason
from wmr_ocp.pool import process_pool
from wmr_ocp.switched.backends.result import row_failed
from wmr_ocp.switched.study.store import RunStore, folder_lock

EXECUTORS = ("processes", "dask", "serial")

STORE, TABLE, LOCK, LOGS = "results.sqlite", "results.csv", ".lock", "logs"
"""What the runner writes in the output folder: the store, the table, the lock file and
the folder of the runs' logs."""

WRITE_ERROR = "write_error"
"""The row key in which a job names a file it could not write (``"<path> (<reason>)"``)."""


@dataclass
class StudyOutcome:
    """What :func:`run_study` did.

    Attributes
    ----------
    total : int
        Runs in the study.
    skipped : int
        Runs found finished in the store (not run again).
    executed : int
        Runs executed now.
    failed : int
        Runs of this study that failed, stored ones included: their normalized status is
        not ``optimal`` or ``acceptable`` (:func:`~wmr_ocp.switched.backends.result.row_failed`).
    wall_time_s : float
        Wall time of this call.
    rows : list of dict
        Every finished run of the study, in the study's order.
    out : Path
        The output folder.
    columns : tuple of str
        The leading columns of the study's table.
    unwritten : list of str
        Files that could not be written, each ``"<path> (<reason>)"``: the table, or the
        logs of runs (their runs are stored all the same).
    """

    total: int
    skipped: int
    executed: int
    failed: int
    wall_time_s: float
    rows: list[dict] = field(default_factory=list)
    out: Path = Path(".")
    columns: tuple[str, ...] = ()
    unwritten: list[str] = field(default_factory=list)

    def frame(self) -> pd.DataFrame:
        """The rows as a tidy table (the study's columns first)."""
        return results_frame(self.rows, self.columns)


def results_frame(rows: list[dict], columns: Sequence[str] = ()) -> pd.DataFrame:
    """Rows as a table with ``columns`` first, in their fixed order (a public
    interface), then any others."""
    cols = list(columns)
    df = pd.DataFrame(rows)
    for c in cols:
        if c not in df:
            df[c] = None
    return df[cols + [c for c in df.columns if c not in cols]]


def check_out_folder(
    out: str | Path, files: Sequence[str] = (), folders: Sequence[str] = ()
) -> None:
    """Say before the first run what would keep the runner from writing in ``out``.

    Parameters
    ----------
    out
        The output folder (it may be missing: it is made).
    files, folders
        Names of further files and folders written in ``out`` (a report, figures), beside
        the runner's own (:data:`STORE`, :data:`TABLE`, :data:`LOCK` and :data:`LOGS`).

    Raises
    ------
    WmrOcpError
        Naming every path in the way and what is wrong with it: a file where a folder is
        made, a folder where a file is written, a read-only file, a symbolic link that
        leads nowhere, a folder without write permission.
    """
    out = Path(out)
    problems = [folder_problem(out)]
    if out.is_dir():
        problems += [file_problem(out / f) for f in (STORE, TABLE, LOCK, *files)]
        problems += [folder_problem(out / f) for f in (LOGS, *folders)]
    problems = [p for p in problems if p]
    if problems:
        raise WmrOcpError(
            f"cannot write the study's outputs in {out}: {'; '.join(problems)}; fix "
            f"{'it' if len(problems) == 1 else 'them'} or give another --out"
        )


def run_jobs(
    runs: Sequence[tuple[str, dict]],
    job: Callable[[dict, str | None], dict],
    out: str | Path,
    workers: int | None = None,
    executor: str = "processes",
    address: str | None = None,
    on_result: Callable[[dict, int, int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    retry_failed: bool = False,
    columns: Sequence[str] = (),
    order: Callable[[dict], object] | None = None,
    on_warning: Callable[[str], None] | None = None,
) -> StudyOutcome:
    """Run every unfinished run; store each at once; write ``results.csv``.

    Parameters
    ----------
    runs
        ``(config_hash, payload)`` per run, in the study's order; the payload is what
        the job gets (plain data: it is sent to other processes).
    job
        ``job(payload, log_dir) -> row``, a module-level function.
    out
        Output folder (``results.sqlite``, ``results.csv`` and ``logs/`` go there).
    workers
        Parallel runs (default: the number of CPUs).
    executor
        One of :data:`EXECUTORS`.
    address
        A Dask scheduler address (``tcp://host:8786``); only with ``executor="dask"``.
    on_result
        Called as ``on_result(row, done, todo)`` after each run is stored (progress).
    on_start
        Called once as ``on_start(todo, skipped)`` before the first run.
    retry_failed
        Run again the stored runs that failed (normalized status not optimal or
        acceptable: errors, limits, infeasible).
    columns
        The leading columns of ``results.csv``.
    order
        A sort key on the payloads for the execution order (for example the longest runs
        first, so that a pool ends together); the study's order by default.
    on_warning
        Called with a one-line message for what the runner works around: stored rows
        that are not finished runs (they are run again). Default: :func:`warnings.warn`.

    Raises
    ------
    WmrOcpError
        Bad executor settings, or an output folder that cannot be written
        (:func:`check_out_folder`), before any run. A run's own failure never raises: it
        is a row.
    FaultError
        A worker process died, or a finished run could not be stored; every run stored
        before is kept. A table or log that cannot be written is not raised but listed
        in :attr:`StudyOutcome.unwritten`.
    """
    if executor not in EXECUTORS:
        raise WmrOcpError(f"unknown executor {executor!r}; allowed: {', '.join(EXECUTORS)}")
    if address is not None and executor != "dask":
        raise WmrOcpError("--address is a Dask scheduler address: use it with --executor dask")
    if address is not None and (problem := address_problem(address)):
        raise WmrOcpError(f"--address {address!r}: {problem}")
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise WmrOcpError(f"workers must be >= 1, got {workers}")
    t0 = time.perf_counter()
    out = Path(out)
    check_out_folder(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WmrOcpError(f"cannot make the output folder {out}: {reason(exc)}") from None
    logs = str(out / LOGS)
    unwritten: list[str] = []
    with folder_lock(out), RunStore(out / STORE) as store:
        stored = store.finished()
        if retry_failed:
            bad = [h for h, r in stored.items() if row_failed(r)]
            store.delete(bad)
            stored = store.finished()
        payloads = dict(runs)
        for h in [h for h in stored if h in payloads]:
            if why := _row_problem(stored[h], h, payloads[h]):
                store.unusable[h] = why
                del stored[h]
        _warn_unusable(store, set(payloads), on_warning)
        todo = [(h, pl) for h, pl in runs if h not in stored]
        skipped = len(runs) - len(todo)
        if on_start is not None:
            on_start(len(todo), skipped)
        executed = 0

        def collect(row: dict) -> None:
            nonlocal executed
            if problem := row.pop(WRITE_ERROR, None):
                unwritten.append(problem)
            store.put(row)
            executed += 1
            if on_result is not None:
                on_result(row, executed, len(todo))

        try:
            if todo:
                todo_payloads = [pl for _, pl in todo]
                if order is not None:
                    todo_payloads.sort(key=order)
                payloads = [(pl, logs) for pl in todo_payloads]
                if executor == "serial":
                    for p in payloads:
                        collect(job(*p))
                elif executor == "processes":
                    _run_processes(job, payloads, workers, collect)
                else:
                    _run_dask(job, payloads, workers, address, collect)
        finally:
            # Also when the study stops early: the table shows what is stored. A table
            # that cannot be written (a full disk) is reported, never raised here, where
            # it would hide the exception that stopped the study.
            stored = store.finished()
            rows = [stored[h] for h, _ in runs if h in stored]
            try:  # atomically: a table cut mid-row never replaces a whole one
                frame = results_frame(rows, columns)
                atomic(
                    out / TABLE,
                    lambda tmp: frame.to_csv(tmp, index=False, float_format="%.10g"),
                )
            except UnwrittenFileError as exc:
                unwritten.insert(0, f"{out / TABLE} ({exc.reason})")
    return StudyOutcome(
        total=len(runs),
        skipped=skipped,
        executed=executed,
        failed=sum(row_failed(r) for r in rows),
        wall_time_s=time.perf_counter() - t0,
        rows=rows,
        out=out,
        columns=tuple(columns),
        unwritten=unwritten,
    )


_NUMBER = (int, float)


def _row_problem(row: dict, config_hash: str, payload: dict) -> str | None:
    """Why a stored object is not the finished run of ``payload``, or None: it must name
    its own hash, carry a status and an objective (a number or null), and hold the run's
    settings with the payload's types (a row edited by hand, or of another version)."""
    if row.get("config_hash") != config_hash:
        return f"a row whose config_hash is {row.get('config_hash')!r}"
    missing = [k for k in ("normalized", "objective") if k not in row]
    if missing:
        return f"a row without {' and '.join(missing)}"
    if row["objective"] is not None and not isinstance(row["objective"], _NUMBER):
        return f"a row whose objective is {row['objective']!r}"
    for key, want in payload.items():
        if key not in row or row[key] is None or want is None:
            continue
        if isinstance(want, _NUMBER) and not isinstance(want, bool):
            fits = isinstance(row[key], _NUMBER) and not isinstance(row[key], bool)
        elif isinstance(want, list | tuple):  # (a tuple is stored as a JSON array)
            fits = isinstance(row[key], list | tuple)
        else:
            fits = isinstance(row[key], type(want))
        if not fits:
            return f"a row whose {key} is {row[key]!r}"
    return None


def _warn_unusable(store: RunStore, hashes: set[str], on_warning) -> None:
    """One line on the stored rows of this study that are not finished runs."""
    bad = {h: what for h, what in store.unusable.items() if h in hashes}
    if not bad:
        return
    what = sorted(set(bad.values()))
    first = ", ".join(list(bad)[:3]) + (", ..." if len(bad) > 3 else "")
    if len(bad) == 1:
        count, verb = "1 stored row is not a finished run", "it is"
    else:
        count, verb = f"{len(bad)} stored rows are not finished runs", "they are"
    message = (
        f"{store.path}: {count} ({' or '.join(what)} where a JSON object of a run belongs; "
        f"config hash {first}): {verb} run again"
    )
    if on_warning is None:
        warnings.warn(message, RuntimeWarning, stacklevel=3)
    else:
        on_warning(message)


def _run_processes(job, payloads, workers: int, collect) -> None:
    # The workers die with this process (even on SIGKILL) and are killed when it stops
    # early; what finished is stored already (wmr_ocp.pool).
    with process_pool(workers) as pool:
        pending = {pool.submit(job, *p) for p in payloads}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                try:
                    row = f.result()
                except BrokenProcessPool as exc:
                    raise FaultError(
                        f"a worker process died ({exc}); the finished runs are stored, and "
                        "the study resumes from them when started again (fewer --workers "
                        "if memory ran out)"
                    ) from None
                collect(row)


SCHEDULER_PROTOCOLS = ("tcp", "tls", "ucx", "ws", "wss")
"""The protocols of a Dask scheduler address (``tcp://host:8786``)."""


def address_problem(address: str) -> str | None:
    """Why ``address`` is not a Dask scheduler address ``protocol://host:port``, or None."""
    from urllib.parse import urlsplit

    allowed = f"must be protocol://host:port with protocol one of {', '.join(SCHEDULER_PROTOCOLS)}"
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as exc:
        return f"{allowed} ({exc})"
    if parts.scheme not in SCHEDULER_PROTOCOLS or not parts.hostname:
        return f"{allowed}, for example tcp://127.0.0.1:8786"
    if port is None:
        return f"{allowed}: the port is missing (the scheduler's default is 8786)"
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        return f"{allowed}, with nothing after the port"
    return None


def _quiet_resource_tracker() -> None:
    """Keep multiprocessing's resource tracker from warning of the semaphores of workers
    that an interrupt killed ("There appear to be 2 leaked semaphore objects"): the
    tracker cleans them up either way, and its warning would come after the command's
    last line. The tracker is a process of its own that reads ``PYTHONWARNINGS``."""
    rule = "ignore::UserWarning:multiprocessing.resource_tracker"
    rules = [r for r in os.environ.get("PYTHONWARNINGS", "").split(",") if r]
    if rule not in rules:
        os.environ["PYTHONWARNINGS"] = ",".join([*rules, rule])


def _run_dask(job, payloads, workers: int, address: str | None, collect) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise WmrOcpError(
            "the dask executor needs Dask distributed: pip install -e '.[dask]'"
        ) from None
    with contextlib.ExitStack() as stack:
        if address is None:
            _quiet_resource_tracker()
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
            )
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(address, timeout="20s"))
            except OSError as exc:
                raise WmrOcpError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        futures = [client.submit(job, *p, pure=False) for p in payloads]
        try:
            for fut in as_completed(futures):
                collect(fut.result())
        except BaseException:
            client.cancel(futures)
            # The cluster then stops workers that are mid-solve; Dask says so in WARNING
            # lines ("Worker process still alive after 4.0 seconds, killing") that bury
            # the one line the command prints about what it kept.
            logging.getLogger("distributed").setLevel(logging.ERROR)
            raise
