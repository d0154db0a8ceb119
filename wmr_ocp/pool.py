"""A local process pool whose workers never outlive the process that started them.

Used by the study runner and by parallel multistarts. Workers are started by *spawn*
(each has its own fresh solvers) and

* die with their parent: on Linux the kernel sends them SIGKILL when the parent dies
  (``prctl(PR_SET_PDEATHSIG)``), and on every system a watcher thread ends a worker
  whose parent is gone (its parent process id changes), so a ``kill -9`` of the main
  process leaves no worker behind;
* ignore SIGINT (they start with it blocked, so a Ctrl-C that reaches the whole process
  group during their imports prints nothing), and treat SIGTERM as an interrupt
  (:mod:`wmr_ocp.interrupts`), so that neither turns into a "failed" result in a worker;
  a Ctrl-C stops the parent, which kills them;
* are killed at once when the parent stops early (an interrupt, or an error): their
  unfinished runs are lost, which is right, since nothing unfinished is ever stored.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from wmr_ocp import interrupts

PARENT_POLL_S = 0.5
"""How often a worker's watcher thread looks for its parent."""


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
            if os.getppid() != parent:  # the parent died before prctl took effect
                os._exit(1)

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def worker_init(parent: int) -> None:
    """Initializer of every pool worker (see the module's text)."""
    _die_with_parent(parent)
    # The worker was started with SIGINT blocked (:func:`_sigint_blocked`): it now
    # ignores it, which drops a Ctrl-C that came while it imported, and keeps ignoring
    # it (interrupts.install keeps an ignored signal ignored). A Ctrl-C stops the parent,
    # which kills its workers; SIGTERM still stops a worker as an interrupt.
    if hasattr(signal, "pthread_sigmask"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    interrupts.install()


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while a worker is started: the worker inherits the
    mask, so that a Ctrl-C during its start (its imports take seconds) cannot print a
    traceback from it; one that comes meanwhile reaches this process afterwards."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not (
        threading.main_thread()
    ):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class _Pool(ProcessPoolExecutor):
    """A spawn pool whose workers start with SIGINT blocked (they are started as work is
    submitted)."""

    def submit(self, fn, /, *args, **kwargs):
        with _sigint_blocked():
            return super().submit(fn, *args, **kwargs)


@contextlib.contextmanager
def process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A spawn process pool of ``workers`` processes; on any exception or interrupt in
    the block its workers are killed and the exception goes on."""
    pool = _Pool(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=worker_init,
        initargs=(os.getpid(),),
    )
    try:
        yield pool
    except BaseException:
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.kill()
        # Killed first, then waited for: the pool's manager thread sees its workers gone
        # and ends. Without the wait, the interpreter's exit wakes that thread through a
        # pipe already closed ("Exception ignored ... Bad file descriptor").
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.join(timeout=5)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
