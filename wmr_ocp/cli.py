"""The ``wmr-ocp`` command line.

Sub-commands:

* ``simulate``: an open-loop run of the exact hybrid plant under a fixed mode and torques.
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
