"""The QP of the real-time step, solved by each of CasADi's QP plugins.

The QPs are those of case 1's real-time loop (N = 80, a straight-line first plan, 20
steps of the ``rti`` policy with measured delay): each step's condensed QP (the stages of
the stage-ordered NLP with the midpoint copies condensed out, nx = 8 and nu = 8 per stage,
:class:`~wmr_ocp.switched.backends.condensing.CondensedQp`), taken as the loop gave it to
HPIPM. Each plugin solves all of them; printed: median and largest time, failures, the
largest distance of its solution from HPIPM's at residual limits of 1e-11, and the
iterations. This is the measurement behind the ``rti`` policy's QP solver and preset
(:data:`~wmr_ocp.switched.loop.policies.RTI_QP`); benchmarks/README.md has the figures.

Run: python benchmarks/bench_qp.py [--steps 20] [--all]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np

from wmr_ocp import load_scenario
from wmr_ocp.hilare.controller import build_wmr_model
from wmr_ocp.hilare.mpc import ExactPlant
from wmr_ocp.switched.backends import qp_forms, solver_config
from wmr_ocp.switched.backends.output import captured_output
from wmr_ocp.switched.loop import ClosedLoop, make_policy

ROOT = Path(__file__).resolve().parents[1]


def captured_qps(steps: int) -> tuple[list[dict], ca.Sparsity, ca.Sparsity, tuple]:
    """The condensed QPs of ``steps`` real-time steps of case 1 (HPIPM's inputs)."""
    sc = load_scenario(ROOT / "models/case1.toml")
    policy = make_policy("rti", solver_config("ipopt", warm_start=True, local_files=False))
    m = build_wmr_model(sc)
    loop = ClosedLoop(m, ExactPlant(sc), policy, start="linear", delay="measured")
    loop.step()
    qps, plain = [], qp_forms._Conic.__call__

    def keep(self, **kw):
        qps.append({k: np.array(v, dtype=float) for k, v in kw.items()})
        return plain(self, **kw)

    qp_forms._Conic.__call__ = keep
    try:
        for _ in range(steps):
            loop.step()
    finally:
        qp_forms._Conic.__call__ = plain
    qp = policy.step_backend._entry(m).solver.qp
    H, A = qp.conic.fun.sparsity_in("h"), qp.conic.fun.sparsity_in("a")
    for kw in qps:
        kw["h"], kw["a"] = ca.DM(H, kw["h"]), ca.DM(A, kw["a"])
    return qps, H, A, qp.layout


def residuals(t: float) -> dict:
    return {k: t for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")}


def plugins(layout, slow: bool) -> dict[str, tuple[str, dict]]:
    N, nx, nu, ng = layout
    stages = {"N": N, "nx": nx, "nu": nu, "ng": ng}
    out = {}
    for mode in ("robust", "balance", "speed", "speed_abs"):
        hp = {"mode": mode, "iter_max": 100} | residuals(1e-6)
        out[f"hpipm {mode} 1e-6"] = ("hpipm", stages | {"hpipm": hp, "inf": 1e5})
    fatrop = {"structure_detection": "manual", "fatrop": {"print_level": 0}}
    out["fatrop"] = ("fatrop", stages | fatrop | {"print_problem": False})
    osqp = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 10000}
    out["osqp 1e-6"] = ("osqp", {"osqp": osqp | {"polish": False}})
    out["piqp"] = ("piqp", {"piqp": {"verbose": False}})
    out["qrqp"] = ("qrqp", {"print_iter": False, "print_header": False, "max_iter": 2000})
    if slow:  # seconds per QP here
        out["proxqp"] = ("proxqp", {"proxqp": {"eps_abs": 1e-6}})
        out["daqp"] = ("daqp", {})
        out["highs"] = ("highs", {"highs": {"output_flag": False}})
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--all", action="store_true", help="also proxqp, daqp and highs (slow)")
    a = ap.parse_args()
    qps, H, A, layout = captured_qps(a.steps)
    N, nx, nu, ng = layout
    ref_opts = {"N": N, "nx": nx, "nu": nu, "ng": ng, "inf": 1e5, "error_on_fail": False}
    ref_opts["hpipm"] = {"mode": "robust", "iter_max": 1000} | residuals(1e-10)
    ref = ca.conic("ref", "hpipm", {"h": H, "a": A}, ref_opts)
    # Where HPIPM does not meet 1e-10, PIQP at 1e-10 is the reference.
    piqp_opts = {"piqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10}}
    piqp = ca.conic("ref2", "piqp", {"h": H, "a": A}, piqp_opts | {"error_on_fail": False})
    refs, by_piqp = [], 0
    for kw in qps:
        with captured_output():
            x = ref(**kw)["x"]
            if ref.stats()["return_status"] != 0:
                x, by_piqp = piqp(**kw)["x"], by_piqp + 1
        refs.append(np.array(x).ravel())
    print(f"references: HPIPM at 1e-10, PIQP at 1e-10 for {by_piqp} of them")
    print(f"{len(qps)} QPs of {H.size1()} unknowns; load {os.getloadavg()}")
    for name, (plugin, opts) in plugins(layout, a.all).items():
        opts = opts | {"error_on_fail": False}
        solver = ca.conic(name.split()[0], plugin, {"h": H, "a": A}, opts)
        times, errs, iters, fails = [], [], [], 0
        for kw, r in zip(qps, refs, strict=True):
            with captured_output():  # Fatrop and PIQP print whatever they are told
                t0 = time.perf_counter()
                out = solver(**kw)
                times.append(time.perf_counter() - t0)
            st = solver.stats()
            fails += not (st.get("success") and (plugin != "hpipm" or st["return_status"] == 0))
            iters.append(st.get("iter_count", -1))
            errs.append(float(np.abs(np.array(out["x"]).ravel() - r).max()))
        print(
            f"  {name:20s} median {1e3 * np.median(times):7.1f} ms  max {1e3 * max(times):7.1f} "
            f"ms  failed {fails}/{len(qps)}  max |x - x_ref| {max(errs):.1e}  iterations "
            f"{min(iters)}-{max(iters)}",
            flush=True,
        )
    print(f"load {os.getloadavg()}")


if __name__ == "__main__":
    main()
