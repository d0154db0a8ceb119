"""Figures of any switched problem: a solution, a closed loop. Matplotlib is imported on
first use, with the Agg backend unless an interactive one is already chosen.

Every figure of wmr_ocp is drawn and saved under one style (:data:`PAPER_RC`, through
:func:`paper_figure` and :func:`save_figure`): no text below :data:`MIN_FONT_PT` points,
fonts embedded as TrueType in a PDF; :data:`FIGURE_FORMATS` are the formats a command
writes (``--format``), chosen by the file's suffix.
"""

from __future__ import annotations

import contextlib
import functools
import warnings
from pathlib import Path

import numpy as np

from wmr_ocp.outdir import FIGURE_FORMATS, atomic

MIN_FONT_PT = 9.0
"""The smallest text of a figure [pt]: tick labels, legends, titles, axis labels."""

PAPER_RC = {
    "font.size": 10.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 10.0,
    "xtick.labelsize": MIN_FONT_PT,
    "ytick.labelsize": MIN_FONT_PT,
    "legend.fontsize": MIN_FONT_PT,
    "legend.title_fontsize": MIN_FONT_PT,
    "figure.titlesize": 11.0,
    "pdf.fonttype": 42,  # TrueType in a PDF (journals refuse Type 3 fonts)
    "ps.fonttype": 42,
}
"""The Matplotlib settings every figure is drawn and saved under."""


def pyplot():
    """``matplotlib.pyplot``, with the Agg backend for files unless a notebook's is set."""
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextlib.contextmanager
def paper_style():
    """:data:`PAPER_RC` for the figures drawn or saved inside the ``with`` block."""
    import matplotlib

    with matplotlib.rc_context(PAPER_RC):
        yield


def legible(fig, size: float = MIN_FONT_PT):
    """Raise every text of ``fig`` below ``size`` points to ``size`` (tick labels, also
    those drawn later, legends and their titles, titles, labels, annotations)."""
    from matplotlib.text import Text

    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            labels = axis.get_ticklabels(which="both")
            if any(t.get_fontsize() < size for t in labels):
                axis.set_tick_params(which="both", labelsize=size)
    for text in fig.findobj(Text):
        if text.get_fontsize() < size:
            text.set_fontsize(size)
    return fig


def paper_figure(plot):
    """Decorate a function returning ``(fig, axes)``: drawn under :func:`paper_style`,
    its texts made :func:`legible`."""

    @functools.wraps(plot)
    def wrapper(*args, **kwargs):
        pyplot()
        with paper_style():
            fig, axes = plot(*args, **kwargs)
            legible(fig)
        return fig, axes

    return wrapper


def figure_path(folder: str | Path, name: str, fmt: str = "png") -> Path:
    """``folder / <name>.<fmt>`` for a figure of ``--format fmt``."""
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    return Path(folder) / f"{name}.{fmt}"


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save a figure atomically (a temporary file, then a rename) and close it; the
    format is the suffix's (``.png``, ``.pdf``, ``.svg``), the style :data:`PAPER_RC`."""
    path = Path(path)
    try:
        with paper_style():
            legible(fig)
            return atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=path.suffix[1:]))
    finally:
        pyplot().close(fig)


def _steps(ax, t: np.ndarray, values: np.ndarray, **kw):
    """Piecewise-constant values on the intervals of the grid ``t``; a NaN leaves its
    interval blank."""
    if len(values):
        return ax.step(t, np.append(values, values[-1]), where="post", **kw)[0]
    return None


def applied_only(values: np.ndarray, weight: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """A mode's control per interval, NaN on the intervals where the mode's weight is
    below ``threshold`` (the mode is not applied there: its control is drawn nowhere)."""
    values = np.asarray(values, dtype=float).copy()
    weight = np.asarray(weight, dtype=float)
    values[~(weight >= threshold)] = np.nan
    return values


def plain(text: str) -> str:
    """``text`` (a name of the user's) as matplotlib draws it literally: a ``$`` would
    start mathtext, which fails on names such as ``$\\frac$``."""
    return str(text).replace("$", r"\$")


@paper_figure
def plot_solution(sol, title: str | None = None, closed_loop=None, time_unit: str | None = None):
    """States, mode weights (stacked) and controls of a :class:`Solution` against time.

    The labels are the declaration's names as they are (states; ``control (mode)``),
    with no unit it does not declare. A mode's control is drawn only on the intervals
    where the mode's weight is at least 0.5 (:func:`applied_only`), in the mode's colour.

    Parameters
    ----------
    sol : Solution
        The solution (from :meth:`~wmr_ocp.switched.results.solution.Solution.from_model`).
    title : str, optional
        Figure title.
    closed_loop : pandas.DataFrame, optional
        A closed loop's plant trajectory (columns ``t`` and the states): its states are
        drawn as lines, and ``sol``'s (the plant's state at each step's start) as
        markers on them.
    time_unit : str, optional
        The unit of time, where the problem declares one (``"s"``): the time axis reads
        ``t [s]``, else ``t``.

    Returns
    -------
    (fig, axes)
    """
    plt = pyplot()
    ratios = (3, 2, 2) if sol.controls else (3, 2, 0.8)
    fig, axes = plt.subplots(
        3, 1, figsize=(7.5, 7), sharex=True, gridspec_kw={"height_ratios": ratios}
    )
    ax = axes[0]
    for s, v in sol.states.items():
        if closed_loop is not None and s in closed_loop:
            (line,) = ax.plot(closed_loop["t"], closed_loop[s], label=plain(s))
            ax.plot(sol.t, v, "o", ms=3, color=line.get_color())
        else:
            ax.plot(sol.t, v, label=plain(s))
    ax.set_ylabel("states")
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if closed_loop is not None:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], ls="", marker="o", ms=3, color="0.3"))
        labels.append("at each step's start")
    ax.legend(handles, labels, loc="best", ncol=min(4, len(labels)))
    ax = axes[1]
    bottom = np.zeros(sol.N)
    colors = {}
    for i, k in enumerate(sol.modes):
        bars = ax.bar(
            sol.t[:-1],
            sol.alpha[:, i],
            width=np.diff(sol.t),
            bottom=bottom,
            align="edge",
            label=plain(k),
            alpha=0.85,
        )
        colors[k] = bars.patches[0].get_facecolor()[:3] if bars.patches else None
        bottom = bottom + sol.alpha[:, i]
    ax.set_ylim(0, 1.32)  # the legend above the bars, not on them
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1])
    ax.set_ylabel("mode weight α")
    ax.legend(loc="upper right", ncol=min(5, len(sol.modes)), borderaxespad=0.3)
    ax = axes[2]
    names = list(dict.fromkeys(c for _, c in sol.controls))
    for (k, c), v in sol.controls.items():
        weight = sol.alpha[:, sol.modes.index(k)]
        _steps(
            ax,
            sol.t,
            applied_only(v, weight),
            label=plain(f"{c} ({k})"),
            color=colors.get(k),
            ls=("-", "--", "-.", ":")[names.index(c) % 4],
        )
    if sol.controls:
        ax.set_ylabel("controls")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", title="where α ≥ 0.5")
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
    ax.set_xlabel(f"t [{time_unit}]" if time_unit else "t")
    if title:
        fig.suptitle(plain(title))
    legible(fig)
    with warnings.catch_warnings():
        # Mode or state names too long for the margins: the figure is drawn as it is,
        # and Matplotlib's two-line warning would bury the command's last line.
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()
    return fig, axes


def mark_events(axes, events) -> None:
    """Vertical lines at a plant's regime events on every axis of a figure, the first
    of each kind labelled in the first axis' legend (``events``: rows with ``t`` and
    ``kind``, as in ``events.csv``)."""
    styles = {"crossing": ":", "slide": "--", "leave": "-."}
    first = np.ravel(axes)[0]
    old = first.get_legend()
    if old is not None:  # (the states' legend, with its proxy handles)
        handles, labels = list(old.legend_handles), [t.get_text() for t in old.get_texts()]
    else:
        handles, labels = first.get_legend_handles_labels()
    seen = set()
    for row in events:
        kind = row["kind"]
        for ax in np.ravel(axes):
            line = ax.axvline(row["t"], color="0.4", lw=0.8, ls=styles.get(kind, ":"))
            if kind not in seen and ax is first:
                handles.append(line)
                labels.append(plain(f"regime {kind}"))
        seen.add(kind)
    if seen:
        first.legend(handles, labels, loc="best", fontsize=MIN_FONT_PT)
