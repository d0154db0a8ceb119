"""The user's own functions, called so that their errors are reported as theirs.

A declaration's functions (``vector_field``, ``running_cost``, ``path_cost``, ``declare``,
``terminal_cost``) and a problem file's ``problem()`` are the user's code. :func:`call`
runs one of them; when it raises, a :class:`~wmr_ocp.errors.UserCodeError` says in one
line which function failed, the exception's type and message, and the user's own line:
the innermost frame of the traceback that is in neither this toolkit, an installed
package (Pyomo, CasADi) nor the standard library. The user's exception is its
``__cause__``. :func:`not_a_value` says what is wrong with a value the user returned,
:func:`defined_at` where a function that returned it is written.

The builder calls the declaration's functions through :func:`vector_field_values` (a
list of one value per state), :func:`cost_value` (one value) and :func:`call_declare`
(which may neither replace the builder's components nor take the names it uses later).

Pyomo logs an error of its own when a rule raises ("Rule failed when generating
expression ...", and an empty ``ERROR:`` line from a DAE transformation) before it passes
the exception on. Inside :func:`quiet_pyomo` those records are dropped while a
:class:`~wmr_ocp.errors.UserCodeError` is on its way out, so that the one line the caller
gets is the only one.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import logging
import math
import os
import site
import sys
import sysconfig
from collections.abc import Callable, Collection, Iterator
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
from pyomo.core.expr.numvalue import native_numeric_types

from wmr_ocp.errors import UserCodeError, WmrOcpError

MAX_MESSAGE = 300
"""Longest exception message quoted in an error line [characters]."""

# Pyomo's own explanations are paragraphs that end in advice (value()) that is wrong for a
# model being built; these say what to write instead, in one sentence.
_HINTS = (
    (
        "Implicit conversion of Pyomo numeric value",
        "the arguments are Pyomo expressions: use pyomo.environ's functions (pyo.sqrt, "
        "pyo.exp, pyo.sin, ...) on them, not math's",
    ),
    (
        "Cannot convert non-constant Pyomo expression",
        "the arguments are Pyomo expressions, whose values are not known while the model "
        "is built: write pyo.Expr_if(condition, a, b) or a smooth formula instead of an if",
    ),
)


@functools.cache
def _library_dirs() -> tuple[str, ...]:
    """The folders whose frames are not the user's: this toolkit, the installed packages
    and the standard library."""
    import wmr_ocp

    dirs = {Path(wmr_ocp.__file__).resolve().parent}
    paths = sysconfig.get_paths()
    for key in ("stdlib", "platstdlib", "purelib", "platlib"):
        if paths.get(key):
            dirs.add(Path(paths[key]).resolve())
    for p in [*site.getsitepackages(), site.getusersitepackages()]:
        dirs.add(Path(p).resolve())
    return tuple(str(d) for d in dirs)


@functools.cache
def _is_library(filename: str) -> bool:
    if filename.startswith("<"):  # frozen modules, and code made by exec (dataclasses)
        return True
    real = os.path.realpath(filename)
    return any(real == d or real.startswith(d + os.sep) for d in _library_dirs())


def user_frame(exc: BaseException) -> str | None:
    """``file:line`` of the innermost frame of ``exc``'s traceback in the user's code."""
    if isinstance(exc, SyntaxError) and exc.filename and exc.lineno:
        return f"{exc.filename}:{exc.lineno}"  # the error is in the text: no frame of it
    where, tb = None, exc.__traceback__
    while tb is not None:
        filename = tb.tb_frame.f_code.co_filename
        if not _is_library(filename):
            where = f"{filename}:{tb.tb_lineno}"
        tb = tb.tb_next
    return where


def defined_at(fn) -> str | None:
    """``file:line`` where a function is written (None for builtins and the like)."""
    while isinstance(fn, functools.partial):
        fn = fn.func
    code = getattr(inspect.unwrap(fn), "__code__", None)
    return f"{code.co_filename}:{code.co_firstlineno}" if code is not None else None


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` with every run of white space (line breaks too) made one space, and cut
    to ``limit`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."


def exception_text(exc: BaseException, hint: bool = True) -> str:
    """``Type: message`` of an exception, in one line (Pyomo's paragraphs as their first
    sentence and, with ``hint``, what to write instead)."""
    if isinstance(exc, SyntaxError) and exc.msg:
        message = exc.msg
    else:
        message = str(exc)
    for start, advice in _HINTS:
        if message.startswith(start):
            message = message.splitlines()[0].rstrip(".")
            message += f"; {advice}" if hint else ""
            break
    message = one_line(message)
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def raised(name: str, exc: BaseException, context: str = "", fn=None, key_hint: str = "") -> str:
    """The line that says the user's function ``name`` raised ``exc`` (``key_hint``: what
    to add to a KeyError, such as the keys of the dicts the function was given)."""
    head = f"{name}: {context}" if context else name
    where = user_frame(exc)
    if isinstance(exc, WmrOcpError):  # the toolkit's own check, met inside the user's code
        text = one_line(str(exc), limit=10 * MAX_MESSAGE)
        return f"{text} (at {where})" if where else text
    if isinstance(exc, SystemExit):
        what = f"called sys.exit({exc.code!r})"
    else:
        what = f"raised {exception_text(exc)}"
        if key_hint and isinstance(exc, KeyError):
            what += f" ({key_hint})"
    if where is None and fn is not None and (at := defined_at(fn)):
        where = f"{at}, where it is defined"
    return f"{head} {what}" + (f" (at {where})" if where else "")


def call(name: str, fn: Callable, *args, context: str = "", key_hint: str = ""):
    """``fn(*args)``, the user's function ``name``: what it raises (``sys.exit`` too)
    becomes a :class:`~wmr_ocp.errors.UserCodeError` in one line, with the user's
    exception as its cause. A :class:`KeyboardInterrupt` stays an interrupt.

    Parameters
    ----------
    name
        How the error names the function (``"SwitchedOCP.vector_field"``, ``"problem()"``).
    fn, args
        The call.
    context
        Where it was called (``"mode 'up' at t = 0"``).
    key_hint
        What a KeyError's line adds (the keys the function was given).
    """
    try:
        return fn(*args)
    except UserCodeError:
        raise
    except (Exception, SystemExit) as exc:
        raise UserCodeError(raised(name, exc, context, fn, key_hint)) from exc


def returned(name: str, fn, context: str, problem: str) -> UserCodeError:
    """The error for a value the user's function returned and that cannot be used."""
    head = f"{name}: {context} " if context else f"{name} "
    at = defined_at(fn)
    return UserCodeError(head + problem + (f" (defined at {at})" if at else ""))


def describe(value) -> str:
    """A value for an error line: its short repr and its type (the type alone for an
    object whose repr is only its address)."""
    text = one_line(repr(value), limit=60)
    if value is None:
        return text
    if text.startswith("<"):
        return f"a {type(value).__name__}"
    return f"{text} (a {type(value).__name__})"


def not_a_value(value) -> str | None:
    """Why ``value`` is neither a finite number nor a Pyomo numeric expression (None if
    it is one): what a vector field's entry or a cost must be."""
    if isinstance(value, bool):
        return describe(value)
    if type(value) in native_numeric_types:
        return None if math.isfinite(value) else f"{value!r}, not a finite number"
    is_numeric = getattr(value, "is_numeric_type", None)
    if callable(is_numeric) and is_numeric():
        return None
    if callable(getattr(value, "is_relational", None)) and value.is_relational():
        return f"a comparison ({one_line(str(value), 60)}), not a value"
    if callable(getattr(value, "is_indexed", None)) and value.is_indexed():
        return f"the whole indexed component {value.name}, not one of its entries"
    return describe(value)


# -- the declaration's functions, as the builder calls them ------------------------------
def time_text(t) -> str:
    """``t = 0.25`` (a time point, or the Param that stands for the time)."""
    return f"t = {t:g}" if isinstance(t, int | float) else f"t = {t}"


def vector_field_values(ocp, m, k: str, t, z: dict, u: dict, context="", regime=None) -> list:
    """The user's vector field of mode ``k`` at ``t`` (in ``regime``, for a declaration
    with regimes), checked: a list with one number or Pyomo expression per state.

    Raises
    ------
    UserCodeError
        If the field raises (naming the user's line) or returns anything else.
    """
    where = context or f"mode {k!r} at {time_text(t)}"
    name = "SwitchedOCP.vector_field"
    args = (m, k, t, z, u) if regime is None else (m, k, t, z, u, regime)
    if regime is not None:
        where = f"{where} in regime {regime!r}"
    f = call(name, ocp.vector_field, *args, context=where, key_hint=keys_hint(z, u))
    n, states = len(ocp.states), list(ocp.states)
    if isinstance(f, np.ndarray) and f.ndim == 1:
        f = f.tolist()
    if not isinstance(f, list | tuple):
        raise returned(
            name,
            ocp.vector_field,
            where,
            f"returned {describe(f)}; it must return a list of {n} entries in the order of "
            f"the states {states}",
        )
    if len(f) != n:
        raise returned(
            name, ocp.vector_field, where, f"returned {len(f)} entries for {n} states {states}"
        )
    for s, e in zip(states, f, strict=True):
        if problem := not_a_value(e):
            raise returned(
                name,
                ocp.vector_field,
                where,
                f"returned {problem} as d{s}/dt; each entry must be a number or a Pyomo expression",
            )
    return list(f)


def switching_values(reg, m, z: dict, context: str = "") -> list:
    """The switching functions of a declaration's regimes at the state ``z``, checked: a
    list with one number or Pyomo expression per name of ``reg.functions``.

    Raises
    ------
    UserCodeError
        If the function raises (naming the user's line) or returns anything else.
    """
    name = "SwitchedOCP.regimes.switching"
    c = call(name, reg.switching, m, z, context=context, key_hint=keys_hint(z))
    names = list(reg.functions)
    if isinstance(c, np.ndarray) and c.ndim == 1:
        c = c.tolist()
    if not isinstance(c, list | tuple) or len(c) != len(names):
        raise returned(
            name,
            reg.switching,
            context,
            f"returned {describe(c)}; it must return a list of {len(names)} entries, one per "
            f"switching function {names}",
        )
    for j, e in zip(names, c, strict=True):
        if problem := not_a_value(e):
            raise returned(
                name,
                reg.switching,
                context,
                f"returned {problem} as {j}; each entry must be a number or a Pyomo expression",
            )
    return list(c)


def check_finite(name: str, fn, context: str, values: dict) -> None:
    """The values of a user's function at the model's start point, each a finite number.

    The solver starts there: a division by zero or a NaN in a vector field or a cost
    would end the solve with an evaluation error far from its cause.

    Parameters
    ----------
    name, fn, context
        The function (``SwitchedOCP.vector_field``), the user's function and where it
        was called (``mode 'a' at t = 0``), for the message.
    values
        ``{what: expression}``: ``{"dv/dt": ..., ...}``.

    Raises
    ------
    UserCodeError
        For the first value that raises when evaluated, or is not finite.
    """
    for what, e in values.items():
        try:
            x = float(pyo.value(e))
        except (ArithmeticError, ValueError) as exc:
            why = f"{type(exc).__name__}: {exc}"
        else:
            if math.isfinite(x):
                continue
            why = f"it is {x}"
        raise returned(
            name,
            fn,
            context,
            f"gives {what} that is not a finite number at the start point (the initial "
            f"state, controls at 0): {why}; the solver starts there",
        )


def keys_hint(z: dict, u: dict | None = None) -> str:
    """What a KeyError in a user's function is told: the keys it was given."""
    text = f"z has the keys {', '.join(map(repr, z))}"
    if u is not None:
        text += f"; u has {', '.join(map(repr, u))}" if u else "; u is empty in this mode"
    return text


def cost_value(name: str, fn, context: str, *args, key_hint: str = ""):
    """A cost of the user's, called and checked: a number or a Pyomo expression."""
    e = call(f"SwitchedOCP.{name}", fn, *args, context=context, key_hint=key_hint)
    if problem := not_a_value(e):
        raise returned(
            f"SwitchedOCP.{name}",
            fn,
            context,
            f"returned {problem}; it must return a number or a Pyomo expression",
        )
    return e


def call_declare(fn, m, later: Collection[str]) -> None:
    """The user's ``declare(m)``: what it adds must not replace one of the builder's
    components, nor take a name the builder or the discretization gives one later
    (``later``); Pyomo would replace them with a warning of its own, and the model would
    quietly lose the user's component or the builder's."""
    before = {c.local_name: c for c in m.component_objects(descend_into=False)}
    replacing = _DropReplacing()
    logger = logging.getLogger("pyomo.core")
    logger.addFilter(replacing)
    try:
        call("SwitchedOCP.declare", fn, m)
    finally:
        logger.removeFilter(replacing)
    after = {c.local_name: c for c in m.component_objects(descend_into=False)}
    replaced = sorted(n for n, c in before.items() if after.get(n) is not c)
    taken = sorted((set(after) - set(before)) & set(later))
    if replaced:
        problem = f"replaces m.{replaced[0]}, one of the builder's components"
    elif taken:
        problem = f"adds m.{taken[0]}, a name the builder or the discretization uses later"
    else:
        return
    raise returned("SwitchedOCP.declare", fn, "", problem + "; choose another name")


class _DropReplacing(logging.Filter):
    """Drops Pyomo's warning about a component that replaces another (said as an error)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Implicitly replacing the Component")


class _DropEchoes(logging.Filter):
    """Drops the error records a logger writes while a UserCodeError is handled."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (
            record.levelno >= logging.ERROR and isinstance(sys.exc_info()[1], UserCodeError)
        )


PYOMO_LOGGERS = ("pyomo.core", "pyomo.dae")
"""The loggers on which Pyomo reports a rule that raised."""


@contextlib.contextmanager
def quiet_pyomo() -> Iterator[None]:
    """Pyomo's own report of a rule that raised a UserCodeError is dropped in this block
    (the error itself reaches the caller, who says it once)."""
    echo = _DropEchoes()
    loggers = [logging.getLogger(name) for name in PYOMO_LOGGERS]
    for logger in loggers:
        logger.addFilter(echo)
    try:
        yield
    finally:
        for logger in loggers:
            logger.removeFilter(echo)
