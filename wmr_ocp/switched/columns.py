"""The column names of the output tables, and the names a declaration therefore may not use.

A declaration's names become columns: ``solution.csv``
(:meth:`~wmr_ocp.switched.solution.Solution.to_dataframe`) has ``t``, the states,
``alpha_<mode>``, ``<control>_<mode>`` and ``active_mode``; ``trajectory.csv`` of a closed
loop has the plant's ``t``, states and ``mode``
(:meth:`~wmr_ocp.switched.vfplant.VectorFieldPlant.frame`), then ``alpha_<mode>``,
``solve_status`` and ``solve_fallback`` (:func:`~wmr_ocp.switched.horizon.step_frame`).
Two names that make one column would overwrite each other without a word (a state ``t``
replaces the time in ``solution.csv``; a state ``mode`` is replaced by mode names in
``trajectory.csv``), so the declaration's check refuses them, and names that cannot be a
column at all (empty, or with a comma or a line break).
"""

from __future__ import annotations

from collections.abc import Sequence

FIXED_COLUMNS = {
    "t": "the time column 't' of solution.csv and trajectory.csv",
    "active_mode": "the column 'active_mode' of solution.csv (the dominant mode)",
    "mode": "the column 'mode' of trajectory.csv (the plant's mode)",
    "solve_status": "the column 'solve_status' of trajectory.csv",
    "solve_fallback": "the column 'solve_fallback' of trajectory.csv",
}
"""The columns that are not made from the declaration's names, and what they hold."""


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
    """The first two names that make one column: ``(field, message)``, or None.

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
    owner = dict(FIXED_COLUMNS)
    for k, _ in modes:
        owner[weight_column(k)] = (
            f"the column {weight_column(k)!r} of solution.csv and trajectory.csv "
            f"(the weight of mode {k!r})"
        )
    for k, controls in modes:
        for c in controls:
            col = control_column(k, c)
            if col in owner:
                return (
                    f"modes[{k!r}].controls[{c!r}]",
                    f"its column {col!r} of solution.csv collides with {owner[col]}; "
                    "choose another name",
                )
            owner[col] = f"the column {col!r} of solution.csv (control {c!r} of mode {k!r})"
    for s in states:
        if s in owner:
            return ("states", f"the state {s!r} collides with {owner[s]}; choose another name")
    return None
