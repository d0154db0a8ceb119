"""The disk cache of translations: the same model is read back, anything else is not."""

from __future__ import annotations

import os
import subprocess
import sys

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
