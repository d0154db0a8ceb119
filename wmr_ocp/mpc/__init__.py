"""Hybrid MPC in closed loop against the exact plant."""

from .loop import MPCRun, run_mpc

__all__ = ["MPCRun", "run_mpc"]
