"""The ``wmr-ocp`` command (its code is the robot's: :mod:`wmr_ocp.hilare.cli`)."""

import sys

from wmr_ocp.hilare.cli import build_parser
from wmr_ocp.hilare.cli import main as run_command

__all__ = ["build_parser", "main"]


def main(argv: list[str] | None = None) -> int:
    """The console script: :func:`wmr_ocp.hilare.cli.main` in a process that ends with
    it (after an interrupt, further signals are only recorded while it ends)."""
    return run_command(argv, process_ends=True)


if __name__ == "__main__":
    sys.exit(main())
