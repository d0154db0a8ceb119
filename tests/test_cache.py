"""The disk cache of translations: the same model is read back, anything else is not."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest

from wmr_ocp.hilare.controller import build_wmr_model
from wmr_ocp.switched.backends import solver_config, translate
from wmr_ocp.switched.backends.cache import cache_key, load

from .conftest import ROOT


def _same(a, b) -> bool:
    """Two translations give the same f and g at a random point."""
    import casadi as ca

    F = ca.Function("a", [a.x, a.p], [a.f, a.g])
    G = ca.Function("b", [b.x, b.p], [b.f, b.g])
    rng = np.random.default_rng(0)
    x, p = rng.normal(size=a.x.numel()), rng.normal(size=a.p.numel())
    return all(np.allclose(np.array(u), np.array(v)) for u, v in zip(F(x, p), G(x, p), strict=True))


def test_a_solve_writes_the_cache_and_another_process_reads_it(case1, tmp_path, monkeypatch):
    monkeypatch.setenv("WMR_OCP_CACHE", str(tmp_path))
    m = build_wmr_model(case1, N=6)
    key = cache_key(m)
    assert key is not None
    res = solver_config("ipopt").backend().solve(m)
    assert res.success and (tmp_path / f"{key}.translation").is_file()
    again = build_wmr_model(case1, N=6)
    tr = load(cache_key(again), again, ())
    assert tr is not None and _same(tr, translate(again))
    assert [v.name for v in tr.variables] == [v.name for v in translate(again).variables]
    # Another process: the translation time falls to a read.
    code = (
        "from wmr_ocp import load_scenario\n"
        "from wmr_ocp.hilare.controller import build_wmr_model\n"
        "from wmr_ocp.switched.backends import solver_config\n"
        f"m = build_wmr_model(load_scenario({str(ROOT / 'models' / 'case1.toml')!r}), N=6)\n"
        "r = solver_config('ipopt').backend().solve(m)\n"
        "print(r.objective, r.translate_s)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, check=True
    )
    J, seconds = map(float, out.stdout.split())
    assert J == pytest.approx(res.objective, rel=1e-9) and seconds < 0.2


def test_the_key_follows_the_content(case1, monkeypatch, tmp_path):
    monkeypatch.setenv("WMR_OCP_CACHE", str(tmp_path))
    a, b = build_wmr_model(case1, N=6), build_wmr_model(case1, N=6)
    assert cache_key(a) == cache_key(b)
    assert cache_key(build_wmr_model(case1, N=7)) != cache_key(a)
    assert cache_key(build_wmr_model(case1.with_(T=7.0), N=6)) != cache_key(a)
    # A constraint the user adds is in the key with its numbers.
    b.extra = pyo.Constraint(expr=b.z["x", b.t.last()] >= 0.5)
    c = build_wmr_model(case1, N=6)
    c.extra = pyo.Constraint(expr=c.z["x", c.t.last()] >= 0.6)
    assert len({cache_key(a), cache_key(b), cache_key(c)}) == 3
    # The structure: a fixed variable, another objective.
    d = build_wmr_model(case1, N=6)
    d.alpha["pp", d.t.last()].fix(1.0)
    assert cache_key(d) != cache_key(a)
    monkeypatch.setenv("WMR_OCP_CACHE", "off")
    solver_config("ipopt").backend().solve(a)
    assert not list(tmp_path.glob("*.translation"))


def _nlp_numbers(tr, points: int = 3) -> list[np.ndarray]:
    """Everything IPOPT is given: the start, the bounds, the parameters, and f, g, the
    gradient of f and the Jacobian of g at the start and at random points."""
    import casadi as ca

    F = ca.Function(
        "nlp",
        [tr.x, tr.p],
        [tr.f, tr.g, tr.g_fixed, ca.gradient(tr.f, tr.x), ca.jacobian(tr.g, tr.x)],
    )
    x0, p0 = tr.variable_values(), tr.parameter_values()
    out = [x0, p0, *tr.variable_bounds(), *tr.constraint_bounds()]
    rng = np.random.default_rng(1)
    for x in [x0, *(x0 + rng.normal(size=x0.size) for _ in range(points - 1))]:
        out.extend(np.array(ca.DM(v).full()) for v in F(x, p0))
    return out


def test_a_cache_read_is_the_fresh_nlp_bit_for_bit(case1, tmp_path, monkeypatch):
    """A translation read from the cache is the fresh one to the last bit, in this
    process and in another: the same NLP numbers, IPOPT iterations and objective."""
    from wmr_ocp.switched.backends.cache import save

    monkeypatch.setenv("WMR_OCP_CACHE", str(tmp_path))
    first = build_wmr_model(case1, N=6)  # kept: the translation refers to its components
    fresh = translate(first)
    m = build_wmr_model(case1, N=6)
    save(cache_key(m), fresh)
    read = load(cache_key(m), m, ())
    assert read is not None
    for a, b in zip(_nlp_numbers(fresh), _nlp_numbers(read), strict=True):
        assert np.array_equal(a, b)  # not allclose: rounding alone moved IPOPT elsewhere
    # Fresh (and written) here, read in another process: the same iterations and J.
    for f in tmp_path.glob("*.translation"):
        f.unlink()
    res = solver_config("ipopt").backend().solve(build_wmr_model(case1, N=6))
    assert res.success and res.iterations and list(tmp_path.glob("*.translation"))
    code = (
        "from wmr_ocp import load_scenario\n"
        "from wmr_ocp.hilare.controller import build_wmr_model\n"
        "from wmr_ocp.switched.backends import casadi_backend, solver_config\n"
        "def no_translation(m):\n"
        "    raise AssertionError('translated: the cache was not read')\n"
        "casadi_backend.translate = no_translation\n"
        f"m = build_wmr_model(load_scenario({str(ROOT / 'models' / 'case1.toml')!r}), N=6)\n"
        "r = solver_config('ipopt').backend().solve(m)\n"
        "print(repr(r.objective), r.iterations)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, check=True
    )
    J, iterations = out.stdout.split()
    assert int(iterations) == res.iterations
    assert abs(float(J) - res.objective) <= 1e-10 * max(1.0, abs(res.objective))


def test_the_key_follows_the_code(case1, tmp_path, monkeypatch):
    """A translation stored by other code is never read: the package's source is in the
    key (the exact time grid once changed the NLP and kept every name and the version)."""
    import shutil

    import wmr_ocp
    from wmr_ocp.switched.backends import cache

    package = Path(wmr_ocp.__file__).resolve().parent
    copy = tmp_path / "wmr_ocp"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert cache.code_fingerprint(copy) == cache.code_fingerprint()
    edited = copy / "switched" / "model" / "discretize.py"
    edited.write_text(edited.read_text() + "\n# another line\n")
    assert cache.code_fingerprint(copy) != cache.code_fingerprint()
    # Stored by this code, looked up by other code: another key, so translated anew.
    monkeypatch.setenv("WMR_OCP_CACHE", str(tmp_path / "cache"))
    m = build_wmr_model(case1, N=6)
    cache.save(cache_key(m), translate(m))
    monkeypatch.setattr(cache, "code_fingerprint", lambda root=None: "other code")
    assert load(cache_key(m), m, ()) is None
    # Without its source the code cannot be told apart: nothing is cached.
    monkeypatch.setattr(cache, "code_fingerprint", lambda root=None: None)
    assert cache_key(m) is None
    assert cache.code_fingerprint(tmp_path / "empty") is None
