"""The paper's Table II as data: the embedded problem against the mixed-integer one.

:func:`table_ii` turns a study's rows into one row per grid size N: the embedded optimum
``J_E``, the best switched cost ``J_S`` found (MINLP incumbents and the SUR and CIA
re-solves, all feasible points of the mixed-integer problem), whether ``J_E <= J_S``
held, the bang-bang share of the embedded alpha, and per MINLP solver its ``J_S``, nodes
and time over the embedded method's; plus notes that say why a relation failed, as far as
the rows tell. :func:`cia_table` reads ``J_E <= J_CIA(K)`` and the gap per switch limit
``K``. :mod:`wmr_ocp.hilare.study.report` renders them.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pandas as pd

REL_TOL = 1e-6
"""``J_E <= J_S (1 + REL_TOL)`` is the checked relation."""


def growth_exponent(g: pd.DataFrame) -> float | None:
    """Least-squares exponent p of wall time ~ N^p over the runs that were not cut off."""
    g = g[g["normalized"] != "time_limit"]
    g = g[(g["wall_time_s"] > 0) & g["N"].notna()]
    if g["N"].nunique() < 3:
        return None
    p = np.polyfit(np.log(g["N"].astype(float)), np.log(g["wall_time_s"].astype(float)), 1)
    return float(p[0])


WEAK_GAP = 0.1
"""A dual bound more than this share below ``J_E`` is reported as weak."""


def _num(x) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def table_ii(df: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per N: J_E, the best switched cost J_S, the relation, bang-bang share, times.

    ``J_S`` is the best cost of a switched point any method found: an MINLP solver's
    incumbent (optimal or not), the SUR re-solve or a CIA re-solve. The relation checked is
    ``J_E <= J_S (1 + REL_TOL)``. Per MINLP method: its ``J_S``, nodes, and its wall time
    over the embedded method's (all starts included); for SCIP also its dual bound and the
    gap of ``J_E`` over it.

    Returns
    -------
    (table, notes)
    """
    rows, notes = [], []
    minlp_methods = list(dict.fromkeys(df.loc[df["formulation"] == "minlp", "method"]))
    for N, g in df.groupby("N"):
        emb = g[(g["formulation"] == "embedded") & g["success"].fillna(False).astype(bool)]
        if emb.empty:
            notes.append(f"N = {N}: no successful embedded solve, so no relation to check.")
            continue
        e = emb.sort_values("objective").iloc[0]
        J_E, t_E = float(e["objective"]), float(e["wall_time_s"])
        n_starts = len(json.loads(e["starts"])) if isinstance(e.get("starts"), str) else 1
        cands = g[g["formulation"].isin(["minlp", "sur", "cia"])].copy()
        cands["J"] = [_num(x) for x in cands["objective"]]
        cands = cands[cands["J"].notna()]
        best = cands.sort_values("J").iloc[0] if not cands.empty else None
        J_S = float(best["J"]) if best is not None else None
        held = None if J_S is None else J_E <= J_S * (1 + REL_TOL)
        row = {
            "N": int(N),
            "J_E": J_E,
            "best J_S": J_S,
            "by": best["method"] if best is not None else "-",
            "J_E <= J_S": "-" if held is None else ("yes" if held else "NO"),
            "bang-bang share": e["bang_bang_fraction"],
            "start": f"{e.get('start_strategy') or 'linear'} ({n_starts} starts)",
            "embedded time [s]": t_E,
        }
        # Switched points found without the embedded solution's help: MINLP runs that
        # were not started from it (SUR, CIA and SCIP's start come from the embedded solve).
        own = cands[(cands["formulation"] == "minlp") & cands["J_start"].isna()]
        row["best independent J_S"] = float(own["J"].min()) if not own.empty else None
        restarts = [_num(x) for x in g["J_E_restart"]]
        row["J_E restarted"] = min([J_E, *[x for x in restarts if x is not None]])
        if held is False:
            notes.append(
                f"N = {N}: J_E = {J_E:.6g} > J_S = {J_S:.6g} ({best['method']}): the relation "
                "failed. Both are local solutions of a nonconvex NLP: any switched point is "
                "a point of the embedded problem, so the embedded solve stopped at a local "
                "optimum that this switched point beats."
            )
        for meth in minlp_methods:
            r = g[g["method"] == meth]
            if r.empty:
                row[f"{meth}: J_S"] = row[f"{meth}: nodes"] = row[f"{meth}: time ratio"] = None
                continue
            r = r.iloc[0]
            Js, nodes = _num(r["objective"]), _num(r["nodes"])
            row[f"{meth}: J_S"] = Js
            row[f"{meth}: nodes"] = None if nodes is None else int(nodes)
            row[f"{meth}: time ratio"] = float(r["wall_time_s"]) / t_E if t_E > 0 else None
            if Js is None:
                notes.append(
                    f"N = {N}, {meth}: no mixed-integer solution ({r['status']}, "
                    f"{float(r['wall_time_s']):.1f} s). {r['message'] or ''}".strip()
                )
            elif r["normalized"] != "optimal":
                notes.append(
                    f"N = {N}, {meth}: {r['status']} after {float(r['wall_time_s']):.1f} s; "
                    f"J_S = {Js:.6g} is its incumbent, not a proven optimum."
                )
            j_start = _num(r.get("J_start"))
            if Js is not None and j_start is not None:
                better = Js < j_start * (1 - REL_TOL)
                notes.append(
                    f"N = {N}, {meth}: started from the rounded embedded solution "
                    f"(J = {j_start:.6g}); "
                    + (f"it improved it to {Js:.6g}." if better else "it found nothing better.")
                )
            bound = _num(r["bound"])
            if r["solver"] == "scip" and bound is not None:
                gap = (J_E - bound) / abs(J_E)
                row["scip: bound"] = bound
                row["scip: gap to J_E"] = gap
                notes.append(
                    f"N = {N}, {meth}: dual bound {bound:.6g}, a valid global lower bound; "
                    f"J_E is {100 * gap:.1f} % above it"
                    + (" (a weak bound: it proves little)." if gap > WEAK_GAP else ".")
                    + (" J_E is BELOW it." if J_E < bound * (1 - REL_TOL) else "")
                )
        rows.append(row)
    return pd.DataFrame(rows), notes


def time_notes(tab: pd.DataFrame, minlp_methods: list[str]) -> list[str]:
    """Whether the embedded method (all starts) is faster than each branching solver."""
    out = []
    for meth in minlp_methods:
        col, nodes = f"{meth}: time ratio", f"{meth}: nodes"
        if col not in tab:
            continue
        branched = tab[tab[nodes].fillna(0) > 0]
        root = tab[tab[nodes].notna() & (tab[nodes] == 0)]
        if not branched.empty:
            r = branched[col].astype(float)
            out.append(
                f"{meth} branched at N = {', '.join(map(str, branched['N']))}: its time over "
                f"the embedded method's is {r.min():.2f} to {r.max():.2f} "
                f"({'always above 1' if (r > 1).all() else 'NOT always above 1'})."
            )
        if not root.empty:
            r = root[col].astype(float)
            out.append(
                f"{meth} ended at the root (0 nodes) at N = {', '.join(map(str, root['N']))}: "
                "its root relaxation is the embedded problem and came out integral, so it "
                f"did not branch; time ratio {r.min():.2f} to {r.max():.2f}."
            )
    return out


def _limit(x) -> float:
    """A switch limit for sorting: no limit last."""
    v = _num(x)
    return math.inf if v is None else v


def _cia_word(r) -> str:
    status = r.get("cia_status")
    if not isinstance(status, str):
        return "-"
    gap = _num(r.get("cia_gap"))
    return status if not gap else f"{status} (gap {gap:.2g})"


def cia_table(df: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per N and switch limit ``K``: ``J_E <= J_CIA(K)`` and the gap as ``K`` grows.

    One row per ``cia`` run (sorted by its limit, no limit last) and per ``sur`` run of
    the grid: the schedule's switches and CIA deviation, the CIA solve's status, the
    switched cost ``J`` (the continuous controls re-solved with the schedule fixed: a
    point of the mixed-integer problem of the same grid), the relation
    ``J_E <= J (1 + REL_TOL)``, the gap ``(J - J_E) / |J_E|`` and, where asked, the cost
    after switching-time optimization and its gap. ``J_E`` is the best successful
    embedded solve of the same N (without an ``embedded`` method: the best embedded solve
    the schedules came from).

    Returns
    -------
    (table, notes)
        An empty table for a study without ``cia`` runs.
    """
    rows, notes = [], []
    if not (df["formulation"] == "cia").any():
        return pd.DataFrame(rows), notes
    for N, g in df.groupby("N"):
        sub = g[g["formulation"].isin(["cia", "sur"])].copy()
        if sub.empty:
            continue
        emb = g[(g["formulation"] == "embedded") & g["success"].fillna(False).astype(bool)]
        own = [x for x in map(_num, sub["J_E"]) if x is not None]
        J_E = float(emb["objective"].min()) if not emb.empty else (min(own) if own else None)
        if J_E is None:
            notes.append(f"N = {N}: no successful embedded solve, so no relation to check.")
            continue
        sub["order"] = [
            (1, 0.0) if f == "sur" else (0, _limit(k))
            for f, k in zip(sub["formulation"], sub["max_switches"], strict=True)
        ]
        sub["ok"] = sub["success"].fillna(False).astype(bool)
        trend = []
        for _, r in sub.sort_values("order").iterrows():
            J = _num(r["objective"]) if r["ok"] else None
            held = None if J is None else J_E <= J * (1 + REL_TOL)
            gap = None if J is None else (J - J_E) / abs(J_E)
            J_sto = _num(r.get("J_sto"))
            is_cia = r["formulation"] == "cia"
            K = _num(r.get("max_switches"))
            rows.append(
                {
                    "N": int(N),
                    "method": r["method"],
                    "K": ("none" if K is None else int(K)) if is_cia else "-",
                    "switches": None if _num(r["switches"]) is None else int(r["switches"]),
                    "deviation": _num(r.get("cia_deviation")),
                    "CIA": _cia_word(r) if is_cia else "-",
                    "J_E": J_E,
                    "J": J,
                    "J_E <= J": "-" if held is None else ("yes" if held else "NO"),
                    "gap [%]": None if gap is None else 100 * gap,
                    "J after STO": J_sto,
                    "STO gap [%]": None if J_sto is None else 100 * (J_sto - J_E) / abs(J_E),
                    "STO switches": _num(r.get("sto_switches")),
                }
            )
            if J is None:
                notes.append(
                    f"N = {N}, {r['method']}: no switched cost ({r['status']}). "
                    f"{r['message'] or ''}".strip()
                )
            elif held is False:
                notes.append(
                    f"N = {N}, {r['method']}: J = {J:.6g} < J_E = {J_E:.6g}: the relation "
                    "failed. The schedule with its controls re-solved is a point of the "
                    "embedded problem, so the embedded solve stopped at a local optimum "
                    "that this switched point beats."
                )
            if is_cia and gap is not None:
                trend.append(("none" if K is None else str(int(K)), gap))
            if J_sto is not None and J_sto < J_E * (1 - REL_TOL):
                notes.append(
                    f"N = {N}, {r['method']}: after switching-time optimization "
                    f"{J_sto:.6g}, below J_E = {J_E:.6g}. That cost is on the stage grid "
                    "(each stage's steps scaled with its duration, up to 2 T / N long), not "
                    "on the grid of J_E: on a problem whose discretized cost depends on the "
                    "step, the optimizer can gain from the longer steps; compare such "
                    "values on a finer grid or in continuous time before reading them as "
                    "better switched trajectories."
                )
        if len(trend) > 1:
            gaps = [x for _, x in trend]
            falls = all(b <= a + REL_TOL for a, b in itertools.pairwise(gaps))
            notes.append(
                f"N = {N}: the gap over K = {', '.join(k for k, _ in trend)}: "
                f"{', '.join(f'{100 * x:.3g} %' for x in gaps)}; "
                + (
                    "it falls as K grows."
                    if falls
                    else "it does not fall with every K: CIA minimizes the deviation from "
                    "the embedded weights, not the cost, and a schedule closer to them can "
                    "cost more."
                )
            )
    return pd.DataFrame(rows), notes
