"""The ``wmr-ocp`` command (its code is the robot's: :mod:`wmr_ocp.hilare.cli`)."""

import sys

from wmr_ocp import interrupts
from wmr_ocp.hilare.cli import build_parser
from wmr_ocp.hilare.cli import main as run_command

__all__ = ["build_parser", "main"]


def main(argv: list[str] | None = None) -> int:
    """The console script: :func:`wmr_ocp.hilare.cli.main`, and after an interrupt only
    recording further signals while the process ends (a second Ctrl-C during the last
    cleanup would otherwise end it with the default handler's status, not 130)."""
    code = run_command(argv)
    if code == 130:
        interrupts.ignore_further()
    return code


if __name__ == "__main__":
    sys.exit(main())
