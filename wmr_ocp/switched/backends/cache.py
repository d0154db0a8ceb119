"""A disk cache of translations, so that another process skips translating the same model.

Translating a Pyomo model into CasADi walks every expression in Python; reading the result
back is faster (benchmarks/README.md). The result, the CasADi function
``(x, p) -> (f, g, g_fixed)`` and the names of the variables, parameters and constraints
in their order, is written to ``$WMR_OCP_CACHE`` (``~/.cache/wmr_ocp`` by default;
``WMR_OCP_CACHE=off`` turns the cache off). Every file is safe to delete.

The key is the model's content, as far as it can be read without translating:

* the declaration's own ``key`` (:class:`~wmr_ocp.switched.SwitchedOCP`; a declaration
  without one is never cached), which stands for everything the declaration puts into the
  builder's expressions (numbers, friction laws, ...);
* the grid and the scheme; the CasADi, Pyomo, NumPy and Python versions;
* the package's code (:func:`code_fingerprint`, a hash of every ``.py`` file of
  ``wmr_ocp``): the builder, the discretization and the translation decide which
  expressions a declaration becomes, and a change of them keeps every name and the
  version number (the exact time grid changed the NLP's step lengths in the last bits;
  a translation stored before it was read after it and led IPOPT to another optimum).
  A change anywhere in the package makes the stored translations unreachable, which
  costs one translation each (and their files are safe to delete);
* the names of the active constraints and objective, of the fixed and of the discrete
  variables (the structure);
* the full text of every active constraint or objective that the builder did not make
  (a constraint the user added, before or after discretizing).

So what a user adds or changes is always in the key; what the builder made is taken to be
what its declaration says (a builder component rewritten by hand, with ``set_value``, is
not seen: turn the cache off for such models).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import platform
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pyomo
import pyomo.environ as pyo

from wmr_ocp import interrupts

BUILDER_NAMES = "switched_builder_names"
"""Key of the time set's discretization info that lists the builder's components."""


def cache_dir() -> Path | None:
    """The cache folder, or None when the cache is off."""
    env = os.environ.get("WMR_OCP_CACHE", "")
    if env.lower() in ("off", "0", "no", "false"):
        return None
    return Path(env) if env else Path.home() / ".cache" / "wmr_ocp"


def code_fingerprint(root: Path | None = None) -> str | None:
    """A hash of the source of every ``.py`` file under ``root`` (the ``wmr_ocp``
    package by default), by relative path and content.

    Parameters
    ----------
    root
        The folder to hash; None for the installed ``wmr_ocp`` package (hashed once per
        process: under 10 ms for its hundred files).

    Returns
    -------
    str or None
        The hex digest, or None when no source can be read (a package without its
        ``.py`` files): then nothing is cached, since a stale translation could not be
        told from a current one.

    Notes
    -----
    The content, not the modification times: a checkout or a copy keeps the key, an
    edit changes it. The package version is no substitute, it stays the same between
    releases while the code that builds the expressions changes.
    """
    if root is None:
        return _package_fingerprint()
    return _fingerprint(root)


@functools.cache
def _package_fingerprint() -> str | None:
    import wmr_ocp

    return _fingerprint(Path(wmr_ocp.__file__).resolve().parent)


def _fingerprint(root: Path) -> str | None:
    h = hashlib.sha256()
    n = 0
    try:
        for path in sorted(root.rglob("*.py")):
            h.update(f"{path.relative_to(root).as_posix()}\x00".encode())
            h.update(path.read_bytes())
            h.update(b"\x00")
            n += 1
    except OSError:
        return None
    return h.hexdigest() if n else None


def cache_key(model: pyo.Block) -> str | None:
    """The content key of a model's translation (None: the model is not cacheable)."""
    from wmr_ocp import __version__

    ocp = getattr(model, "ocp", None)
    key = getattr(ocp, "key", None)
    t = getattr(model, "t", None)
    info = t.get_discretization_info() if t is not None else {}
    disc = info.get("switched")
    code = code_fingerprint()
    if key is None or disc is None or code is None:
        return None
    builder = info.get(BUILDER_NAMES, frozenset())
    h = hashlib.sha256()
    versions = (__version__, ca.__version__, pyomo.__version__, np.__version__)
    for part in (*versions, platform.python_version(), code, key, disc.N, disc.scheme):
        h.update(f"{part}\x00".encode())
    for kind in (pyo.Objective, pyo.Constraint):
        for c in model.component_data_objects(kind, active=True):
            h.update(f"{c.name}\x00".encode())
            if c.parent_component().local_name not in builder:
                h.update(f"{c.expr}\x00".encode())
    # Numbers of the user's own immutable Params (their names alone are in the text).
    for q in model.component_objects(pyo.Param):
        if q.local_name not in builder and not q.mutable:
            for d in q.values():
                h.update(f"param {d.name}={pyo.value(d)!r}\x00".encode())
    for v in model.component_data_objects(pyo.Var):
        if v.fixed:
            h.update(f"fixed {v.name}\x00".encode())
        elif not v.is_continuous():
            h.update(f"discrete {v.name}\x00".encode())
    return h.hexdigest()[:32]


def save(key: str, tr) -> None:
    """Write a translation under ``key`` (quietly skipped when the folder is not
    writable: the cache only ever saves time)."""
    folder = cache_dir()
    if folder is None:
        return
    F = ca.Function("nlp", [tr.x, tr.p], [tr.f, tr.g, tr.g_fixed])
    data = {
        "function": F.serialize(),
        "variables": [v.name for v in tr.variables],
        "parameters": [(q.parent_component().ctype is pyo.Var, q.name) for q in tr.parameters],
        "constraints": [c.name for c in tr.constraints],
        "fixed_constraints": [c.name for c in tr.fixed_constraints],
        "discrete": list(tr.discrete),
        "sense": tr.sense,
    }
    store_quietly(folder / f"{key}.translation", data)


def store_quietly(path: Path, data) -> None:
    """Pickle ``data`` to ``path`` atomically (a temporary name per process, then a
    rename: a reader in another process sees the whole entry or none), and quietly
    nothing when the folder is not writable: a cache only ever saves time."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(data))
        os.replace(tmp, path)
    except OSError:
        return


def load(key: str, model: pyo.Block, signature: tuple):
    """The translation stored under ``key``, with its names found in ``model``; None if
    there is none or it does not fit the model (then it is translated anew)."""
    from wmr_ocp.switched.backends.translate import Translation

    folder = cache_dir()
    path = None if folder is None else folder / f"{key}.translation"
    if path is None or not path.is_file():
        return None
    t0 = time.perf_counter()
    try:
        data = pickle.loads(path.read_bytes())
        F = ca.Function.deserialize(data["function"])
    except Exception:  # a damaged or foreign file: translate again (and overwrite it)
        interrupts.check()  # (a Ctrl-C inside CasADi's call comes out as a SystemError)
        return None
    variables = {v.name: v for v in model.component_data_objects(pyo.Var)}
    params = {q.name: q for q in model.component_data_objects(pyo.Param)}
    cons = {c.name: c for c in model.component_data_objects(pyo.Constraint, active=True)}
    try:
        xs = [variables[n] for n in data["variables"]]
        ps = [variables[n] if is_var else params[n] for is_var, n in data["parameters"]]
        gs = [cons[n] for n in data["constraints"]]
        gfs = [cons[n] for n in data["fixed_constraints"]]
    except KeyError:
        return None
    x = ca.SX.sym("x", len(xs))
    p = ca.SX.sym("p", len(ps))
    f, g, g_fixed = F(x, p)
    return Translation(
        x=x,
        p=p,
        f=f,
        g=g,
        variables=xs,
        parameters=ps,
        constraints=gs,
        discrete=list(data["discrete"]),
        sense=int(data["sense"]),
        signature=signature,
        seconds=time.perf_counter() - t0,
        g_fixed=g_fixed,
        fixed_constraints=gfs,
    )
