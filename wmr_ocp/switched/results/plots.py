"""Figures of any switched problem: a solution, a closed loop. Matplotlib is imported on
first use, with the Agg backend unless an interactive one is already chosen."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from wmr_ocp.outdir import atomic


def pyplot():
    """``matplotlib.pyplot``, with the Agg backend for files unless a notebook's is set."""
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save a figure atomically (a temporary file, then a rename) and close it."""
    path = Path(path)
    try:
        return atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=path.suffix[1:]))
    finally:
        pyplot().close(fig)


def _steps(ax, t: np.ndarray, values: np.ndarray, **kw) -> None:
    """Piecewise-constant values on the intervals of the grid ``t``."""
    if len(values):
        ax.step(t, np.append(values, values[-1]), where="post", **kw)


def plot_solution(sol, title: str | None = None, closed_loop=None):
    """States, mode weights (stacked) and controls of a :class:`Solution` against time.

    Parameters
    ----------
    sol : Solution
        The solution (from :meth:`~wmr_ocp.switched.results.solution.Solution.from_model`).
    title : str, optional
        Figure title.
    closed_loop : pandas.DataFrame, optional
        A closed loop's trajectory (columns ``t`` and the states) drawn over the plan.

    Returns
    -------
    (fig, axes)
    """
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    ax = axes[0]
    for s, v in sol.states.items():
        (line,) = ax.plot(sol.t, v, label=s)
        if closed_loop is not None and s in closed_loop:
            ax.plot(closed_loop["t"], closed_loop[s], ":", color=line.get_color())
    ax.set_ylabel("states")
    ax.legend(loc="best", fontsize="small", ncol=min(4, len(sol.states)))
    ax = axes[1]
    bottom = np.zeros(sol.N)
    for i, k in enumerate(sol.modes):
        ax.bar(
            sol.t[:-1],
            sol.alpha[:, i],
            width=np.diff(sol.t),
            bottom=bottom,
            align="edge",
            label=k,
            alpha=0.85,
        )
        bottom = bottom + sol.alpha[:, i]
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("mode weights")
    ax.legend(loc="upper right", fontsize="small", ncol=min(4, len(sol.modes)))
    ax = axes[2]
    for (k, c), v in sol.controls.items():
        _steps(ax, sol.t, v, label=f"{c} ({k})")
    ax.set_ylabel("controls")
    if sol.controls:
        ax.legend(loc="best", fontsize="small")
    else:
        ax.text(
            0.5,
            0.5,
            "no continuous controls",
            ha="center",
            va="center",
            transform=ax.transAxes,
            color="0.4",
        )
        ax.set_yticks([])
    ax.set_xlabel("t")
    if title:
        fig.suptitle(title)
    with warnings.catch_warnings():
        # Mode or state names too long for the margins: the figure is drawn as it is,
        # and Matplotlib's two-line warning would bury the command's last line.
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()
    return fig, axes


def mark_events(axes, events) -> None:
    """Vertical lines at a plant's regime events on every axis of a figure, the first
    of each kind labelled (``events``: rows with ``t`` and ``kind``, as in
    ``events.csv``)."""
    styles = {"crossing": ":", "slide": "--", "leave": "-."}
    seen = set()
    for row in events:
        kind = row["kind"]
        for ax in np.ravel(axes):
            ax.axvline(
                row["t"],
                color="0.4",
                lw=0.8,
                ls=styles.get(kind, ":"),
                label=None if kind in seen or ax is not np.ravel(axes)[0] else f"regime {kind}",
            )
        seen.add(kind)
    if seen:
        np.ravel(axes)[0].legend(loc="best", fontsize="small")
