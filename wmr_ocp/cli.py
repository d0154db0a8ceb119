"""The ``wmr-ocp`` command (its code is the robot's: :mod:`wmr_ocp.hilare.cli`)."""

import os
import sys

# One BLAS thread unless the user chose otherwise, set before CasADi loads its bundled
# OpenBLAS. The NLPs here are small (MUMPS factors sparse matrices of a few thousand
# rows), so more threads do not pay, and a study already runs one solve per core. And
# under an address-space limit (`ulimit -v`, a batch queue's memory cap) a multi-threaded
# OpenBLAS spins for ever retrying its per-thread buffers inside the factorization, deaf
# to SIGTERM; with one thread the same solve finishes (measured: ulimit -v 700000).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from wmr_ocp.hilare.cli import build_parser
from wmr_ocp.hilare.cli import main as run_command

__all__ = ["build_parser", "main"]


def main(argv: list[str] | None = None) -> int:
    """The console script: :func:`wmr_ocp.hilare.cli.main` in a process that ends with
    it (after an interrupt, further signals are ignored while it ends)."""
    return run_command(argv, process_ends=True)


if __name__ == "__main__":
    sys.exit(main())
