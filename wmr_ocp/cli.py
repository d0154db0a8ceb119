"""The ``wmr-ocp`` command line.

Sub-commands:

* ``simulate``: an open-loop run of the exact hybrid plant under a fixed mode and torques;
* ``solve``: the open-loop embedded problem (ESOCP) of a scenario, on a chosen solver.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .config import MODES, load_scenario
from .errors import WmrOcpError


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .plant import PlantOptions, constant, simulate
    from .plotting import plot_simulation, save_figure

    sc = load_scenario(args.scenario)
    duration = sc.T if args.duration is None else args.duration
    if not duration > 0:
        raise WmrOcpError(f"--duration must be > 0, got {duration}")
    if not args.sample_dt > 0 or args.sample_dt > 0.01:
        raise WmrOcpError(f"--sample-dt must be in (0, 0.01] s, got {args.sample_dt}")
    out = Path(args.out or f"out/{sc.name}-simulate")
    t0 = time.perf_counter()
    res = simulate(
        sc.robot,
        sc.plant_friction,
        sc.z0,
        constant(args.mode, args.u1, args.u2, duration),
        PlantOptions(sample_dt=args.sample_dt),
    )
    wall = time.perf_counter() - t0
    res.save(out)
    summary = json.loads((out / "summary.json").read_text())
    summary |= {
        "scenario": sc.name,
        "mode": args.mode,
        "u1": args.u1,
        "u2": args.u2,
        "duration": duration,
        "wall_time_s": wall,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_plot:
        fig, _ = plot_simulation(
            res.to_frame(),
            res.events_frame(),
            sc.plant_friction,
            title=f"{sc.name}: open loop, mode {args.mode}, u = ({args.u1:g}, {args.u2:g}) N m",
        )
        save_figure(fig, out / "simulation.png")
    print(f"simulated {duration:g} s of {sc.name} in {wall:.3f} s wall; wrote {out}/")
    for e in res.events:
        print(f"  t = {e.t:9.6f} s  wheel {e.wheel}: {e.from_} -> {e.to}")
    for e in res.surface_events:
        print(f"  t = {e.t:9.6f} s  surface: {e.from_} -> {e.to}")
    led = res.energy
    print(
        f"  energy spent {sum(led.spent):.4g} J, recovered {sum(led.recovered):.4g} J, "
        f"friction loss {led.friction_loss:.4g} J (balance residual {led.residual:.2e} J)"
    )
    return 0


def _cmd_solve(args: argparse.Namespace) -> int:
    from .config import SCHEMES
    from .ocp.solve import solve_esocp
    from .plotting import plot_plan, save_figure
    from .solvers import solver_config
    from .wmr_model import build_wmr_model, metrics, solution_table

    sc = load_scenario(args.scenario)
    if args.N is not None and args.N < 1:
        raise WmrOcpError(f"--N must be an integer >= 1, got {args.N}")
    if args.scheme is not None and args.scheme not in SCHEMES:
        raise WmrOcpError(f"--scheme {args.scheme!r} is unknown; allowed: {', '.join(SCHEMES)}")
    cfg = solver_config(args.solver)
    formulation = args.formulation or sc.formulation
    out = Path(args.out or f"out/{sc.name}-solve")
    t0 = time.perf_counter()
    m = build_wmr_model(sc, N=args.N, scheme=args.scheme)
    build_s = time.perf_counter() - t0
    backend = cfg.backend()

    def stage(k, c4, res):
        label = "hard constraints" if c4 is None else f"penalty stage {k + 1}, c4 = {c4:g}"
        print(
            f"  {label}: {res.status} ({res.normalized}), objective {res.objective:.6g}, "
            f"{res.iterations} iterations, {res.wall_time_s:.2f} s"
        )

    print(f"solving {sc.name} (N = {m.N}, {m.scheme}, {formulation}) with {cfg.name} ...")
    res, stages = solve_esocp(m, backend, formulation, sc.c4, on_stage=stage)
    res.metrics = metrics(m)
    out.mkdir(parents=True, exist_ok=True)
    summary = res.to_dict() | {
        "scenario": sc.name,
        "N": m.N,
        "scheme": m.scheme,
        "formulation": formulation,
        "build_s": build_s,
        "wall_time_s": res.wall_time_s,
        "stages": [s.to_dict() for s in stages],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    df = solution_table(m, sc)
    df.to_csv(out / "solution.csv", index=False, float_format="%.10g")
    if not args.no_plot:
        fig, _ = plot_plan(
            df,
            sc.controller.friction,
            title=f"{sc.name}: planned ESOCP solution ({cfg.name}, {formulation}, "
            f"N = {m.N}, {m.scheme}); J = {res.objective:.5g}",
        )
        save_figure(fig, out / "plan.png")
    print(
        f"{res.status}: objective {res.objective:.6g}, terminal error "
        f"{res.metrics['terminal_error']:.4f}, max defect {res.metrics['max_defect']:.2e}, "
        f"bang-bang share {res.metrics['bang_bang_fraction']:.3f}, {res.wall_time_s:.2f} s; "
        f"wrote {out}/"
    )
    return 0 if res.success else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wmr-ocp``."""
    parser = argparse.ArgumentParser(
        prog="wmr-ocp",
        description="Hybrid optimal control of the Hilare robot by embedding (Pyomo DAE).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="open-loop run of the exact hybrid plant")
    sim.add_argument("scenario", help="scenario file, e.g. models/case1.toml")
    sim.add_argument("--mode", choices=MODES, default="pp", help="controlled mode (default pp)")
    sim.add_argument(
        "--u1", type=float, default=0.0, help="torque of wheel 1 when it propels [N m]"
    )
    sim.add_argument(
        "--u2", type=float, default=0.0, help="torque of wheel 2 when it propels [N m]"
    )
    sim.add_argument(
        "--duration", type=float, default=None, help="seconds (default: the scenario's T)"
    )
    sim.add_argument("--sample-dt", type=float, default=0.01, help="sample spacing [s] (<= 0.01)")
    sim.add_argument("--out", default=None, help="output folder (default out/<scenario>-simulate)")
    sim.add_argument("--no-plot", action="store_true", help="skip the figure")
    sim.set_defaults(func=_cmd_simulate)

    sol = sub.add_parser("solve", help="solve the open-loop embedded problem (ESOCP)")
    sol.add_argument("scenario", help="scenario file, e.g. models/case1.toml")
    sol.add_argument(
        "--solver",
        default="ipopt",
        help="registry name (ipopt, bonmin, pounce) or a solvers_cfg/*.toml file",
    )
    sol.add_argument(
        "--formulation",
        choices=("hard", "penalty"),
        default=None,
        help="state equations as constraints or penalty continuation (default: the scenario's)",
    )
    sol.add_argument("--scheme", default=None, help="discretization scheme (default: scenario's)")
    sol.add_argument(
        "--N", type=int, default=None, help="number of intervals (default: scenario's)"
    )
    sol.add_argument("--out", default=None, help="output folder (default out/<scenario>-solve)")
    sol.add_argument("--no-plot", action="store_true", help="skip the figure")
    sol.set_defaults(func=_cmd_solve)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wmr-ocp`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except WmrOcpError as exc:
        print(f"wmr-ocp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wmr-ocp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
