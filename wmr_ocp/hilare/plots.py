"""Figures. Every function takes stored data (tables, configuration) and returns
``(fig, axes)``; nothing here touches a live simulator or controller. They are drawn
under the paper style of :func:`~wmr_ocp.switched.results.plots.paper_figure` (no text
below 9 pt) and saved as PNG, PDF or SVG by the suffix of the file.

Matplotlib is imported lazily, with the Agg backend, so importing wmr_ocp never needs a
display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from wmr_ocp.hilare.config import MODES
from wmr_ocp.hilare.friction import FrictionMap
from wmr_ocp.outdir import atomic
from wmr_ocp.switched.results.plots import MIN_FONT_PT, paper_figure, pyplot

MODE_COLORS = {"pp": "#4c72b0", "pb": "#55a868", "bp": "#c44e52", "bb": "#8172b2"}
MODE_ALPHA = 0.22
"""Opacity of the mode bands (and of their legend's patches, so the colours match)."""
MODE_TITLE = "mode (wheel 1, wheel 2: p propel, b brake)"


def draw_friction_map(ax, friction: FrictionMap | None, label: bool = True) -> None:
    """Shade the patches of a friction map on a plane axis."""
    if friction is None:
        return
    from matplotlib.patches import Annulus, Circle

    for patch in friction.patches:
        kw = {"facecolor": "#a6cee3", "edgecolor": "#1f78b4", "alpha": 0.5, "zorder": 0}
        if patch.r1 > 0:
            shape = Annulus(patch.center, patch.r2, patch.r2 - patch.r1, **kw)
        else:
            shape = Circle(patch.center, patch.r2, **kw)
        ax.add_patch(shape)
        if label:
            ax.annotate(
                f"{patch.name}\nμs={patch.mu_s:g}, μd={patch.mu_d:g}",
                (patch.center[0] + patch.r2 * 0.71, patch.center[1] - patch.r2 * 0.71),
                fontsize=MIN_FONT_PT,
                color="#1f78b4",
            )


def plot_path(
    ax,
    df: pd.DataFrame,
    friction: FrictionMap | None = None,
    heading_every: float = 0.5,
    target=(0.0, 0.0),
    markers: dict | None = None,
) -> None:
    """The path in the plane with heading marks, patches, start, end and target."""
    draw_friction_map(ax, friction)
    ax.plot(df["x"], df["y"], color="k", lw=1.5, label="path")
    t = df["t"].to_numpy()
    if len(t):
        marks = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, heading_every))
        marks = np.unique(np.clip(marks, 0, len(t) - 1))
        th = df["theta"].to_numpy()[marks]
        ax.quiver(
            df["x"].to_numpy()[marks],
            df["y"].to_numpy()[marks],
            np.cos(th),
            np.sin(th),
            angles="xy",
            scale_units="xy",
            scale=3.0,
            width=0.004,
            color="#dd8452",
            label=f"heading every {heading_every:g} s",
        )
        ax.plot(df["x"].iloc[0], df["y"].iloc[0], "o", color="g", label="start")
        ax.plot(df["x"].iloc[-1], df["y"].iloc[-1], "s", color="r", label="end")
    ax.plot(*target, "*", color="gold", ms=12, mec="k", label="target")
    for name, (x, y) in (markers or {}).items():
        ax.plot(x, y, "D", color="m", ms=7, label=name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")


def shade_modes(ax, t: np.ndarray, mode: np.ndarray) -> None:
    """Colour the background of a time axis by the controlled mode (:func:`mode_legend`
    says which colour is which)."""
    if len(t) == 0:
        return
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or mode[k] != mode[start]:
            ax.axvspan(
                t[start],
                t[min(k, len(t) - 1)],
                color=MODE_COLORS.get(mode[start], "0.8"),
                alpha=MODE_ALPHA,
                lw=0,
            )
            start = k


def mode_legend(ax, modes=MODES, **kw):
    """The legend of the mode bands of :func:`shade_modes`: mode name to colour."""
    from matplotlib.patches import Patch

    handles = [Patch(color=MODE_COLORS[m], alpha=MODE_ALPHA, label=m) for m in modes]
    kw = {"ncol": len(handles), "loc": "upper right", "title": MODE_TITLE} | kw
    return ax.legend(handles=handles, **kw)


def plot_regimes(ax, df: pd.DataFrame) -> None:
    """Regime (rolling/sliding) of each wheel against time, over the mode shading."""
    t = df["t"].to_numpy()
    shade_modes(ax, t, df["mode"].to_numpy())
    for i, off in ((1, 0.0), (2, 1.5)):
        sliding = (df[f"regime{i}"] == "sliding").to_numpy().astype(float)
        ax.step(t, off + sliding, where="post", lw=1.5, label=f"wheel {i}")
    ax.set_yticks([0, 1, 1.5, 2.5], ["w1 roll", "w1 slide", "w2 roll", "w2 slide"])
    ax.set_ylim(-0.2, 3.6)  # room for the legend above the lines
    mode_legend(ax)
    ax.set_xlabel("t [s]")


def mark_events(ax, events: pd.DataFrame | None, kinds=("surface", "environment")) -> int:
    """Vertical lines at environment events (patch entered, left, detected); how many."""
    if events is None or events.empty:
        return 0
    drawn = 0
    for _, e in events.iterrows():
        if e["kind"] in kinds:
            ax.axvline(e["t"], color="m", ls="--", lw=0.8)
            drawn += 1
    return drawn


def _overview(df: pd.DataFrame, friction: FrictionMap | None, last: str):
    """Path on the left; pose, velocities, torques and ``last`` stacked on the right."""
    plt = pyplot()
    fig = plt.figure(figsize=(13, 9), constrained_layout=True)
    gs = fig.add_gridspec(4, 2, width_ratios=[1.1, 1.4])
    ax = {"path": fig.add_subplot(gs[:, 0])}
    ax["pose"] = fig.add_subplot(gs[0, 1])
    for row, name in enumerate(("velocity", "torque", last), start=1):
        ax[name] = fig.add_subplot(gs[row, 1], sharex=ax["pose"])
    plot_path(ax["path"], df, friction)
    t = df["t"]
    for name in ("x", "y", "theta"):
        ax["pose"].plot(t, df[name], label=name)
    ax["pose"].set_ylabel("pose [m, rad]")
    for name in ("vx", "vy", "omega", "w1", "w2"):
        ax["velocity"].plot(t, df[name], label=name, ls="--" if name[0] == "w" else "-")
    ax["velocity"].set_ylabel("velocities\n[m/s, rad/s]")
    ax["torque"].set_ylabel("torque [N m]")
    for k in ("pose", "velocity"):
        ax[k].grid(alpha=0.3)
        ax[k].legend(ncol=5, loc="upper right")
    return fig, ax


@paper_figure
def plot_simulation(
    df: pd.DataFrame,
    events: pd.DataFrame | None = None,
    friction: FrictionMap | None = None,
    title: str = "",
):
    """Overview of a plant run: path, states, torques and regimes.

    Parameters
    ----------
    df
        Trajectory table (as in ``trajectory.csv``).
    events
        Event table (as in ``events.csv``); environment events get vertical lines.
    friction
        The ground, to draw its patches.
    title
        Figure title.

    Returns
    -------
    (fig, axes) where ``axes`` is a dict keyed by panel name.
    """
    fig, ax = _overview(df, friction, "regime")
    t = df["t"]
    ax["torque"].plot(t, df["u1"], label="u1")
    ax["torque"].plot(t, df["u2"], label="u2")
    ax["torque"].grid(alpha=0.3)
    ax["torque"].legend(ncol=5, loc="upper right")
    plot_regimes(ax["regime"], df)
    for k in ("pose", "velocity", "torque", "regime"):
        mark_events(ax[k], events)
    if title:
        fig.suptitle(title)
    return fig, ax


@paper_figure
def plot_plan(df: pd.DataFrame, friction: FrictionMap | None = None, title: str = ""):
    """An open-loop plan (as in ``solution.csv``): path, states, torques and mode weights.

    Returns
    -------
    (fig, axes) where ``axes`` is a dict keyed by panel name.
    """
    fig, ax = _overview(df, friction, "alpha")
    t = df["t"].to_numpy()
    ax["torque"].step(t, df["u1_eff"], where="post", label="u1 (effective)")
    ax["torque"].step(t, df["u2_eff"], where="post", label="u2 (effective)")
    a = np.nan_to_num(np.vstack([df[f"alpha_{k}"].to_numpy()[:-1] for k in MODES]))
    ax["alpha"].stackplot(
        np.repeat(t, 2)[1:-1],
        *[np.repeat(r, 2) for r in a],
        labels=list(MODES),
        colors=[MODE_COLORS[k] for k in MODES],
        alpha=0.8,
    )
    ax["alpha"].set_ylim(0, 1.45)  # the legend above the bands, not on them
    ax["alpha"].set_yticks([0, 0.5, 1])
    ax["alpha"].set_ylabel("mode weight α")
    ax["alpha"].set_xlabel("t [s]")
    ax["alpha"].legend(ncol=4, loc="upper right", title=MODE_TITLE, borderaxespad=0.2)
    ax["torque"].grid(alpha=0.3)
    ax["torque"].legend(ncol=5, loc="upper right")
    if title:
        fig.suptitle(title)
    return fig, ax


@paper_figure
def plot_closed_loop(
    df: pd.DataFrame,
    events: pd.DataFrame | None = None,
    friction: FrictionMap | None = None,
    title: str = "",
):
    """A closed-loop run in the spirit of the paper's Figs. 2-4.

    Panels: ``path``, the path in the plane with the patches, heading marks and the
    detection point; ``switching``, the regime of each wheel over the bands of the
    controlled mode; ``torque``, the torques u1 and u2 [N m]; ``speed``, the wheel speeds
    w1 and w2 [rad/s]. The time panels share the mode bands, whose legend (mode name to
    colour; a mode names each wheel's drive, p propel or b brake) is in ``switching``,
    and the vertical lines of the environment events.

    Returns
    -------
    (fig, axes) where ``axes`` is a dict keyed by panel name.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(13, 8.5), constrained_layout=True)
    gs = fig.add_gridspec(3, 2, width_ratios=[1.0, 1.5], height_ratios=[1.1, 1.0, 1.0])
    ax = {"path": fig.add_subplot(gs[:, 0])}
    ax["switching"] = fig.add_subplot(gs[0, 1])
    ax["torque"] = fig.add_subplot(gs[1, 1], sharex=ax["switching"])
    ax["speed"] = fig.add_subplot(gs[2, 1], sharex=ax["switching"])
    markers = {}
    if events is not None and not events.empty:
        for _, e in events[events["kind"] == "environment"].iterrows():
            k = int(np.argmin(np.abs(df["t"].to_numpy() - e["t"])))
            markers[f"{e['to']} {e['from']} (t = {e['t']:.2f} s)"] = (
                df["x"].iloc[k],
                df["y"].iloc[k],
            )
    plot_path(ax["path"], df, friction, markers=markers)
    plot_regimes(ax["switching"], df)
    ax["switching"].set_title("switching behaviour: regimes over the controlled mode")
    t = df["t"].to_numpy()
    mode = df["mode"].to_numpy()
    from matplotlib.lines import Line2D

    for name, column, what in (
        ("torque", "u", "torque [N m]"),
        ("speed", "w", "wheel speed [rad/s]"),
    ):
        a = ax[name]
        shade_modes(a, t, mode)
        for i, ls in ((1, "-"), (2, "--")):
            a.plot(t, df[f"{column}{i}"], ls=ls, lw=1.5, label=f"{column}{i} (wheel {i})")
        a.set_ylabel(what)
        a.grid(alpha=0.3)
        handles, labels = a.get_legend_handles_labels()
        if mark_events(a, events):
            handles.append(Line2D([], [], color="m", ls="--", lw=0.8))
            labels.append("patch event")
        a.legend(handles, labels, loc="best", ncol=len(handles))
    mark_events(ax["switching"], events)
    ax["switching"].set_xlabel("")
    ax["torque"].tick_params(labelbottom=False)
    ax["switching"].tick_params(labelbottom=False)
    ax["speed"].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig, ax


def animate_run(
    df: pd.DataFrame,
    path: str | Path,
    friction: FrictionMap | None = None,
    L: float = 1.0,
    frame_dt: float = 0.1,
    fps: int = 10,
) -> Path:
    """Write a GIF of a run: the robot body and its wheels (red while sliding), the trail.

    Parameters
    ----------
    df
        Trajectory table (as in ``trajectory.csv``).
    path
        The GIF file to write.
    friction
        The ground, to draw its patches.
    L
        Half-width of the robot [m] (wheel offset from the centre of mass).
    frame_dt, fps
        Simulated time between frames, and frames per second of the GIF.
    """
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    t = df["t"].to_numpy()
    frames = np.unique(
        np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, frame_dt)).clip(0, len(t) - 1)
    )
    x, y, th = (df[c].to_numpy() for c in ("x", "y", "theta"))
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_friction_map(ax, friction)
    pad = 1.5 * L
    ax.set_xlim(min(x.min(), 0) - pad, max(x.max(), 0) + pad)
    ax.set_ylim(min(y.min(), 0) - pad, max(y.max(), 0) + pad)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.plot(0, 0, "*", color="gold", ms=14, mec="k")
    (trail,) = ax.plot([], [], "k-", lw=1)
    (body,) = ax.plot([], [], "-", color="#4c72b0", lw=3)
    (w1,) = ax.plot([], [], "o", ms=9)
    (w2,) = ax.plot([], [], "o", ms=9)
    label = ax.text(0.02, 0.96, "", transform=ax.transAxes, fontsize=9, va="top")

    def update(k):
        s, c = np.sin(th[k]), np.cos(th[k])
        p1 = (x[k] + L * s, y[k] - L * c)
        p2 = (x[k] - L * s, y[k] + L * c)
        trail.set_data(x[: k + 1], y[: k + 1])
        body.set_data([p1[0], p2[0]], [p1[1], p2[1]])
        for marker, p, i in ((w1, p1, 1), (w2, p2, 2)):
            marker.set_data([p[0]], [p[1]])
            marker.set_color("#c44e52" if df[f"regime{i}"].iloc[k] == "sliding" else "#55a868")
        label.set_text(f"t = {t[k]:.1f} s   mode {df['mode'].iloc[k]}   (red wheel: sliding)")
        return trail, body, w1, w2, label

    anim = FuncAnimation(fig, update, frames=frames, blit=True)
    try:
        return atomic(path, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))
    finally:
        plt.close(fig)
