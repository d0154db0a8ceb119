"""The ``wmr-ocp`` command (its code is the robot's: :mod:`wmr_ocp.hilare.cli`)."""

import logging
import os
import sys

from wmr_ocp.hilare.cli import build_parser
from wmr_ocp.hilare.cli import main as run_command

__all__ = ["build_parser", "main"]


def main(argv: list[str] | None = None) -> int:
    """The console script: :func:`wmr_ocp.hilare.cli.main` in a process that ends with
    it (after an interrupt, further signals are only recorded while it ends).

    Called without ``argv`` (the process is the command) after ``solve``, ``run`` or
    ``simulate``, the process ends at once: the interpreter's finalization would free
    every Pyomo and CasADi object of the model one by one (0.3-0.6 s measured on case 1
    at N = 80), and these commands leave nothing open (their files are written
    atomically and closed; no pool or cluster outlives them).
    """
    code = run_command(argv, process_ends=True)
    if argv is None and len(sys.argv) > 1 and sys.argv[1] in FAST_EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        logging.shutdown()
        os._exit(code)
    return code


FAST_EXIT = ("solve", "run", "simulate")
"""The commands after which the console script's process ends without finalization."""


if __name__ == "__main__":
    sys.exit(main())
