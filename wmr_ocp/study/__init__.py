"""The study layer: declared studies (``studies/*.toml``), run in parallel and stored.

``load_study`` validates a study file; ``run_study`` runs what is not yet stored;
``write_report`` turns the rows into figures and ``report.md``.
"""

from .report import write_report
from .runner import EXECUTORS, StudyOutcome, results_frame, run_study
from .runs import RESULT_COLUMNS, execute_run
from .spec import METHOD_FORMULATIONS, MethodSpec, RunSpec, StudySpec, load_study

__all__ = [
    "EXECUTORS",
    "METHOD_FORMULATIONS",
    "RESULT_COLUMNS",
    "MethodSpec",
    "RunSpec",
    "StudyOutcome",
    "StudySpec",
    "execute_run",
    "load_study",
    "results_frame",
    "run_study",
    "write_report",
]
