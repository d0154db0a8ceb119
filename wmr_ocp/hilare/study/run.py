"""Running a study of the robot on the generic runner (:mod:`wmr_ocp.switched.study`)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from wmr_ocp.hilare.study.jobs import EXTRA_COLUMNS, RESULT_COLUMNS, execute_run
from wmr_ocp.hilare.study.spec import StudySpec
from wmr_ocp.switched.study.runner import StudyOutcome, run_jobs


def longest_first(payload: dict) -> tuple:
    """Mixed-integer runs, then large grids, first: a pool of workers ends together."""
    return (payload["formulation"] != "minlp", -payload["N"])


def run_study(study: StudySpec, out: str | Path, **options) -> StudyOutcome:
    """Run every unfinished run of ``study``; store each at once; write ``results.csv``
    with the columns :data:`~wmr_ocp.hilare.study.jobs.RESULT_COLUMNS` first.

    ``options`` are those of :func:`~wmr_ocp.switched.study.runner.run_jobs`
    (``workers``, ``executor``, ``address``, ``on_result``, ``on_start``,
    ``retry_failed``, ``on_warning``). Every run is listed first: count them with
    :func:`~wmr_ocp.hilare.study.size.study_size` before a study of unknown size.
    """
    runs = [(r.config_hash, asdict(r)) for r in study.runs()]
    columns = (*RESULT_COLUMNS, *EXTRA_COLUMNS)
    return run_jobs(runs, execute_run, out, columns=columns, order=longest_first, **options)
