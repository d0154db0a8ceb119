"""The layers of the package, checked on its import graph and in a fresh interpreter.

* the generic layer (``wmr_ocp.switched``) imports nothing of the robot, neither in its
  files nor at run time;
* inside it, the role folders import one way (:data:`LAYERS`): a module may import its own
  folder and the folders before it, never those after it;
* no module imports itself through others (no import cycle in ``wmr_ocp``).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "wmr_ocp"

LAYERS = ("model", "results", "backends", "solving", "loop", "study", "files")
"""The role folders of ``wmr_ocp.switched``, in the direction of their imports."""

SHARED = ("errors", "tomlreader", "interrupts", "pool", "jsonout", "limits", "outdir")
"""The tiny shared modules of ``wmr_ocp``: they import neither layer."""


def _module(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    """Module names a file imports (relative imports resolved); with ``top_level_only``
    the imports that run when the module is imported (not inside functions, and not
    those under ``if TYPE_CHECKING``)."""
    tree = ast.parse(path.read_text())
    here = _module(path).split(".")
    if path.name != "__init__.py":
        here = here[:-1]
    nodes = ast.walk(tree) if not top_level_only else _top_level(tree.body)
    out = set()
    for node in nodes:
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


def _top_level(body):
    for node in body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If | ast.Try | ast.With):
            yield from _top_level(
                [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]
            )


def _graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports at import time."""
    files = {_module(f): f for f in PACKAGE.rglob("*.py")}
    graph = {}
    for name, f in files.items():
        graph[name] = {m for m in _imports(f, top_level_only=True) if m in files and m != name}
    return graph


def test_switched_imports_nothing_from_hilare():
    offenders = {}
    for f in sorted((PACKAGE / "switched").rglob("*.py")):
        bad = sorted(
            m for m in _imports(f) if m == "wmr_ocp.hilare" or m.startswith("wmr_ocp.hilare.")
        )
        if bad:
            offenders[str(f.relative_to(PACKAGE))] = bad
    assert offenders == {}


def test_importing_the_generic_layer_loads_no_robot_module():
    """In a fresh interpreter: ``import wmr_ocp`` and ``import wmr_ocp.switched`` load no
    module of ``wmr_ocp.hilare`` (the package's own ``__init__`` once imported the robot's
    config, which no file-by-file check saw)."""
    code = (
        "import sys, wmr_ocp, wmr_ocp.switched; "
        "bad = [m for m in sys.modules if m.startswith('wmr_ocp.hilare')]; "
        "assert not bad, bad"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_role_folders_import_one_way():
    offenders = {}
    order = {name: i for i, name in enumerate(LAYERS)}
    for f in sorted((PACKAGE / "switched").rglob("*.py")):
        parts = f.relative_to(PACKAGE / "switched").parts
        if len(parts) < 2:
            continue  # the front door, switched/__init__.py, may import every folder
        mine = order[parts[0]]
        for m in _imports(f):
            p = m.split(".")
            if p[:2] == ["wmr_ocp", "switched"] and len(p) > 2 and p[2] in order:
                if order[p[2]] > mine:
                    offenders.setdefault(str(f.relative_to(PACKAGE)), []).append(m)
    assert offenders == {}


def test_role_folders_are_the_only_code_of_the_generic_layer():
    loose = sorted(p.name for p in (PACKAGE / "switched").glob("*.py") if p.name != "__init__.py")
    assert loose == []
    assert sorted(p.name for p in (PACKAGE / "switched").iterdir() if p.is_dir() and
                  not p.name.startswith("__")) == sorted(LAYERS)  # fmt: skip


def test_shared_modules_import_neither_layer():
    for name in SHARED:
        mods = _imports(PACKAGE / f"{name}.py")
        assert not any(m.startswith(("wmr_ocp.hilare", "wmr_ocp.switched")) for m in mods), name


def test_no_import_cycle():
    """Depth-first search of the import-time graph: no module reaches itself."""
    graph = _graph()
    state: dict[str, int] = {}  # 1: on the path, 2: done
    cycles = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*path[path.index(nxt) :], nxt] if nxt in path else [node, nxt])
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == []
