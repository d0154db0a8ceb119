"""The study layer: declared studies (``studies/*.toml``), run in parallel and stored.

``load_study`` validates a study file; ``study_size`` counts its runs (and guesses their
time) from the axes; ``run_study`` runs what is not yet stored; ``write_report`` turns the
rows into figures and ``report.md``.
"""

from wmr_ocp.hilare.study.jobs import RESULT_COLUMNS, execute_run
from wmr_ocp.hilare.study.report import write_report
from wmr_ocp.hilare.study.run import run_study
from wmr_ocp.hilare.study.size import StudySize, study_size
from wmr_ocp.hilare.study.spec import (
    METHOD_FORMULATIONS,
    MethodSpec,
    RunSpec,
    StudySpec,
    load_study,
)
from wmr_ocp.switched.study.runner import EXECUTORS, StudyOutcome, results_frame

__all__ = [
    "EXECUTORS",
    "METHOD_FORMULATIONS",
    "RESULT_COLUMNS",
    "MethodSpec",
    "RunSpec",
    "StudyOutcome",
    "StudySize",
    "StudySpec",
    "execute_run",
    "load_study",
    "results_frame",
    "run_study",
    "study_size",
    "write_report",
]
