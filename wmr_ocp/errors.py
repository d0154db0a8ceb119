"""Exceptions raised by wmr_ocp for bad input.

They are ordinary exceptions with a message written for the user: the CLI prints the
message alone, without a traceback.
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
