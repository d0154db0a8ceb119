"""Interrupts stay interrupts while compiled solvers run.

CasADi's IPOPT and Bonmin, and SCIP, catch SIGINT themselves: a Ctrl-C during a solve
ends the solve with a solver status (``NonIpopt_Exception_Thrown``, ``userinterrupt``),
and without care that status becomes a "failed solve" that a study stores and an MPC
loop falls back from. Worse, with Python's default handler CasADi's IPOPT can lose the
signal altogether and run on.

:func:`install` replaces the SIGINT, SIGTERM and SIGHUP handlers (those not ignored since
the process started, as under ``nohup``) by one that records the signal and raises
:class:`KeyboardInterrupt`. CasADi calls Python's signal check between
iterations, so the handler runs and the solve stops within an iteration. After every
solver call the backends call :func:`check`, which raises :class:`KeyboardInterrupt` if a
signal arrived during the call, whatever the solver returned. The CLI maps that to exit
status 130 and never stores or applies the interrupted solve.

Use::

    with interrupts.solver_call() as call:
        sol = solver(...)
    call.check(status)   # raises KeyboardInterrupt if interrupted during the call
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading

_pending: list[int] = []


SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals that stop a command: Ctrl-C, a kill, and the terminal going away."""


def _handler(signum, frame) -> None:
    _pending.append(signum)
    # Only the first signal raises: a second one (Ctrl-C pressed twice, a SIGTERM after
    # a SIGINT) while the first unwinds would raise inside cleanup code and finalizers
    # ("Exception ignored in ..."); it is recorded, and the first is what stops the work.
    if len(_pending) == 1:
        raise KeyboardInterrupt(signal.Signals(signum).name)


def install() -> dict:
    """Record SIGINT, SIGTERM and SIGHUP and raise KeyboardInterrupt on the first (main
    thread only).

    Returns the previous handlers, for :func:`restore`.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    _pending.clear()
    # A signal the process was started with ignored stays ignored: `nohup` ignores SIGHUP
    # so that a study outlives its terminal, and a shell starts its background jobs with
    # SIGINT ignored so that a Ctrl-C meant for the shell does not reach them.
    previous = {s: h for s in SIGNALS if (h := signal.getsignal(s)) != signal.SIG_IGN}
    for s in previous:
        signal.signal(s, _handler)
    return previous


def restore(previous: dict) -> None:
    """Put back the handlers that :func:`install` replaced."""
    for s, h in previous.items():
        signal.signal(s, h)


PYOMO_LOGGERS = (
    *("pyomo.common.numeric_types", "pyomo.core"),
    *(f"distributed.{name}" for name in ("nanny", "core", "worker", "scheduler", "client")),
    *("distributed.utils", "distributed.comm.tcp", "distributed.process"),
)
"""Loggers that report an exception while an interrupt unwinds: Pyomo's inside
``value()`` (``ERROR: evaluating object as numeric value: ...``), and Dask's while a
local cluster is taken down (``distributed.nanny - ERROR - ... CancelledError``); their
records are dropped then, beside the command's own line."""


def _while_interrupted(record: logging.LogRecord) -> bool:
    """A logging filter: drop the records logged while an interrupt unwinds."""
    return not _pending


@contextlib.contextmanager
def handled(process_ends: bool = False):
    """:func:`install` for the duration of a block (the CLI's commands).

    Parameters
    ----------
    process_ends
        The process ends after the block (the console script): after an interrupt, the
        stop signals are then ignored, not given back to their default handlers, since a
        second signal during the last cleanup (worker pools, Dask, the interpreter's own
        finalization) would kill the process with the default status (143) after it said
        what it kept (130). Ignored, not recorded by a Python handler: the interpreter
        resets Python handlers to the default as it finalizes, but keeps ``SIG_IGN``.
    """
    previous = install()
    quiet = [logging.getLogger(name) for name in PYOMO_LOGGERS]
    for logger in quiet:
        logger.addFilter(_while_interrupted)
    try:
        yield
    finally:
        for logger in quiet:
            logger.removeFilter(_while_interrupted)
        if process_ends and _pending and threading.current_thread() is threading.main_thread():
            for s in previous:
                signal.signal(s, signal.SIG_IGN)
        else:
            restore(previous)
            _pending.clear()  # acted on: a later command in this process starts afresh


def check() -> None:
    """Raise KeyboardInterrupt if a stop signal came in this command and was not acted
    on: for code that catches broad exceptions around a library call (a signal raised
    inside it could come out as another exception)."""
    if _pending:
        raise KeyboardInterrupt(signal.Signals(_pending[0]).name)


INTERRUPT_STATUSES = ("userinterrupt", "user_requested_stop", "interrupted")
"""Solver statuses that mean the solver itself caught an interrupt (SCIP's, IPOPT's)."""


class solver_call:
    """Marks a compiled solver call; :meth:`check` afterwards raises if it was interrupted."""

    def __enter__(self) -> solver_call:
        return self

    def __exit__(self, *exc) -> None:
        return None

    @property
    def interrupted(self) -> bool:
        """Whether a SIGINT or SIGTERM arrived during the call, or before it in this
        command (one whose KeyboardInterrupt was swallowed on its way, for example
        raised inside a callback, is not lost: the next check raises it)."""
        return bool(_pending)

    def check(self, solver_status: str = "") -> None:
        """Raise KeyboardInterrupt if the call was interrupted.

        Parameters
        ----------
        solver_status
            The solver's own status word: SCIP's ``userinterrupt`` means it caught a
            SIGINT that never reached Python.
        """
        if self.interrupted or str(solver_status).lower() in INTERRUPT_STATUSES:
            raise KeyboardInterrupt("interrupted during a solve")
