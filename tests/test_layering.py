"""The package's imports respect one layer order, have no circles, and share no private names.

Every ``import`` statement of every module is read from its source (module level, inside
functions, under ``TYPE_CHECKING``: all of them), resolved to a module of the package,
and checked against :data:`LAYERS` (the order documented in docs/architecture.md): a
module may import from its own layer or a lower one only, and the module graph may not
have a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import lurempc

PACKAGE = Path(lurempc.__file__).parent

LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("foundation", ("errors", "_version", "_validation", "_logging", "_files", "_schema", "_solver", "_cache")),
    ("values", ("system", "constraints", "ellipsoid", "_problem", "nonlinearities")),
    ("mathematics", ("lmi", "_verify33", "certify", "sector_check", "sector_fit", "sector_margin")),
    ("certificates", ("_documents", "export_c", "lookup")),
    ("design", ("design",)),
    ("control", ("control",)),
    ("simulation", ("trajectory", "simulate", "_fastsim")),
    ("io", ("io", "examples")),
    ("campaign", ("campaign",)),
    ("presentation", ("plotting", "_report", "_reproduce_figures", "reproduce")),
    ("cli", ("cli",)),
    ("package", ("", "__main__")),
]
"""Lowest first. A name stands for the module ``lurempc.<name>`` and, for a package, all of its modules."""


def modules(root: Path, package: str) -> dict[str, Path]:
    """{dotted module name: file} for every module of the package rooted at ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join([package, *parts])] = path
    return out


def imports(name: str, path: Path, known: set[str]) -> list[tuple[str, list[str], int]]:
    """(imported module, names imported from it, line) for every import of a package module."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(a.name, [], node.lineno) for a in node.names if a.name.split(".")[0] == base[0]]
        elif isinstance(node, ast.ImportFrom):
            mod = (
                ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
                if node.level
                else (node.module or "")
            )
            if mod.split(".")[0] != base[0]:
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                found.append((sub, [], node.lineno) if sub in known else (mod, [a.name], node.lineno))
    return found


def layer_of(module: str, package: str) -> int:
    rel = module[len(package) + 1 :] if module != package else ""
    for k, (_, names) in enumerate(LAYERS):
        for n in names:
            if rel == n or (n and rel.startswith(n + ".")):
                return k
    raise AssertionError(f"{module} is in no layer: add it to LAYERS (and to docs/architecture.md)")


def problems(root: Path, package: str) -> list[str]:
    """Every upward import, private name imported across modules, and import cycle."""
    mods = modules(root, package)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    found = []
    for name, path in mods.items():
        for target, names, line in imports(name, path, set(mods)):
            if target == name:
                continue
            graph[name].add(target)
            if layer_of(target, package) > layer_of(name, package):
                found.append(f"{name}:{line} imports {target}, a higher layer")
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private:
                found.append(f"{name}:{line} imports the private name(s) {private} from {target}")
    found += [f"import cycle: {' -> '.join(c)}" for c in cycles(graph)]
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp) + [sorted(comp)[0]])

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_package_is_layered_without_cycles():
    assert problems(PACKAGE, "lurempc") == []


def test_every_module_has_a_layer():
    for module in modules(PACKAGE, "lurempc"):
        layer_of(module, "lurempc")


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


def test_the_checker_finds_the_old_circles(tmp_path):
    """The layout before the layering: the table/controller circle and nonlinearities <-> sector_check."""
    pkg = tmp_path / "lurempc"
    _write(
        pkg,
        {
            "__init__.py": "from . import nonlinearities\n",
            "nonlinearities.py": "def f():\n    pass\nfrom .sector_check import check_sector\n",
            "sector_check.py": "from .nonlinearities import f\n",
            "design/__init__.py": "",
            "design/table.py": "def c():\n    from ..control.offline_mpc import OfflineMPC\n",
            "design/offline.py": "from .table import LookupTable, _alpha_shape\n",
            "control/__init__.py": "",
            "control/offline_mpc.py": "from ..design.offline import LookupTable\n",
        },
    )
    found = problems(pkg, "lurempc")
    assert any("lurempc.design.table" in p and "a higher layer" in p for p in found)
    assert any(p.startswith("import cycle") and "lurempc.control.offline_mpc" in p for p in found)
    assert any(p.startswith("import cycle") and "lurempc.sector_check" in p for p in found)
    assert any("_alpha_shape" in p for p in found)


@pytest.mark.parametrize("text", ["import lurempc\n", "from lurempc import LureSystem\n", "from .. import errors\n"])
def test_importing_the_package_root_from_below_is_upward(tmp_path, text):
    pkg = tmp_path / "lurempc"
    _write(pkg, {"__init__.py": "", "design/__init__.py": "", "design/a.py": text, "errors.py": ""})
    found = problems(pkg, "lurempc")
    assert (text == "from .. import errors\n") == (found == [])
