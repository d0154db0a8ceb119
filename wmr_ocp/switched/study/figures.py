"""Figures of a study, read from its table of runs (one row per run).

Any study's table works: the columns used are ``method``, ``N``, ``formulation``,
``solver``, ``scheme``, ``state_equations``, ``warm_start``, ``normalized``,
``objective``, ``bound``, ``wall_time_s``, ``iterations`` and ``gap``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wmr_ocp.switched.backends.result import SUCCESS
from wmr_ocp.switched.results.plots import pyplot

_SOLVED = SUCCESS


def _method_series(df: pd.DataFrame):
    """(label, rows sorted by N) per method of a study table."""
    for name, g in df.groupby("method", sort=False):
        yield name, g.sort_values("N")


def plot_study_scaling(df: pd.DataFrame, title: str = ""):
    """Solve time against N (log scale) and objective against N, one line per method.

    Filled markers: the solver claims optimality; hollow: a limit, a failure or only a
    feasible point. Dashed lines without markers: best bounds, where a solver gives one.

    Returns
    -------
    (fig, axes) with ``axes = {"time": ..., "objective": ...}``.
    """
    plt = pyplot()
    fig, (a_t, a_j) = plt.subplots(1, 2, figsize=(12, 4.6))
    for name, g in _method_series(df):
        ok = g["normalized"].isin(_SOLVED).to_numpy()
        (line,) = a_t.plot(g["N"], g["wall_time_s"], "-", alpha=0.7, label=name)
        c = line.get_color()
        a_t.plot(g["N"][ok], g["wall_time_s"][ok], "o", color=c)
        a_t.plot(g["N"][~ok], g["wall_time_s"][~ok], "o", mfc="none", color=c)
        has = g["objective"].notna().to_numpy()
        a_j.plot(g["N"][has], g["objective"][has], "-", color=c, alpha=0.7, label=name)
        a_j.plot(g["N"][has & ok], g["objective"][has & ok], "o", color=c)
        a_j.plot(g["N"][has & ~ok], g["objective"][has & ~ok], "o", mfc="none", color=c)
        # Bounds at or below zero (SCIP's on large grids) carry no information on a log
        # axis of a nonnegative cost: they are left out of the plot, not out of the table.
        b = (
            g["bound"].notna().to_numpy()
            & (g["formulation"] == "minlp").to_numpy()
            & (pd.to_numeric(g["bound"], errors="coerce") > 0).to_numpy()
        )
        if b.any():
            a_j.plot(g["N"][b], g["bound"][b], "--", color=c, alpha=0.6, label=f"{name} bound")
    # A log axis only with positive data to show: a study whose runs all failed has no
    # objective, and a negative cost (catalyst mixing's) none that a log axis can hold.
    times = pd.to_numeric(df["wall_time_s"], errors="coerce")
    objectives = pd.to_numeric(df["objective"], errors="coerce")
    if (times > 0).any():
        a_t.set_yscale("log")
    Ns = sorted(df["N"].unique())
    for a in (a_t, a_j):
        a.set_xscale("log")
        a.set_xticks(Ns, [str(n) for n in Ns])
        a.minorticks_off()
    a_t.set_xlabel("N (intervals)")
    a_t.set_ylabel("wall time [s]")
    a_t.set_title("solve time (hollow: not proven optimal)")
    if objectives.notna().any() and (objectives.dropna() > 0).all():
        a_j.set_yscale("log")
    a_j.set_xlabel("N (intervals)")
    a_j.set_ylabel("objective J")
    a_j.set_title("objective per method (dashed: best bound)")
    for a in (a_t, a_j):
        a.grid(alpha=0.3, which="both")
    for a, cols in ((a_t, 1), (a_j, 2)):
        if a.get_legend_handles_labels()[0]:  # a legend of nothing is a warning
            a.legend(fontsize=7, ncol=cols)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, {"time": a_t, "objective": a_j}


def plot_study_gaps(df: pd.DataFrame, title: str = ""):
    """Relative gap ``(J - J_E) / |J_E|`` of the switched approximations against N.

    Returns
    -------
    (fig, ax)
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    sub = df[df["gap"].notna()]
    for name, g in _method_series(sub):
        ax.plot(g["N"], 100 * g["gap"], "o-", label=name)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("N (intervals)")
    ax.set_ylabel("gap to J_E [%]")
    ax.set_title(title or "switched trajectories from the embedded solution")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, ax


def config_label(row) -> str:
    """A short name of a run's configuration: method / scheme / equations / start (/ N)."""
    start = "warm" if row["warm_start"] else "cold"
    return f"{row['method']} / {row['scheme']} / {row['state_equations']} / {start}"


def plot_study_configs(df: pd.DataFrame, title: str = ""):
    """Wall time and iterations per configuration (horizontal bars), one row per run.

    Hatched bars: the solver did not claim optimality.

    Returns
    -------
    (fig, axes) with ``axes = {"time": ..., "iterations": ...}``.
    """
    plt = pyplot()
    labels = [
        config_label(r) + (f" / N={r['N']}" if df["N"].nunique() > 1 else "")
        for _, r in df.iterrows()
    ]
    n = len(df)
    fig, (a_t, a_i) = plt.subplots(1, 2, figsize=(13, 0.28 * n + 1.6), sharey=True)
    y = np.arange(n)
    ok = df["normalized"].isin(_SOLVED).to_numpy()
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    palette = {s: cycle[i % len(cycle)] for i, s in enumerate(dict.fromkeys(df["solver"]))}
    colors = [palette[s] for s in df["solver"]]
    for a, col in ((a_t, "wall_time_s"), (a_i, "iterations")):
        vals = pd.to_numeric(df[col], errors="coerce").fillna(0).to_numpy()
        bars = a.barh(y, vals, color=colors)
        for b, good in zip(bars, ok, strict=True):
            if not good:
                b.set_hatch("//")
                b.set_alpha(0.6)
        a.grid(alpha=0.3, axis="x")
    from matplotlib.patches import Patch as _Box

    a_i.legend(handles=[_Box(color=c, label=s) for s, c in palette.items()], fontsize=8, loc="best")
    a_t.set_xscale("log")
    a_t.set_xlabel("wall time [s] (log)")
    a_i.set_xlabel("iterations")
    a_t.set_yticks(y, labels, fontsize=7)
    a_t.invert_yaxis()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, {"time": a_t, "iterations": a_i}
