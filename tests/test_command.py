"""The command line as a user expects it: ``--version`` and ``python -m wmr_ocp``."""

from __future__ import annotations

import subprocess
import sys

import wmr_ocp


def test_version_and_module_entry_point():
    out = subprocess.run(
        [sys.executable, "-m", "wmr_ocp", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and out.stdout.strip() == f"wmr-ocp {wmr_ocp.__version__}"
    helped = subprocess.run(
        [sys.executable, "-m", "wmr_ocp", "--help"], capture_output=True, text=True
    )
    assert helped.returncode == 0 and "{simulate,solve,run,study}" in helped.stdout
