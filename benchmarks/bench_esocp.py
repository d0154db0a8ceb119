"""Speed of the ESOCP solve: the Pyomo DAE declaration through the solver layer, against
the same discretized NLP written by hand in CasADi + IPOPT.

Case 1, N = 80, midpoint rule (32), hard state equations. The reference builds the NLP
directly in CasADi (``z_j`` and the per-interval controls as variables, the state at the
midpoint ``(z_{j-1} + z_j)/2``), the project builds the Pyomo model, translates it (or reads
the translation from the disk cache) and compiles the same ``nlpsol``.

It prints, in one run:

1. **time per IPOPT iteration**, project over reference, from the same cold start (the
   straight line): medians of alternating runs (target <= 1.05). Each run ends at its own
   local optimum, so the totals of these runs are not comparable; the time of one
   iteration is;
2. **total time**, project (model build + translation + compile + solve) over reference
   (graph + ``nlpsol`` + solve), both **started from the same point** (a local optimum with
   1 % seeded noise on every state, weight and torque) and reaching the same optimum
   (target <= 1.0; the
   objectives must match to 1e-6, and it says when they do not), with the translation
   cache cold and warm;
3. the translation time alone for N = 80, 160, 320 (it should grow linearly);
4. every scheme and the penalty formulation: translation, compile and the time per
   iteration.

What the time per iteration was made of (found with the counts this script prints with
``--counts``): the Pyomo expressions repeat subexpressions (every vector-field entry of
every mode was its own tree, so sin(theta), the friction laws' square roots ... appeared
many times), and the translation had 28,550 operations in f and g, 125,717 in the
Jacobian and 223,886 in the Hessian of the Lagrangian, against 22,364 / 110,911 / 153,978
for the hand-written NLP: 1.45 times the Hessian's work. The Jacobian and Hessian have
the same nonzeros (8,488 and 8,099), so the linear algebra is the same. Common
subexpressions merged (first by ``ca.cse`` on the translated f and g, now by the
translation itself, below) and one vector-field call per mode and time point in the
builder bring the translation to 17,511 / 82,678 / 116,248, below the hand-written NLP
(which has no CSE). A JIT-compiled NLP (CasADi's
``jit`` with gcc -O1) took 42 s to compile and saved 6 % per iteration: the iteration is
mostly IPOPT's and MUMPS's own linear algebra, so JIT is not worth it here.

What the cold total was made of: the translation, 0.56 / 1.32 / 2.81 s for N = 80 / 160
/ 320, when the rest of the project's total was below the reference's. Profiled, it was
one SWIG call per Pyomo node to build CasADi SX node by node (10-20 us each, argument
conversion: about 0.3 s at N = 80) and ``ca.cse`` on the result (0.04-0.08 s). The
translation now (:mod:`wmr_ocp.switched.backends.exprdag`) walks the expressions in pure
Python into one hash-consed graph (equal subexpressions are one node, so ``ca.cse`` is
not needed) and builds it in CasADi with one elementwise call per level and operation
of that graph (about 130 calls, whatever N: CasADi makes the N copies of the structure
in C++). Measured in one run, old against new: 0.59 / 1.45 / 2.95 s against 0.09 / 0.20
/ 0.42 s for N = 80 / 160 / 320, the same f and g bit for bit (values and Jacobian at a
random point), the same 17,511 operations in f and g at N = 80 and the same time per
IPOPT iteration (3.04 against 3.00 ms, 581 iterations both). Of the 0.09 s, about 0.05 s
is the walk (half of it Pyomo's own traversal), 0.02 s the CasADi calls. Templates (one
``ca.Function`` per structure of an expression, mapped over its instances) were not
needed: the per-level calls give the same one-call-for-N-copies effect without cutting
the model into expressions first. The disk cache still saves the rest of it (a read
takes about 0.03 s). With it, the total from the same start went from 1.36-1.62 times
the reference's to 0.87 with a cold cache (0.84 warm; --repeat 3), the same iterations
and objectives in every scheme.

Run: python benchmarks/bench_esocp.py [--counts] [--repeat K]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from wmr_ocp import load_scenario
from wmr_ocp.hilare import equations as hilare
from wmr_ocp.hilare.config import MODES
from wmr_ocp.hilare.controller import build_wmr_model
from wmr_ocp.switched.backends import solver_config, translate
from wmr_ocp.switched.model.discretize import discretization
from wmr_ocp.switched.model.points import interpolate_solution
from wmr_ocp.switched.solving.continuation import solve_formulation

ROOT = Path(__file__).resolve().parents[1]
IPOPT = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 3000}


def reference_nlp(sc, N: int) -> tuple[dict, dict]:
    """The hand-written midpoint NLP; returns (nlp, bounds)."""
    p, c, ctl = sc.robot, sc.cost, sc.controller
    h = sc.T / N
    Z = ca.SX.sym("Z", 8, N + 1)
    A = ca.SX.sym("A", 4, N)
    U1 = ca.SX.sym("U1", 2, N)  # u1 of pp, pb
    U2 = ca.SX.sym("U2", 2, N)  # u2 of pp, bp
    g, J = [Z[:, 0]], 0
    sq = dict(sqrt=ca.sqrt)
    for j in range(N):
        zm = 0.5 * (Z[:, j] + Z[:, j + 1])
        z = [zm[i] for i in range(8)]
        s = hilare.slip_velocities(z, p)
        mu = ctl.friction.mu_d
        F = (
            *hilare.smooth_coulomb_force(s[0], s[1], mu, p.N_load, ctl.friction_eps, **sq),
            *hilare.smooth_coulomb_force(s[2], s[3], mu, p.N_load, ctl.friction_eps, **sq),
        )
        b1 = hilare.smooth_brake_torque(z[6], p, ctl.brake_eps, **sq)
        b2 = hilare.smooth_brake_torque(z[7], p, ctl.brake_eps, **sq)
        torques = {
            "pp": (U1[0, j], U2[0, j]),
            "pb": (U1[1, j], b2),
            "bp": (b1, U2[1, j]),
            "bb": (b1, b2),
        }
        rhs = 0
        run = c.c3 * (s[0] ** 2 + s[1] ** 2 + s[2] ** 2 + s[3] ** 2)
        for k, mode in enumerate(MODES):
            f = hilare.state_derivative(z, torques[mode], F, p, sin=ca.sin, cos=ca.cos)
            rhs = rhs + A[k, j] * ca.vertcat(*f)
        run += A[0, j] * (c.c1 * U1[0, j] ** 2 + c.c2 * U2[0, j] ** 2)
        run += A[1, j] * c.c1 * U1[1, j] ** 2 + A[2, j] * c.c2 * U2[1, j] ** 2
        J += h * run
        g += [Z[:, j + 1] - Z[:, j] - h * rhs, ca.sum1(A[:, j])]
    J += c.c0 * ca.sumsqr(Z[:, N] - ca.DM(sc.z_f))
    x = ca.vertcat(ca.vec(Z), ca.vec(A), ca.vec(U1), ca.vec(U2))
    lbg = np.concatenate([np.array(sc.z0)] + [np.r_[np.zeros(8), 1.0] for _ in range(N)])
    inf = np.inf
    lbx = np.concatenate([np.full(8 * (N + 1), -inf), np.zeros(4 * N), np.full(4 * N, -p.u_max)])
    ubx = np.concatenate([np.full(8 * (N + 1), inf), np.ones(4 * N), np.full(4 * N, p.u_max)])
    tt = np.linspace(0, 1, N + 1)
    z_line = np.outer(np.array(sc.z0), 1 - tt) + np.outer(np.array(sc.z_f), tt)
    x0 = np.concatenate([z_line.T.ravel(), np.full(4 * N, 0.25), np.zeros(4 * N)])
    nlp = {"x": x, "f": J, "g": ca.vertcat(*g)}
    return nlp, {"x0": x0, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": lbg}


def reference_point(m) -> np.ndarray:
    """The Pyomo model's point in the reference's variable order."""
    import pyomo.environ as pyo

    Z = [pyo.value(m.z[s, t]) for t in m.t for s in m.S]
    cols = discretization(m).first_points
    A = [pyo.value(m.alpha[k, t]) for t in cols for k in MODES]
    U1 = [pyo.value(m.u[k, "u1", t]) for t in cols for k in ("pp", "pb")]
    U2 = [pyo.value(m.u[k, "u2", t]) for t in cols for k in ("pp", "bp")]
    return np.array(Z + A + U1 + U2)


def run_reference(sc, N: int, x0=None) -> dict:
    t0 = time.perf_counter()
    nlp, args = reference_nlp(sc, N)
    t1 = time.perf_counter()
    solver = ca.nlpsol("ref", "ipopt", nlp, {"ipopt": IPOPT, "print_time": False})
    t2 = time.perf_counter()
    if x0 is not None:
        args = args | {"x0": x0}
    sol = solver(**args)
    t3 = time.perf_counter()
    st = solver.stats()
    return {
        "J": float(sol["f"]),
        "iterations": st["iter_count"],
        "status": st["return_status"],
        "graph": t1 - t0,
        "compile": t2 - t1,
        "solve": t3 - t2,
        "total": t3 - t0,
    }


def run_project(sc, N: int, start_from=None, scheme="midpoint", formulation="hard") -> dict:
    t0 = time.perf_counter()
    m = build_wmr_model(sc, N=N, scheme=scheme)
    if start_from is not None:
        interpolate_solution(start_from, m)
    t1 = time.perf_counter()
    res, _ = solve_formulation(
        m, solver_config("ipopt", IPOPT, local_files=False).backend(), formulation, sc.c4
    )
    t2 = time.perf_counter()
    return {
        "J": res.objective,
        "iterations": res.iterations,
        "status": res.status,
        "build": t1 - t0,
        "translate": res.translate_s,
        "compile": res.compile_s,
        "solve": res.solve_s,
        "total": t2 - t0,
        "model": m,
    }


def counts(sc, N: int) -> None:
    """Operations of f, g, the Jacobian and the Hessian of the Lagrangian, both NLPs."""

    def show(name, x, p, f, g):
        lam = ca.SX.sym("lam", g.numel())
        H = ca.triu(ca.hessian(f + ca.dot(lam, g), x)[0])
        Jg = ca.jacobian(g, x)
        ops = [
            ca.Function("a", [x, p], [f, g]).n_instructions(),
            ca.Function("b", [x, p], [Jg]).n_instructions(),
            ca.Function("c", [x, p, lam], [H]).n_instructions(),
        ]
        print(
            f"  {name}: f,g {ops[0]} ops; Jacobian {Jg.nnz()} nonzeros, {ops[1]} ops; "
            f"Hessian {H.nnz()} nonzeros, {ops[2]} ops"
        )

    tr = translate(build_wmr_model(sc, N=N))
    show("translation", tr.x, tr.p, tr.f, tr.g)
    nlp, _ = reference_nlp(sc, N)
    show("hand-written", nlp["x"], ca.SX(0, 1), nlp["f"], nlp["g"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--counts", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--N", type=int, default=80)
    a = ap.parse_args()
    N = a.N
    sc = load_scenario(ROOT / "models/case1.toml")
    os.environ["WMR_OCP_CACHE"] = "off"  # the cache has its own part below
    print(f"case 1, N = {N}, midpoint, hard state equations")
    if a.counts:
        counts(sc, N)

    # 1. Time per iteration, cold from the same straight line, alternating runs.
    per_p, per_r = [], []
    for _ in range(a.repeat):
        p = run_project(sc, N)
        r = run_reference(sc, N)
        per_p.append(p["solve"] / p["iterations"])
        per_r.append(r["solve"] / r["iterations"])
        print(
            f"  cold: project {p['iterations']} it, {1e3 * per_p[-1]:.2f} ms/it, J = "
            f"{p['J']:.6g}; reference {r['iterations']} it, {1e3 * per_r[-1]:.2f} ms/it, "
            f"J = {r['J']:.6g}"
        )
    ratio_it = statistics.median(per_p) / statistics.median(per_r)
    print(f"1. time per IPOPT iteration, project / reference: {ratio_it:.3f} (target <= 1.05)")

    # 2. Totals from the same start, next to a local optimum (the penalty-globalized
    # solution with 1 % noise, seeded), so that both converge to that optimum.
    coarse = build_wmr_model(sc, N=N)
    ipopt = solver_config("ipopt", IPOPT, local_files=False).backend()
    solve_formulation(coarse, ipopt, "penalty", sc.c4)
    solve_formulation(coarse, ipopt, "hard")
    rng = np.random.default_rng(0)
    for v in list(coarse.z.values()) + list(coarse.u.values()) + list(coarse.alpha.values()):
        if v.value is not None:
            x = v.value * (1 + 0.01 * rng.standard_normal()) + 0.001 * rng.standard_normal()
            lo = -np.inf if v.lb is None else v.lb
            hi = np.inf if v.ub is None else v.ub
            v.set_value(float(np.clip(x, lo, hi)), skip_validation=True)
    x_start = reference_point(coarse)
    with tempfile.TemporaryDirectory() as cache:
        for label, env in (("cold cache", cache), ("warm cache", cache)):
            os.environ["WMR_OCP_CACHE"] = env
            tot_p, tot_r = [], []
            for _ in range(a.repeat):
                p = run_project(sc, N, start_from=coarse)
                r = run_reference(sc, N, x0=x_start)
                tot_p.append(p["total"])
                tot_r.append(r["total"])
                if label == "cold cache":
                    break  # after the first run the cache is warm
            same = abs(p["J"] - r["J"]) <= 1e-6 * abs(r["J"])
            print(
                f"2. same start, {label}: project {statistics.median(tot_p):.2f} s (build "
                f"{p['build']:.2f}, translate {p['translate']:.2f}, compile {p['compile']:.2f}, "
                f"solve {p['solve']:.2f}; {p['iterations']} it, J = {p['J']:.8g}); reference "
                f"{statistics.median(tot_r):.2f} s (graph {r['graph']:.2f}, nlpsol "
                f"{r['compile']:.2f}, solve {r['solve']:.2f}; {r['iterations']} it, J = "
                f"{r['J']:.8g}); ratio {statistics.median(tot_p) / statistics.median(tot_r):.3f} "
                f"(target <= 1.0); objectives {'match to 1e-6' if same else 'DIFFER'}"
            )
    os.environ["WMR_OCP_CACHE"] = "off"

    # 3. Translation time alone.
    times = {}
    for n in (80, 160, 320):
        m = build_wmr_model(sc, N=n)
        t0 = time.perf_counter()
        translate(m)
        times[n] = time.perf_counter() - t0
    print(
        "3. translation alone: "
        + ", ".join(
            f"N = {n}: {t:.2f} s ({1e3 * t / n:.1f} ms per interval)" for n, t in times.items()
        )
    )

    # 4. Every scheme, and the penalty formulation.
    print("4. schemes and formulations (cold, straight-line start):")
    for scheme, form in [
        ("midpoint", "penalty"),
        ("backward_euler", "hard"),
        ("radau1", "hard"),
        ("radau2", "hard"),
        ("radau3", "hard"),
        ("legendre1", "hard"),
    ]:
        p = run_project(sc, N, scheme=scheme, formulation=form)
        print(
            f"   {scheme:14s} {form:7s}: build {p['build']:.2f} s, translate {p['translate']:.2f}"
            f" s, compile {p['compile']:.2f} s, solve {p['solve']:.2f} s, {p['iterations']} it "
            f"({1e3 * p['solve'] / max(1, p['iterations']):.2f} ms/it), J = {p['J']:.6g}, "
            f"{p['status']}"
        )


if __name__ == "__main__":
    main()
