"""A study's figures and ``report.md``, read from its stored rows.

For a study with mixed-integer runs the report is in the terms of the paper's Table II,
per grid size N: the embedded optimum ``J_E``, the best switched cost ``J_S`` found (over
the MINLP solvers and the sum-up-rounding re-solve, both feasible points of the
mixed-integer problem), whether ``J_E <= J_S`` held, the bang-bang share of the embedded
alpha, and the time ratio MINLP / embedded. Every relation that failed gets a note that
says why, as far as the rows tell (a local optimum, a time limit, no solution).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..plotting import (
    config_label,
    plot_study_configs,
    plot_study_gaps,
    plot_study_scaling,
    save_figure,
)
from .runner import results_frame
from .spec import StudySpec

REL_TOL = 1e-6
"""``J_E <= J_S (1 + REL_TOL)`` is the checked relation."""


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


def _growth(g: pd.DataFrame) -> float | None:
    """Least-squares exponent p of wall time ~ N^p over the runs that were not cut off."""
    g = g[g["normalized"] != "time_limit"]
    g = g[(g["wall_time_s"] > 0) & g["N"].notna()]
    if g["N"].nunique() < 3:
        return None
    p = np.polyfit(np.log(g["N"].astype(float)), np.log(g["wall_time_s"].astype(float)), 1)
    return float(p[0])


def table_ii(df: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per N: J_E, best J_S, the relation, bang-bang share, time ratios; and the notes.

    Returns
    -------
    (table, notes)
    """
    rows, notes = [], []
    root_only: dict[str, list[int]] = {}
    minlp_methods = list(dict.fromkeys(df.loc[df["formulation"] == "minlp", "method"]))
    for N, g in df.groupby("N"):
        emb = g[(g["formulation"] == "embedded") & g["success"].fillna(False).astype(bool)]
        if emb.empty:
            notes.append(f"N = {N}: no successful embedded solve, so no relation to check.")
            continue
        e = emb.sort_values("objective").iloc[0]
        J_E, t_E = float(e["objective"]), float(e["wall_time_s"])
        cands = g[g["formulation"].isin(["minlp", "sur"]) & g["objective"].notna()]
        best = cands.sort_values("objective").iloc[0] if not cands.empty else None
        row = {
            "N": int(N),
            "J_E": J_E,
            "best J_S": float(best["objective"]) if best is not None else None,
            "by": best["method"] if best is not None else "-",
            "J_E <= J_S": "-",
            "bang-bang share": e["bang_bang_fraction"],
            "embedded time [s]": t_E,
        }
        held = True
        checked = pairs = pairs_held = 0
        restarts: list[float] = []
        for meth in minlp_methods:
            r = g[g["method"] == meth]
            if r.empty:
                row[f"{meth}: J_S"] = None
                row[f"{meth}: time ratio"] = None
                continue
            r = r.iloc[0]
            J_S = r["objective"]
            row[f"{meth}: J_S"] = J_S
            row[f"{meth}: time ratio"] = float(r["wall_time_s"]) / t_E if t_E > 0 else None
            if J_S is None or not math.isfinite(float(J_S)):
                notes.append(
                    f"N = {N}, {meth}: no mixed-integer solution ({r['status']}; "
                    f"{float(r['wall_time_s']):.1f} s). {r['message'] or ''}".strip()
                )
                continue
            if r["normalized"] != "optimal":
                notes.append(
                    f"N = {N}, {meth}: {r['status']} after {float(r['wall_time_s']):.1f} s; "
                    f"J_S = {float(J_S):.6g} is its incumbent, not a proven optimum"
                    + (
                        f" (bound {float(r['bound']):.6g})."
                        if r["bound"] is not None and math.isfinite(float(r["bound"]))
                        else "."
                    )
                )
            if float(J_S) < J_E * (1 - REL_TOL):
                reason = (
                    "both are local solutions of a nonconvex NLP: the embedded solve "
                    "stopped at a local optimum that this switched point beats (any "
                    "feasible point of the MINLP is feasible for the embedded problem, "
                    "so the embedded global optimum is at most this J_S)"
                )
                if r["normalized"] == "optimal":
                    held = False
                    notes.append(
                        f"N = {N}: J_E = {J_E:.6g} > J_S = {float(J_S):.6g} ({meth}, "
                        f"claims optimality): the relation failed; {reason}."
                    )
                else:
                    notes.append(
                        f"N = {N}: {meth}'s incumbent {float(J_S):.6g} is below J_E = "
                        f"{J_E:.6g}; {reason}."
                    )
            if r["normalized"] == "optimal":
                checked += 1
                if r["nodes"] is not None and float(r["nodes"]) == 0:
                    root_only.setdefault(meth, []).append(int(N))
            restart = r.get("J_E_restart")
            if restart is not None and math.isfinite(float(restart)):
                restarts.append(float(restart))
                pairs += 1
                if float(restart) <= float(J_S) * (1 + REL_TOL):
                    pairs_held += 1
                else:
                    notes.append(
                        f"N = {N}, {meth}: the embedded solve started from this switched point "
                        f"ends at {float(restart):.6g} > J_S = {float(J_S):.6g} (IPOPT left "
                        "the point for a worse local optimum)."
                    )
                if float(J_S) < J_E * (1 - REL_TOL) and float(restart) <= float(J_S) * (
                    1 + REL_TOL
                ):
                    notes.append(
                        f"N = {N}, {meth}: started from its switched point, the embedded "
                        f"solve reaches J_E = {float(restart):.6g} <= J_S = {float(J_S):.6g}: "
                        "the relation holds for that local optimum; the cold embedded solve "
                        "had stopped at a poorer one."
                    )
            if r["bound"] is not None and r["solver"] == "scip":
                b = float(r["bound"])
                notes.append(
                    f"N = {N}, {meth}: SCIP's dual bound {b:.6g} is a valid global lower "
                    f"bound of the mixed-integer problem; J_E = {J_E:.6g} is "
                    + ("above it." if J_E >= b else "BELOW it.")
                )
        sur = g[(g["formulation"] == "sur") & g["objective"].notna()]
        if not sur.empty and float(sur["objective"].iloc[0]) < J_E * (1 - REL_TOL):
            held = False
            notes.append(
                f"N = {N}: the SUR re-solve ({float(sur['objective'].iloc[0]):.6g}) is below "
                f"J_E = {J_E:.6g}: the re-solve, started from the rounded embedded point, "
                "found a better local optimum than the embedded solve."
            )
        row["J_E restarted"] = min([J_E, *restarts])
        row["restarted J_E <= J_S"] = f"{pairs_held} of {pairs}" if pairs else "-"
        if checked:
            row["J_E <= J_S"] = "yes" if held else "NO"
        else:
            row["J_E <= J_S"] = "not checked" if held else "NO"
            if held and minlp_methods:
                notes.append(f"N = {N}: no MINLP solver claimed optimality; nothing to check.")
        rows.append(row)
    for meth, Ns in root_only.items():
        notes.insert(
            0,
            f"{meth}, N = {', '.join(map(str, Ns))}: the search ended at the root (0 nodes). "
            "The root relaxation is the embedded problem, and it came out integral "
            "(bang-bang alpha), so the MINLP cost about one NLP solve.",
        )
    return pd.DataFrame(rows), notes


def _minlp_section(df: pd.DataFrame) -> list[str]:
    tab, notes = table_ii(df)
    out = ["## Table II: embedded against mixed-integer", ""]
    if tab.empty:
        return [*out, "No grid size has a successful embedded solve.", ""]
    held = tab["J_E <= J_S"].isin(["yes", "not checked"]).sum()
    core = [
        "N",
        "J_E",
        "J_E restarted",
        "best J_S",
        "by",
        "J_E <= J_S",
        "restarted J_E <= J_S",
        "bang-bang share",
        "embedded time [s]",
    ]
    per = [c for c in tab.columns if c not in core]
    out += [
        f"`J_E <= J_S (1 + {REL_TOL:g})` held on {held} of {len(tab)} grid sizes "
        "(checked where the embedded solve and an MINLP solver both claim optimality; "
        "`J_S` is the best switched cost found: MINLP incumbents and the SUR re-solve).",
        "",
        "Bonmin's and MindtPy's optimality claims and bounds assume a convex problem; this "
        "one is not, so they are local statements. SCIP's dual bound is the only valid "
        "global lower bound here.",
        "",
        "The problem is nonconvex and IPOPT's optimum is local, so each MINLP solution was "
        "also handed back to the embedded problem (alpha relaxed again, IPOPT from that "
        "point): `J_E restarted` is the best embedded cost so found, and `restarted J_E <= "
        "J_S` counts the MINLP solutions for which the embedded local optimum next to them "
        "is no worse than them.",
        "",
        _table(core, tab[core].values.tolist()),
        "",
        "### Each MINLP solver: its J_S, and its wall time over the embedded one",
        "",
        _table(["N", *per], tab[["N", *per]].values.tolist()),
        "",
        "Time ratio = MINLP wall time / embedded wall time at the same N (each MINLP solver "
        "runs with the time limit of its configuration).",
        "",
    ]
    growth = []
    for name, g in df.groupby("method", sort=False):
        p = _growth(g)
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
        "`duty_cycle`: the embedded plan's mode weights realized as sub-intervals "
        "(paper III-E) and simulated on the exact hybrid plant; its cost is (20)-(21) on "
        "the plant's trajectory, with the plant's exact friction, so it can fall below "
        "`J_E` (the controller plans with the smoothed, dynamic-coefficient friction). "
        "`sur`: sum-up rounding of alpha on the grid, then the continuous controls "
        "re-solved with the rounded modes fixed (a feasible point of the MINLP).",
        "",
        _table(["N", "method", "J_E", "J", "gap [%]", "terminal error", "status"], rows),
        "",
    ]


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


def write_report(study: StudySpec, rows: list[dict], out: str | Path) -> Path:
    """Write the figures and ``report.md`` of a study's rows into ``out``.

    Figures: ``time_vs_N.png`` (solve time against N, log scale, and objective against
    N per method; when the study has several N), ``switched_gaps.png`` (when it has
    duty-cycle or SUR runs) and ``configurations.png`` (time and iterations per run).

    Returns
    -------
    The path of ``report.md``.
    """
    out = Path(out)
    df = results_frame(rows)
    df["wall_time_s"] = pd.to_numeric(df["wall_time_s"], errors="coerce")
    figures = []
    if not df.empty and df["N"].nunique() > 1:
        fig, _ = plot_study_scaling(df, title=f"{study.name}: {study.scenario.name}")
        figures.append(save_figure(fig, out / "time_vs_N.png"))
    if df["gap"].notna().any():
        fig, _ = plot_study_gaps(df)
        figures.append(save_figure(fig, out / "switched_gaps.png"))
    if not df.empty:
        fig, _ = plot_study_configs(df, title=f"{study.name}: time and iterations per run")
        figures.append(save_figure(fig, out / "configurations.png"))
    total = len(study.runs())
    lines = [
        f"# Study `{study.name}`",
        "",
        study.description or "",
        "",
        f"- scenario: `{study.scenario.name}` (T = {study.scenario.T:g} s), from "
        f"`{study.scenario_file.name}`",
        f"- grid sizes N: {', '.join(map(str, study.N))}; schemes: "
        f"{', '.join(study.schemes)}; state equations: {', '.join(study.state_equations)}",
        f"- methods: {', '.join(f'{m.name} ({m.formulation}, {m.solver})' for m in study.methods)}",
        f"- runs stored: {len(df)} of {total}; failed (status error): "
        f"{int((df['status'] == 'error').sum()) if len(df) else 0}",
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
        lines += _minlp_section(df)
    lines += _switched_section(df)
    lines += _pivot_section(df)
    lines += _config_section(df)
    if figures:
        lines += ["## Figures", "", *[f"![{p.stem}]({p.name})" for p in figures], ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
