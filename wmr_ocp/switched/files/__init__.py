"""Problem files: anyone's switched problem as a Python file, and what ``wmr-ocp solve``
and ``wmr-ocp run`` do with one."""

from wmr_ocp.switched.files.problemfile import ProblemFile, is_problem_file, load_problem

__all__ = ["ProblemFile", "is_problem_file", "load_problem"]
