"""Figures a paper can use (issue 29, item 8): PDF and SVG by ``--format``, the robot's
torque and wheel speed on their own axes under a legend of the mode bands, no text below
9 pt, and a problem file's controls drawn only where their mode is applied.

Real commands at small sizes; each figure is caught on its way to ``save_figure`` and
inspected as a Matplotlib Figure."""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd
import pytest
from matplotlib.text import Text

from wmr_ocp.cli import main
from wmr_ocp.hilare.cli_args import build_parser
from wmr_ocp.hilare.study.report import REPORT_FILES, report_files
from wmr_ocp.switched.results import plots

from .conftest import MODELS

GEARS = """
from wmr_ocp.switched import Mode, SwitchedOCP


def problem():
    return SwitchedOCP(
        states=("x", "v"),
        modes=(
            Mode("gear1", {"u": (-1.0, 1.0)}),
            Mode("gear2", {"u": (-1.0, 1.0)}),
            Mode("brake"),
        ),
        vector_field=lambda m, k, t, z, u: [
            z["v"],
            u["u"] if k == "gear1" else (2 * u["u"] if k == "gear2" else -z["v"]),
        ],
        running_cost=lambda m, k, t, z, u: (
            u["u"] ** 2 if k == "gear1" else (2 * u["u"] ** 2 if k == "gear2" else 0.0)
        ),
        z0=(0.0, 0.0),
        T=3.0,
        target=(1.0, 0.0),
        terminal_weight=100.0,
    )


META = {"name": "gears", "N": 12, "time": "seconds"}
"""


@pytest.fixture
def saved(monkeypatch):
    """The figures the commands save, in order (the file is still written)."""
    figures = []
    original = plots.save_figure

    def keep(fig, path, *args, **kwargs):
        figures.append(fig)
        return original(fig, path, *args, **kwargs)

    monkeypatch.setattr(plots, "save_figure", keep)
    monkeypatch.setattr("wmr_ocp.switched.files.commands.save_figure", keep)
    return figures


@pytest.fixture
def gears(tmp_path):
    path = tmp_path / "gears.py"
    path.write_text(textwrap.dedent(GEARS))
    return path


def small_texts(fig, size: float = 9.0) -> list[tuple[str, float]]:
    """The visible texts of ``fig`` below ``size`` points, after a full draw."""
    fig.canvas.draw()
    return [
        (t.get_text(), t.get_fontsize())
        for t in fig.findobj(Text)
        if t.get_visible() and t.get_text().strip() and t.get_fontsize() < size
    ]


def line_axes(fig, prefix: str):
    """The Axes that hold a line whose label starts with ``prefix``."""
    return [ax for ax in fig.axes for line in ax.get_lines() if line.get_label().startswith(prefix)]


def control_lines(fig) -> dict[str, np.ndarray]:
    """``{"u (gear1)": y per interval}`` of the controls panel."""
    ax = fig.axes[2]
    return {ln.get_label(): np.asarray(ln.get_ydata(), float)[:-1] for ln in ax.get_lines()}


def check_controls_masked(fig, alpha: dict[str, np.ndarray]) -> None:
    lines = control_lines(fig)
    assert set(lines) == {"u (gear1)", "u (gear2)"}
    both = False
    for mode in ("gear1", "gear2"):
        y, a = lines[f"u ({mode})"], alpha[mode]
        assert len(y) == len(a)
        assert np.isnan(y[a < 0.5]).all(), mode  # not applied: not drawn
        assert np.isfinite(y[a >= 0.5]).all(), mode
        both |= bool((a < 0.5).any() and (a >= 0.5).any())
    assert both  # some mode is drawn on part of the horizon only


def test_robot_closed_loop_pdf(tmp_path, saved):
    out = tmp_path / "run"
    args = ["run", str(MODELS / "case1.toml"), "--N", "10", "--format", "pdf"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    assert (out / "closed_loop.pdf").read_bytes()[:4] == b"%PDF"
    assert not (out / "closed_loop.png").exists()
    (fig,) = saved
    torque, speed = line_axes(fig, "u1"), line_axes(fig, "w1")
    assert torque and speed and torque[0] is not speed[0]
    assert line_axes(fig, "u2") == torque and line_axes(fig, "w2") == speed
    assert not any(ln.get_label().startswith("w") for ln in torque[0].get_lines())
    assert torque[0].get_ylabel() == "torque [N m]"
    assert speed[0].get_ylabel() == "wheel speed [rad/s]"
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    modes = [lg for lg in legends if {"pp", "pb", "bp", "bb"} <= {t.get_text() for t in lg.texts}]
    assert modes and "mode" in modes[0].get_title().get_text()
    assert small_texts(fig) == []


def test_problem_file_plan_svg(tmp_path, gears, saved):
    out = tmp_path / "solve"
    args = ["solve", str(gears), "--N", "12", "--start", "linear", "--format", "svg"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    head = (out / "plan.svg").read_bytes()[:64].lstrip()
    assert head.startswith(b"<?xml") or head.startswith(b"<svg")
    (fig,) = saved
    df = pd.read_csv(out / "solution.csv")
    alpha = {k: df[f"alpha_{k}"].to_numpy()[:-1] for k in ("gear1", "gear2")}
    check_controls_masked(fig, alpha)
    # The declaration's names as they are; the file's time is seconds (META["time"]).
    assert {ln.get_label() for ln in fig.axes[0].get_lines()} == {"x", "v"}
    assert fig.axes[2].get_xlabel() == "t [s]"
    assert small_texts(fig) == []


def test_problem_file_closed_loop(tmp_path, gears, saved):
    out = tmp_path / "run"
    args = ["run", str(gears), "--N", "12", "--start", "linear", "--time", "abstract"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    assert (out / "closed_loop.png").read_bytes()[:4] == b"\x89PNG"
    (fig,) = saved
    title = fig.get_suptitle()
    assert "closed loop" in title and "dotted" not in title
    # the plant's states as lines (its samples), the step starts as markers on them
    states = fig.axes[0].get_lines()
    lines = [ln for ln in states if ln.get_label() in ("x", "v")]
    assert len(lines) == 2 and all(len(ln.get_xdata()) > 13 for ln in lines)
    assert sum(1 for ln in states if ln.get_marker() == "o" and len(ln.get_xdata()) == 13) == 2
    steps = pd.read_csv(out / "steps.csv")
    check_controls_masked(fig, {k: steps[f"alpha_{k}"].to_numpy() for k in ("gear1", "gear2")})
    assert fig.axes[2].get_xlabel() == "t"  # abstract time: no unit
    assert small_texts(fig) == []


def test_format_flag_everywhere():
    parser = build_parser()
    for cmd in (["simulate", "a.toml"], ["solve", "a.toml"], ["run", "a.toml"], ["study", "s"]):
        assert parser.parse_args(cmd).format == "png"
        assert parser.parse_args([*cmd, "--format", "svg"]).format == "svg"
    with pytest.raises(SystemExit):
        parser.parse_args(["run", "a.toml", "--format", "jpg"])
    assert report_files() == REPORT_FILES
    assert "configurations.pdf" in report_files("pdf") and "report.md" in report_files("pdf")
