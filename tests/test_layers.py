"""The generic layer imports nothing from the robot (checked on the import graph)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "wmr_ocp"


def _imports(path: Path) -> set[str]:
    """Absolute module names a file imports (relative imports resolved)."""
    tree = ast.parse(path.read_text())
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    here = list(rel.parts[:-1])
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
    return out


def test_switched_imports_nothing_from_hilare():
    offenders = {}
    for f in sorted((PACKAGE / "switched").rglob("*.py")):
        bad = sorted(
            m for m in _imports(f) if m == "wmr_ocp.hilare" or m.startswith("wmr_ocp.hilare.")
        )
        if bad:
            offenders[str(f.relative_to(PACKAGE))] = bad
    assert offenders == {}


def test_shared_modules_import_neither_layer():
    """errors, tomlreader, interrupts, pool, jsonout, limits, outdir: tiny and shared."""
    for name in ("errors", "tomlreader", "interrupts", "pool", "jsonout", "limits", "outdir"):
        mods = _imports(PACKAGE / f"{name}.py")
        assert not any(m.startswith(("wmr_ocp.hilare", "wmr_ocp.switched")) for m in mods), name


def test_no_module_is_a_god_module():
    long = {
        str(f.relative_to(PACKAGE)): n
        for f in PACKAGE.rglob("*.py")
        if (n := len(f.read_text().splitlines())) > 420
    }
    assert long == {}
