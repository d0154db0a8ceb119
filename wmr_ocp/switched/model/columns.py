"""The column names of the output tables, and the names a declaration therefore may not use.

A declaration's names become columns:

* ``solution.csv`` (:meth:`~wmr_ocp.switched.results.solution.Solution.to_dataframe`): ``t``, the
  states, ``alpha_<mode>``, ``<control>_<mode>``, ``active_mode``;
* ``trajectory.csv`` of a closed loop: the plant's ``t``, states and ``mode``
  (:meth:`~wmr_ocp.switched.loop.plants.VectorFieldPlant.frame`), then ``alpha_<mode>``,
  ``solve_status`` and ``solve_fallback`` (:func:`~wmr_ocp.switched.loop.closed_loop.step_frame`);
* ``steps.csv``: :data:`~wmr_ocp.switched.loop.closed_loop.BASE_COLUMNS`, ``alpha_<mode>``,
  ``<control>_<mode>``;
* ``schedule.csv``: ``mode``, ``t_start``, ``t_end``, ``<control>_<mode>``.

Two names that make one column of a table would overwrite each other without a word (a
state ``t`` replaces the time in ``solution.csv``; a state ``mode`` is replaced by mode
names in ``trajectory.csv``; a control ``solve`` of a mode ``time_s`` would be written as
the solve times of ``steps.csv``), so the declaration's check refuses them, and names that
cannot be a column at all (empty, or with a comma or a line break).
"""

from __future__ import annotations

from collections.abc import Sequence

TABLES = {
    "solution.csv": ("t", "states", "weights", "controls", "active_mode"),
    "trajectory.csv": (
        *("t", "states", "mode", "weights", "controls", "solve_status", "solve_fallback"),
    ),
    "steps.csv": (
        *("step", "t", "status", "normalized", "iterations", "solve_time_s", "objective"),
        *("fallback", "solve", "weights", "controls", "late", "delay_s", "lead_s"),
    ),
    "schedule.csv": ("mode", "t_start", "t_end", "controls"),
}
"""Each table's columns in order: a column's own name, or ``states``, ``weights``
(``alpha_<mode>``) and ``controls`` (``<control>_<mode>``) for the declaration's."""

FIXED_COLUMNS = sorted(
    {c for cols in TABLES.values() for c in cols} - {"states", "weights", "controls"}
)
"""The columns that are not made from the declaration's names."""


def weight_column(mode: str) -> str:
    """The column of a mode's weight."""
    return f"alpha_{mode}"


def control_column(mode: str, control: str) -> str:
    """The column of a mode's control."""
    return f"{control}_{mode}"


def column_name_problem(name) -> str | None:
    """Why ``name`` cannot be (part of) a column name of the output tables, or None."""
    if not isinstance(name, str) or not name:
        return f"must be a non-empty string, got {name!r}"
    if any(ch in name for ch in ",\n\r"):
        return (
            f"{name!r} cannot name a column of the output tables (solution.csv, "
            "trajectory.csv): no commas or line breaks"
        )
    return None


def column_collision(
    states: Sequence[str], modes: Sequence[tuple[str, Sequence[str]]]
) -> tuple[str, str] | None:
    """The first two names that make one column of a table: ``(field, message)``, or None.

    Parameters
    ----------
    states
        State names.
    modes
        ``(mode, control names)`` of each mode.

    Returns
    -------
    (str, str) or None
        The declaration's field to blame (``"states"`` or
        ``"modes['k'].controls['c']"``) and what it collides with. The columns are
        claimed in the order fixed columns, weights, controls, states, and the later
        claim is blamed (a state before a control, a control before a mode).
    """
    order = ("fixed", "weights", "controls", "states")
    for table, columns in TABLES.items():
        claims: dict[str, list[tuple[str, str, str]]] = {kind: [] for kind in order}
        for c in columns:
            if c not in ("states", "weights", "controls"):
                claims["fixed"].append((c, "", f"the column {c!r} of {table}"))
        if "weights" in columns:
            for k, _ in modes:
                col = weight_column(k)
                what = f"the column {col!r} of {table} (the weight of mode {k!r})"
                claims["weights"].append((col, "", what))
        if "controls" in columns:
            for k, controls in modes:
                for c in controls:
                    col = control_column(k, c)
                    what = f"the column {col!r} of {table} (control {c!r} of mode {k!r})"
                    claims["controls"].append((col, f"modes[{k!r}].controls[{c!r}]", what))
        if "states" in columns:
            claims["states"] = [(s, "states", f"the state {s!r}") for s in states]
        owner: dict[str, str] = {}
        for kind in order:
            for col, field, what in claims[kind]:
                if col in owner:
                    if kind == "states":
                        return (
                            field,
                            f"the state {col!r} collides with {owner[col]}; choose another name",
                        )
                    return (
                        field,
                        f"its column {col!r} of {table} collides with {owner[col]}; "
                        "choose another name",
                    )
                owner[col] = what
    return None
