"""The tutorial runs as written: every ``python`` block of ``docs/tutorial.md``, in order,
in one namespace (a block may use what an earlier one defined). The README stays short
and its links lead somewhere, and its own example runs."""

from __future__ import annotations

import os
import re

import pytest

from .conftest import ROOT

README_MAX_LINES = 150


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def _tutorial_blocks() -> list[str]:
    return _python_blocks((ROOT / "docs" / "tutorial.md").read_text())


def test_the_tutorial_has_its_parts():
    assert len(_tutorial_blocks()) == 7


def test_the_tutorial_imports_only_the_front_doors():
    """The tutorial (and the gallery's script) import the toolkit from ``wmr_ocp.switched``
    and, for the robot, ``wmr_ocp.hilare``: what a user reads is what the package exports."""
    texts = [*_tutorial_blocks(), (ROOT / "examples" / "gallery.py").read_text()]
    texts += _python_blocks((ROOT / "README.md").read_text())
    texts += [p.read_text() for p in (ROOT / "examples").glob("*.py")]
    found = set()
    for text in texts:
        found |= set(re.findall(r"^\s*(?:from|import) (wmr_ocp[\w.]*)", text, flags=re.M))
    assert found <= {"wmr_ocp.switched", "wmr_ocp.hilare"}, found


def test_the_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_the_readme_links_lead_to_files():
    """Every relative link of the README (``[text](path)``, an anchor after ``#`` aside)
    names a file or folder of the repository."""
    text = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    relative = [t for t in targets if not re.match(r"[a-z][a-z0-9+.-]*:", t) and t[0] != "#"]
    assert relative, "the README links to the docs"
    missing = [t for t in relative if not (ROOT / t.split("#", 1)[0]).exists()]
    assert not missing, missing


@pytest.mark.slow
def test_the_readme_example_runs(tmp_path, capsys):
    (block,) = _python_blocks((ROOT / "README.md").read_text())
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(block, "README example", "exec"), {})
    finally:
        os.chdir(cwd)
    said = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert said[-1].startswith("Solve_Succeeded"), said


@pytest.mark.slow
def test_tutorial_blocks_run(tmp_path, capsys):
    blocks = _tutorial_blocks()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    (tmp_path / "models").symlink_to(ROOT / "models")
    namespace: dict = {}
    try:
        for i, code in enumerate(blocks, start=1):
            exec(compile(code, f"docs/tutorial.md block {i}", "exec"), namespace)
    finally:
        os.chdir(cwd)
    said = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert said[0].startswith("Solve_Succeeded")  # 1. the new problem
    assert said[1].startswith("Solve_Succeeded")  # 2. the robot around an obstacle
    assert float(said[1].split()[-1]) >= 0.6 - 1e-6  # the path keeps out of the disc
    assert said[2].startswith("SUCCESS") and said[2].endswith("1.0")  # 3. MINLP: bang-bang
    assert said[3].startswith("15 steps") and said[3].endswith("budget")  # 4. closed loop
    assert said[4].startswith("converged real_time")  # 5. one step at a time, one QP each
    # 6. regimes: the sliding optimum, and the exact plant's one event onto the surface
    assert said[5].startswith("Solve_Succeeded 0.2955 slide ")
    assert abs(float(said[5].split()[3]) - 0.8814) < 2 * 2.0 / 50  # asinh(1), two intervals
    assert said[5].endswith("]") and "[('slide', 'left|right', 0.69" in said[5]
    # 7. exact switches under a free final time: Fermat's refraction
    assert said[6] == "Solve_Succeeded 4.037643 1.834736"
    for png in ("cart.png", "obstacle.png"):
        assert (tmp_path / png).stat().st_size > 0
