"""Exceptions raised by wmr_ocp for bad input and for faults at run time.

They are ordinary exceptions with a message written for the user: the CLI prints the
message alone, without a traceback (exit status 2 for bad input, 1 for a fault).
"""

from __future__ import annotations

from pathlib import Path


class WmrOcpError(Exception):
    """Base class of every error wmr_ocp raises on purpose."""


class ConfigError(WmrOcpError, ValueError):
    """A configuration file (model, scenario, solver or study) is not valid.

    Parameters
    ----------
    file
        The file that holds the bad value (or ``"<memory>"`` for data built in code).
    key
        The dotted key path of the bad value, for example ``"robot.m_b"``.
    message
        What is wrong and what is allowed.
    """

    def __init__(self, file: str | Path, key: str, message: str) -> None:
        self.file = str(file)
        self.key = key
        self.message = message
        where = f"{self.file}: key '{key}'" if key else self.file
        super().__init__(f"{where}: {message}")


class UserCodeError(WmrOcpError):
    """The user's own code failed: a problem file's ``problem()`` or a declaration's
    function (``vector_field``, ``running_cost``, ...) raised, or returned a value the
    toolkit cannot use.

    The message names the function and the user's own line; when the user's function
    raised, that exception is the ``__cause__``.
    """


class FaultError(WmrOcpError):
    """A fault at run time, not bad input: a worker process died, a file could not be
    written after the work was done.

    The message says what was kept. The CLI prints it alone and exits with status 1
    (bad input is 2), because the same command may well succeed when started again.
    """


class UnwrittenFileError(FaultError):
    """A file that could not be written after the work was done (a full disk, a
    file-size limit).

    Parameters
    ----------
    path
        The file.
    reason
        The operating system's words ("No space left on device").
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"cannot write {self.path}: {reason}")


class NoSolutionError(FaultError, ValueError):
    """A model was read as a solution, but no solver has loaded a point into it: its
    values are start values (a model never solved, or a solve that returned no point).
    A fault at run time (exit status 1): the input may be fine."""
