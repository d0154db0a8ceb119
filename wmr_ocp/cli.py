"""The ``wmr-ocp`` command (its code is the robot's: :mod:`wmr_ocp.hilare.cli`)."""

import contextlib
import logging
import os
import resource
import signal
import sys

# One BLAS thread unless the user chose otherwise, set before CasADi loads its bundled
# OpenBLAS. The NLPs here are small (MUMPS factors sparse matrices of a few thousand
# rows), so more threads do not pay, and a study already runs one solve per core. And
# under an address-space limit (`ulimit -v`, a batch queue's memory cap) a multi-threaded
# OpenBLAS spins for ever retrying its per-thread buffers inside the factorization, deaf
# to SIGTERM; with one thread the same solve finishes (measured: ulimit -v 700000).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


# A study stopped early kills its workers (wmr_ocp.pool), and each worker holds the
# semaphore that Pyomo makes as it is imported (its output-capture lock). Multiprocessing's
# resource tracker, a process of its own, unlinks such semaphores after the command ends,
# which is right, and prints a "leaked semaphore" warning about them after the one-line
# interrupt message, which is noise. A warning filter reaches the tracker only through its
# environment: the tracker is started here, before Pyomo would start it, with the filter
# in its environment only (in the workers' environment it would make each of them import
# the warnings module at its very start, where a Ctrl-C prints a traceback).
def _start_quiet_resource_tracker() -> None:
    from multiprocessing import resource_tracker

    given = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = ",".join(w for w in (given, _TRACKER_QUIET) if w)
    try:
        resource_tracker.ensure_running()
    finally:
        if given is None:
            del os.environ["PYTHONWARNINGS"]
        else:
            os.environ["PYTHONWARNINGS"] = given


_TRACKER_QUIET = "ignore:resource_tracker:UserWarning"

MIN_ADDRESS_SPACE_MIB = 576
"""The smallest address-space limit the command starts under. Measured on the smallest
problem file: CasADi, Pyomo, pandas and their libraries map about 560 MiB before the first
solve; under 488 MiB an import fails, under 400 MiB OpenBLAS spins for ever even with one
thread."""


def _address_space_problem() -> str | None:
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY or soft >= MIN_ADDRESS_SPACE_MIB * 2**20:
        return None
    return (
        f"the address-space limit (ulimit -v) is {soft // 2**20} MiB; wmr-ocp needs at "
        f"least {MIN_ADDRESS_SPACE_MIB} MiB (its solver libraries map about 560 MiB "
        "before the first solve): raise the limit"
    )


@contextlib.contextmanager
def _signals_held():
    """The stop signals recorded as interrupts (:func:`wmr_ocp.interrupts.install`) and
    blocked in the block: one that came meanwhile is raised as it ends, as a
    KeyboardInterrupt, and a second one is recorded, not fatal."""
    from wmr_ocp import interrupts

    previous = interrupts.install()
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, set(interrupts.SIGNALS))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
    # No signal came: the caller's handlers back (the command installs its own; a test
    # or a notebook that calls main() keeps its own afterwards).
    interrupts.restore(previous)


def main(argv: list[str] | None = None) -> int:
    """The console script: :func:`wmr_ocp.hilare.cli.main` in a process that ends with
    it (after an interrupt, further signals are ignored while it ends).

    Called without ``argv`` (the process is the command) after ``solve``, ``run`` or
    ``simulate``, the process ends at once: the interpreter's finalization would free
    every Pyomo and CasADi object of the model one by one (0.3-0.6 s measured on case 1
    at N = 80), and these commands leave nothing open (their files are written
    atomically and closed; no pool or cluster outlives them), unless a profiler or a
    tracer (coverage) watches the process.
    """
    problem = _address_space_problem()
    if problem is not None:
        print(f"wmr-ocp: error: {problem}", file=sys.stderr)
        return 1
    given = sys.argv[1:] if argv is None else argv
    try:
        # The imports take seconds (Pyomo, CasADi, pandas). A Ctrl-C in them is an
        # interrupt like any other, but one raised inside an import can be swallowed by
        # the import machinery ("Exception ignored in ... _get_module_lock"), or leave a
        # library half imported for the cleanup to trip on: the stop signals are held
        # back while they run, and one that came meanwhile is raised as they end.
        with _signals_held():
            _start_quiet_resource_tracker()
            from wmr_ocp.hilare.cli import main as run_command

            if given and not {"-h", "--help", "--version"} & set(given):
                import casadi  # noqa: F401
                import pandas  # noqa: F401
                import pyomo.environ  # noqa: F401
    except KeyboardInterrupt:
        print("wmr-ocp: interrupted; nothing was written", file=sys.stderr)
        # A second Ctrl-C while the process ends is ignored, not the default's death
        # (the interpreter resets Python's handlers as it finalizes, not SIG_IGN).
        from wmr_ocp import interrupts

        for s in interrupts.SIGNALS:
            if signal.getsignal(s) != signal.SIG_IGN:
                signal.signal(s, signal.SIG_IGN)
        return 130
    code = run_command(argv, process_ends=True)
    # Not under a profiler or a coverage tracer: they write their data at the end.
    watched = sys.getprofile() is not None or sys.gettrace() is not None
    if argv is None and not watched and len(sys.argv) > 1 and sys.argv[1] in FAST_EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        logging.shutdown()
        os._exit(code)
    return code


FAST_EXIT = ("solve", "run", "simulate")
"""The commands after which the console script's process ends without finalization."""


def build_parser():
    """The command's argument parser (:func:`wmr_ocp.hilare.cli.build_parser`)."""
    from wmr_ocp.hilare.cli import build_parser as robot_parser

    return robot_parser()


__all__ = ["build_parser", "main"]


if __name__ == "__main__":
    sys.exit(main())
