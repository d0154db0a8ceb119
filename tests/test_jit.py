"""The ``jit`` option of the CasADi backends: the NLP's functions compiled to C, and the
fallback to CasADi's virtual machine when no compiler is found."""

from __future__ import annotations

import shutil

import pytest

from wmr_ocp.switched.backends import casadi_plugins, solver_config
from wmr_ocp.switched.solving.continuation import solve_formulation

from .conftest import one_third


@pytest.mark.skipif(casadi_plugins.jit_options()[1] != "", reason="no C compiler here")
def test_jit_solves_the_same_nlp():
    plain, _ = solve_formulation(one_third(6), solver_config("ipopt").backend())
    jit, _ = solve_formulation(one_third(6), solver_config("ipopt", {"jit": True}).backend())
    assert plain.success and jit.success
    assert jit.iterations == plain.iterations
    assert jit.objective == pytest.approx(plain.objective, rel=1e-10)


def test_jit_without_a_compiler_falls_back_with_a_warning(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.warns(RuntimeWarning, match="jit ignored: no C compiler"):
        res, _ = solve_formulation(one_third(6), solver_config("ipopt", {"jit": True}).backend())
    assert res.success


def test_jit_is_a_checked_option():
    with pytest.raises(Exception, match=r"options\.jit"):
        solver_config("ipopt", {"jit": "yes"})
