"""``python -m wmr_ocp``: the ``wmr-ocp`` command."""

import sys

from wmr_ocp.cli import main

if __name__ == "__main__":
    sys.exit(main())
