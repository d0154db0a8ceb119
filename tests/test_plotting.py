"""Figures and the animation are written from stored data."""

from __future__ import annotations

from wmr_ocp.hilare.friction import FrictionMap, Patch
from wmr_ocp.hilare.plant import constant, simulate
from wmr_ocp.hilare.plots import animate_run, plot_closed_loop
from wmr_ocp.switched.results.plots import save_figure


def test_closed_loop_figure_and_gif(robot, case1, tmp_path):
    ground = FrictionMap(0.7, 0.6, (Patch("ice", 2.0, 2.5, 0.002, 0.0001),))
    res = simulate(robot, ground, case1.z0, constant("pb", -3.0, 0.0, 0.6))
    df = res.to_frame()
    fig, ax = plot_closed_loop(df, res.events_frame(), ground, title="test")
    assert {"path", "switching", "torque", "speed"} <= set(ax)
    assert save_figure(fig, tmp_path / "f.png").stat().st_size > 10_000
    gif = animate_run(df, tmp_path / "a.gif", ground, L=robot.L)
    assert gif.read_bytes()[:3] == b"GIF"
