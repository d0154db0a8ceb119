"""Figures of a study, read from its table of runs (one row per run).

Any study's table works: the columns used are ``method``, ``N``, ``formulation``,
``solver``, ``scheme``, ``state_equations``, ``warm_start``, ``normalized``,
``objective``, ``bound``, ``wall_time_s``, ``iterations`` and ``gap``; the switch figure
also reads ``switches``, ``J_sto`` and ``sto_switches``.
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


SWITCHED = ("cia", "sur", "minlp")
"""The formulations whose rows are switched points (one mode per interval)."""


def _embedded_optimum(g: pd.DataFrame) -> float | None:
    """The best successful embedded objective of one grid size's rows."""
    e = g[(g["formulation"] == "embedded") & g["normalized"].isin(_SOLVED)]
    e = pd.to_numeric(e["objective"], errors="coerce").dropna()
    return float(e.min()) if len(e) else None


def plot_study_switches(df: pd.DataFrame, title: str = ""):
    """The switched cost against the number of switches, one colour per N.

    Per N: the CIA runs as one line over their switch limits (filled circles; the
    switches are the schedule's, at most the limit), sum-up rounding as a square, each
    MINLP solver's point as its own marker, the runs' costs after switching-time
    optimization as a dashed line of crosses, and the embedded optimum ``J_E`` as a
    dotted horizontal line. Left: the cost; right: the gap ``(J - J_E) / |J_E|`` in %.

    Returns
    -------
    (fig, axes) with ``axes = {"cost": ..., "gap": ...}``.
    """
    plt = pyplot()
    from matplotlib.lines import Line2D

    for col in ("switches", "J_sto", "sto_switches"):
        if col not in df:
            df = df.assign(**{col: np.nan})
    fig, (a_j, a_g) = plt.subplots(1, 2, figsize=(12, 4.6))
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    minlp_marks = dict(zip(dict.fromkeys(df.loc[df["formulation"] == "minlp", "method"]),
                           "^vDPX*hp<>", strict=False))  # fmt: skip
    kinds: dict[str, Line2D] = {}
    gaps, ticks = [], set()
    for n, (N, g) in enumerate(df.groupby("N")):
        c = cycle[n % len(cycle)]
        J_E = _embedded_optimum(g)
        pts = g[g["formulation"].isin(SWITCHED) & g["normalized"].isin(_SOLVED)].copy()
        pts["J"] = pd.to_numeric(pts["objective"], errors="coerce")
        pts["sw"] = pd.to_numeric(pts["switches"], errors="coerce")
        pts = pts[pts["J"].notna() & pts["sw"].notna()]
        ticks |= {int(x) for x in pts["sw"]}
        if J_E is not None:
            a_j.axhline(J_E, color=c, ls=":", lw=1)
        series = [("cia", "o-", "CIA (switch limits)"), ("sur", "s", "sum-up rounding")]
        series += [(m, minlp_marks[m], m) for m in minlp_marks]
        for key, style, label in series:
            col = "formulation" if key in ("cia", "sur") else "method"
            sub = pts[pts[col] == key].sort_values("sw")
            if sub.empty:
                continue
            ms = 5 if key == "cia" else 8
            a_j.plot(sub["sw"], sub["J"], style, color=c, ms=ms, mfc=c if key != "sur" else "none")
            kinds.setdefault(
                label,
                Line2D(
                    [], [], color="k", marker=style[0], ls="-" if "-" in style else "",
                    mfc="none" if key == "sur" else "k",
                ),
            )  # fmt: skip
            if J_E is not None:
                gap = 100 * (sub["J"] - J_E) / abs(J_E)
                a_g.plot(sub["sw"], gap, style, color=c, ms=ms, mfc=c if key != "sur" else "none")
                gaps += gap.tolist()
        sto = pts[pts["formulation"] == "cia"].copy()
        sto["Js"] = pd.to_numeric(sto["J_sto"], errors="coerce")
        sto["ss"] = pd.to_numeric(sto["sto_switches"], errors="coerce")
        sto = sto[sto["Js"].notna() & sto["ss"].notna()].sort_values("ss")
        if not sto.empty:
            a_j.plot(sto["ss"], sto["Js"], "x--", color=c, alpha=0.8)
            if J_E is not None:
                gap = 100 * (sto["Js"] - J_E) / abs(J_E)
                a_g.plot(sto["ss"], gap, "x--", color=c, alpha=0.8)
                gaps += gap.tolist()
            kinds.setdefault(
                "CIA, switching times optimized",
                Line2D([], [], color="k", marker="x", ls="--"),
            )
        kinds[f"N = {N}"] = Line2D([], [], color=c, lw=3)
    kinds.setdefault("J_E (embedded optimum)", Line2D([], [], color="k", ls=":"))
    ticks |= {int(x) for x in pd.to_numeric(df["sto_switches"], errors="coerce").dropna()}
    for a in (a_j, a_g):
        a.set_xscale("symlog", linthresh=1)
        if 0 < len(ticks) <= 16:
            a.set_xticks(sorted(ticks), [str(x) for x in sorted(ticks)])
            a.minorticks_off()
        a.set_xlabel("switches of the schedule (CIA: at most its limit K)")
        a.grid(alpha=0.3, which="both")
    a_j.set_ylabel("switched cost J")
    a_j.set_title("switched cost against switches (dotted: J_E)")
    a_g.set_ylabel("gap to J_E [%]")
    a_g.set_title("(J - J_E) / |J_E|")
    if gaps and min(gaps) > 0:
        a_g.set_yscale("log")
    a_j.legend(handles=list(kinds.values()), labels=list(kinds), fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, {"cost": a_j, "gap": a_g}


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
