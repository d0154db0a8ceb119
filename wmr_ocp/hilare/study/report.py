"""A study's figures and ``report.md``, read from its stored rows.

For a study with mixed-integer runs the report is in the terms of the paper's Table II,
per grid size N: the embedded optimum ``J_E``, the best switched cost ``J_S`` found (over
the MINLP solvers and the sum-up-rounding re-solve, both feasible points of the
mixed-integer problem), whether ``J_E <= J_S`` held, the bang-bang share of the embedded
alpha, and the time ratio MINLP / embedded. Every relation that failed gets a note that
says why, as far as the rows tell (a local optimum, a time limit, no solution). A study
with ``cia`` runs also gets ``J_E <= J_CIA(K)`` per switch limit ``K`` with the gap as
``K`` grows, and the figure of the switched cost against the number of switches.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from wmr_ocp.hilare.study.jobs import EXTRA_COLUMNS, RESULT_COLUMNS
from wmr_ocp.hilare.study.size import study_size
from wmr_ocp.hilare.study.spec import StudySpec
from wmr_ocp.hilare.study.table_ii import (
    REL_TOL,
    cia_table,
    growth_exponent,
    table_ii,
    time_notes,
)
from wmr_ocp.outdir import write_text
from wmr_ocp.switched.backends.result import row_failed
from wmr_ocp.switched.results.plots import figure_path, save_figure
from wmr_ocp.switched.study.figures import (
    config_label,
    plot_study_configs,
    plot_study_gaps,
    plot_study_scaling,
    plot_study_switches,
)
from wmr_ocp.switched.study.runner import results_frame


def _fmt(x, digits: int = 6) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, float | np.floating):
        return f"{x:.{digits}g}"
    return str(x)


def _table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(out)


_MINLP_CLAIMS_ROBOT = (
    "Bonmin's and MindtPy's optimality claims and bounds assume a convex problem; this "
    "one is not, so they are local statements. SCIP's dual bound is the only valid "
    "global lower bound here; SCIP is started from the rounded embedded solution and "
    "given the model's own state bounds (see `wmr_ocp.hilare.controller.state_bounds`)."
)
_MINLP_CLAIMS_PROBLEM = (
    "Bonmin's and MindtPy's optimality claims and bounds assume a convex problem; on a "
    "nonconvex problem they are local statements. SCIP's dual bound is a valid global "
    "lower bound; SCIP is started from the rounded embedded solution, with the bounds "
    "that the problem file declares."
)


def _minlp_section(df: pd.DataFrame, robot: bool) -> list[str]:
    tab, notes = table_ii(df)
    out = ["## Table II: embedded against mixed-integer", ""]
    if tab.empty:
        return [*out, "No grid size has a successful embedded solve.", ""]
    held = int((tab["J_E <= J_S"] == "yes").sum())
    checked = int((tab["J_E <= J_S"] != "-").sum())
    core = [
        "N",
        "J_E",
        "best J_S",
        "by",
        "J_E <= J_S",
        "best independent J_S",
        "J_E restarted",
        "bang-bang share",
        "start",
        "embedded time [s]",
    ]
    per = [c for c in tab.columns if c not in core]
    minlp_methods = list(dict.fromkeys(df.loc[df["formulation"] == "minlp", "method"]))
    out += [
        f"**`J_E <= J_S (1 + {REL_TOL:g})` held at {held} of {checked} grid sizes** "
        f"({len(tab)} with an embedded solve), where `J_S` is the best cost of a switched "
        "point that any method found: the MINLP solvers' incumbents, optimal or not, and "
        "the SUR and CIA re-solves. `best independent J_S` leaves out the points that started "
        "from the embedded solution (SUR, CIA, and SCIP, which is given the rounded embedded "
        "solution): the best switched cost the MINLP solvers found on their own.",
        "",
        "`J_E` comes from the embedded solve with the start strategy in `start`; its time "
        "counts every start. `J_E restarted` is the best embedded cost found when the "
        "embedded problem is also solved from each MINLP point (not part of any time): "
        "when it is below `J_E`, the start strategy missed that local optimum.",
        "",
        _MINLP_CLAIMS_ROBOT if robot else _MINLP_CLAIMS_PROBLEM,
        "",
        _table(core, tab[core].values.tolist()),
        "",
        "### Each MINLP solver: J_S, nodes, and wall time over the embedded one",
        "",
        _table(["N", *per], tab[["N", *per]].values.tolist()),
        "",
        *[f"- {n}" for n in time_notes(tab, minlp_methods)],
        "",
    ]
    growth = []
    for name, g in df.groupby("method", sort=False):
        p = growth_exponent(g)
        if p is not None:
            growth.append([name, g["formulation"].iloc[0], p])
    if growth:
        out += [
            "### How the time grows with N",
            "",
            "Exponent p of a least-squares fit `wall time ~ N^p` (runs cut off by their time "
            "limit are left out, so a solver that hits its limit grows faster than p says):",
            "",
            _table(["method", "formulation", "p"], growth),
            "",
        ]
    if notes:
        out += ["### Notes", "", *[f"- {n}" for n in notes], ""]
    return out


def _switched_section(df: pd.DataFrame) -> list[str]:
    sub = df[df["formulation"].isin(["duty_cycle", "sur"])]
    if sub.empty:
        return []
    # Only the robot's studies have duty-cycle runs (they simulate its exact plant); a
    # problem file's study is told about its own methods only.
    meaning = []
    if (sub["formulation"] == "duty_cycle").any():
        meaning.append(
            "`duty_cycle`: the embedded plan's mode weights realized as sub-intervals "
            "(paper III-E) and simulated on the exact hybrid plant; its cost is (20)-(21) "
            "on the plant's trajectory, with the plant's exact friction, so it can fall "
            "below `J_E` (the controller plans with the smoothed, dynamic-coefficient "
            "friction)."
        )
    if (sub["formulation"] == "sur").any():
        meaning.append(
            "`sur`: sum-up rounding of alpha on the grid, then the continuous controls "
            "re-solved with the rounded modes fixed (a feasible point of the MINLP)."
        )
    rows = [
        [
            r["N"],
            r["method"],
            r["J_E"],
            r["objective"],
            None if r["gap"] is None else 100 * float(r["gap"]),
            r["terminal_error"],
            r["status"],
        ]
        for _, r in sub.sort_values(["N", "method"]).iterrows()
    ]
    return [
        "## Switched trajectories from the embedded solution",
        "",
        " ".join(meaning),
        "",
        _table(["N", "method", "J_E", "J", "gap [%]", "terminal error", "status"], rows),
        "",
    ]


def _cia_section(df: pd.DataFrame, what: str) -> list[str]:
    tab, notes = cia_table(df)
    if tab.empty:
        return []
    held = int((tab["J_E <= J"] == "yes").sum())
    checked = int((tab["J_E <= J"] != "-").sum())
    cols = list(tab.columns)
    return [
        "## Switch limits: combinatorial integral approximation",
        "",
        f"**`J_E <= J_CIA(K) (1 + {REL_TOL:g})` held in {held} of {checked} switched runs** "
        "(CIA at each switch limit K, and sum-up rounding beside it). CIA rounds the "
        f"embedded mode weights of the {what} to the schedule of at most K switches that "
        "is closest to them in the integrated sense (`deviation`: the largest accumulated "
        "difference, `CIA`: its branch and bound's status); `J` is that schedule's cost "
        "with the continuous controls solved again, a point of the mixed-integer problem "
        "of the same grid, and `gap` is `(J - J_E) / |J_E|`, with `J_E` the embedded "
        "optimum of the same N. `J after STO` is the cost once the switching times of "
        "the schedule's mode sequence are optimized too (off the grid, on a stage grid of "
        "its own), where asked; its `STO switches` may be fewer (a stage can vanish).",
        "",
        _table(cols, tab[cols].values.tolist()),
        "",
        *[f"- {n}" for n in notes],
        "",
    ]


def _ranking_section(df: pd.DataFrame) -> list[str]:
    """The NLP solvers ranked by time and by objective on the same problems (the same N,
    scheme, state equations and start), with each failure and its reason."""
    emb = df[df["formulation"] == "embedded"].copy()
    if emb.empty or emb["method"].nunique() < 2:
        return []
    emb["ok"] = emb["success"].fillna(False).astype(bool)
    keys = ["N", "scheme", "state_equations", "warm_start"]
    time_rank, obj_rank = {}, {}
    for _, g in emb.groupby(keys):
        ok = g[g["ok"]]
        if len(ok) < 2:
            continue
        for m, r in zip(ok["method"], ok["wall_time_s"].rank(method="min"), strict=True):
            time_rank.setdefault(m, []).append(r)
        for m, r in zip(ok["method"], ok["objective"].rank(method="min"), strict=True):
            obj_rank.setdefault(m, []).append(r)
    rows = []
    for m, g in emb.groupby("method", sort=False):
        ok = g[g["ok"]]
        rows.append(
            [
                m,
                len(g),
                len(ok),
                float(ok["wall_time_s"].median()) if len(ok) else None,
                float(np.mean(time_rank[m])) if m in time_rank else None,
                float(np.mean(obj_rank[m])) if m in obj_rank else None,
            ]
        )
    rows.sort(key=lambda r: (r[4] is None, r[4] or 0))
    out = [
        "## NLP solvers ranked",
        "",
        "Mean rank by wall time and by objective among the solvers that succeeded on the same "
        "problem (same N, scheme, state equations and start; 1 = fastest, or lowest J).",
        "",
        _table(["solver", "runs", "succeeded", "median time [s]", "rank: time", "rank: J"], rows),
        "",
    ]
    failed = emb[~emb["ok"]]
    if not failed.empty:
        out += ["Failures and why:", ""]
        for _, r in failed.iterrows():
            why = str(r["message"] or "").strip().splitlines()
            out.append(
                f"- {r['method']}, N = {r['N']}, {r['scheme']}, {r['state_equations']}, "
                f"{'warm' if r['warm_start'] else 'cold'}: {r['status']} "
                f"({r['normalized']}){': ' + why[-1][:160] if why else ''}"
            )
        out.append("")
    return out


def _pivot_section(df: pd.DataFrame) -> list[str]:
    """Wall time and iterations per method / scheme (rows) and equations / start (columns)."""
    emb = df[df["formulation"] == "embedded"].copy()
    if emb.empty or len(emb) < 4:
        return []
    emb["row"] = emb["method"] + " / " + emb["scheme"] + " / N=" + emb["N"].astype(str)
    emb["col"] = emb["state_equations"] + " / " + np.where(emb["warm_start"], "warm", "cold")
    if emb["col"].nunique() < 2 and emb["row"].nunique() < 2:
        return []
    cols = sorted(emb["col"].unique())
    rows = []
    for r, g in emb.groupby("row", sort=False):
        cells = []
        for c in cols:
            h = g[g["col"] == c]
            if h.empty:
                cells.append("-")
                continue
            flag = "" if bool(h["success"].iloc[0]) else " (!)"
            its = _fmt(h["iterations"].iloc[0])
            cells.append(f"{float(h['wall_time_s'].median()):.2f} s, {its} it{flag}")
        rows.append([r, *cells])
    return [
        "## Time and iterations per configuration",
        "",
        "Median wall time and iterations; (!) marks a solve that did not claim optimality.",
        "",
        _table(["method / scheme / N", *cols], rows),
        "",
    ]


def _config_section(df: pd.DataFrame) -> list[str]:
    rows = []
    for _, r in df.sort_values("wall_time_s").iterrows():
        rows.append(
            [
                config_label(r),
                r["N"],
                r["status"],
                r["objective"],
                r["iterations"],
                r["wall_time_s"],
                r["max_defect"],
                r["terminal_error"],
            ]
        )
    out = [
        "## Runs by wall time",
        "",
        _table(
            [
                "configuration",
                "N",
                "status",
                "objective",
                "iterations",
                "wall [s]",
                "max defect",
                "terminal error",
            ],
            rows,
        ),
        "",
    ]
    notes = []
    emb = df[df["formulation"] == "embedded"]
    ok = emb[emb["success"].fillna(False).astype(bool)]
    for N, g in ok.groupby("N"):
        lo, hi = g["objective"].min(), g["objective"].max()
        if hi - lo > 1e-6 * abs(lo):
            notes.append(
                f"N = {N}: the successful solves end at objectives from {lo:.6g} to {hi:.6g} "
                "(different local optima of a nonconvex NLP; different schemes are also "
                "different discretizations)."
            )
    keys = ["method", "scheme", "state_equations", "N"]
    if df["warm_start"].nunique() > 1:
        for k, g in emb.groupby(keys):
            w = g[g["warm_start"].astype(bool)]
            c = g[~g["warm_start"].astype(bool)]
            if len(w) and len(c):
                tw, tc = float(w["wall_time_s"].mean()), float(c["wall_time_s"].mean())
                notes.append(
                    f"{' / '.join(map(str, k))}: warm start {tw:.2f} s against cold {tc:.2f} s "
                    f"(x{tc / tw:.2f})."
                )
    bad = df[~df["success"].fillna(False).astype(bool) & (df["formulation"] == "embedded")]
    for _, r in bad.iterrows():
        notes.append(f"{config_label(r)}, N = {r['N']}: {r['status']}. {r['message'] or ''}")
    if notes:
        out += ["### Notes", "", *[f"- {n}" for n in notes], ""]
    return out


def _failure_counts(df: pd.DataFrame) -> str:
    """``"3 (2 time_limit, 1 error)"``: failed runs by their normalized status."""
    bad = df[[row_failed(r) for r in df.to_dict("records")]] if len(df) else df
    if bad.empty:
        return "0"
    by = bad["normalized"].fillna("error").value_counts()
    return f"{len(bad)} ({', '.join(f'{n} {k}' for k, n in by.items())})"


REPORT_FILES = (
    "report.md",
    "time_vs_N.png",
    "switched_gaps.png",
    "switches_vs_cost.png",
    "configurations.png",
)
"""The files :func:`write_report` may write in the output folder (figures as PNG)."""


def report_files(fmt: str = "png") -> tuple[str, ...]:
    """:data:`REPORT_FILES` with the figures in the format ``fmt`` (png, pdf, svg)."""
    return tuple(n if n.endswith(".md") else f"{Path(n).stem}.{fmt}" for n in REPORT_FILES)


def _save(fig, path: Path) -> Path:
    return save_figure(fig, path)  # atomic; a write fault is an UnwrittenFileError


def write_report(study: StudySpec, rows: list[dict], out: str | Path, fmt: str = "png") -> Path:
    """Write the figures (``<name>.<fmt>``: png, pdf or svg) and ``report.md`` of a study's
    rows into ``out``.

    Figures: ``time_vs_N.png`` (solve time against N, log scale, and objective against
    N per method; when the study has several N), ``switched_gaps.png`` (when it has
    duty-cycle, SUR or CIA runs), ``switches_vs_cost.png`` (when it has CIA runs: the
    switched cost against the switches, one line per N, SUR and the MINLP solvers as
    points) and ``configurations.png`` (time and iterations per run).
    The text is of the robot for a scenario's study and of the problem for a problem
    file's.

    Returns
    -------
    The path of ``report.md``.

    Raises
    ------
    FaultError
        A file that cannot be written (a full disk), named; the stored runs are not
        touched.
    """
    out = Path(out)
    df = results_frame(rows, (*RESULT_COLUMNS, *EXTRA_COLUMNS))
    df["wall_time_s"] = pd.to_numeric(df["wall_time_s"], errors="coerce")
    figures = []
    if not df.empty and df["N"].nunique() > 1:
        fig, _ = plot_study_scaling(df, title=f"{study.name}: {study.case}")
        figures.append(_save(fig, figure_path(out, "time_vs_N", fmt)))
    if df["gap"].notna().any():
        fig, _ = plot_study_gaps(df)
        figures.append(_save(fig, figure_path(out, "switched_gaps", fmt)))
    if (df["formulation"] == "cia").any() and df["switches"].notna().any():
        fig, _ = plot_study_switches(df, title=f"{study.name}: {study.case}")
        figures.append(_save(fig, figure_path(out, "switches_vs_cost", fmt)))
    if not df.empty:
        fig, _ = plot_study_configs(df, title=f"{study.name}: time and iterations per run")
        figures.append(_save(fig, figure_path(out, "configurations", fmt)))
    total = study_size(study).runs
    robot = study.problem is None
    what = "case" if robot else "problem"
    lines = [
        f"# Study `{study.name}`",
        "",
        study.description or "",
        "",
        f"- {what}: `{study.case}` (T = {study.T:g} s), from `{study.scenario_file.name}`",
        f"- grid sizes N: {', '.join(map(str, study.N))}; schemes: "
        f"{', '.join(study.schemes)}; state equations: {', '.join(study.state_equations)}",
        f"- methods: {', '.join(f'{m.name} ({m.formulation}, {m.solver})' for m in study.methods)}",
        f"- runs stored: {len(df)} of {total}; failed (normalized status not optimal or "
        f"acceptable): {_failure_counts(df)}",
        f"- sum of run wall times: {df['wall_time_s'].sum():.1f} s",
        "",
    ]
    if len(df) < total:
        lines += [
            f"**Incomplete:** {total - len(df)} runs are not stored yet; run the study "
            "again to finish it (finished runs are skipped).",
            "",
        ]
    if (df["formulation"] == "minlp").any():
        lines += _minlp_section(df, robot)
    lines += _cia_section(df, "robot's plan" if robot else "problem's solution")
    lines += _switched_section(df)
    lines += _ranking_section(df)
    lines += _pivot_section(df)
    lines += _config_section(df)
    if figures:
        lines += ["## Figures", "", *[f"![{p.stem}]({p.name})" for p in figures], ""]
    return write_text(out / "report.md", "\n".join(lines))
