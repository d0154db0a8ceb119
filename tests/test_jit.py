"""The ``jit`` option of the CasADi backends: the NLP's functions compiled to C, and the
fallback to CasADi's virtual machine when no compiler is found."""

from __future__ import annotations

import shutil

import pytest

from wmr_ocp.switched import Mode, SwitchedOCP, build_model, discretize, initialize_linear
from wmr_ocp.switched.solve import solve_esocp
from wmr_ocp.switched.solvers import casadi_plugins, solver_config


def _model(N: int = 6):
    ocp = SwitchedOCP(
        states=("z",),
        modes=(Mode("a", {"u": (-1.0, 1.0)}), Mode("b")),
        vector_field=lambda m, k, t, z, u: [u["u"]] if k == "a" else [-z["z"]],
        running_cost=lambda m, k, t, z, u: 0.0,
        path_cost=lambda m, t, z: z["z"] ** 2,
        z0=(1.0,),
        T=1.0,
        target=(None,),
    )
    m = build_model(ocp)
    discretize(m, N)
    initialize_linear(m, z_end={"z": 1.0})
    return m


@pytest.mark.skipif(casadi_plugins.jit_options()[1] != "", reason="no C compiler here")
def test_jit_solves_the_same_nlp():
    plain, _ = solve_esocp(_model(), solver_config("ipopt").backend())
    jit, _ = solve_esocp(_model(), solver_config("ipopt", {"jit": True}).backend())
    assert plain.success and jit.success
    assert jit.iterations == plain.iterations
    assert jit.objective == pytest.approx(plain.objective, rel=1e-10)


def test_jit_without_a_compiler_falls_back_with_a_warning(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.warns(RuntimeWarning, match="jit ignored: no C compiler"):
        res, _ = solve_esocp(_model(), solver_config("ipopt", {"jit": True}).backend())
    assert res.success


def test_jit_is_a_checked_option():
    with pytest.raises(Exception, match=r"options\.jit"):
        solver_config("ipopt", {"jit": "yes"})
