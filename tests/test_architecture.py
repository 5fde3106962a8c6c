"""The house plan (docs/architecture.md) as tests: imports run one way, no cycles, no private names
crossing a module boundary, every dataset found as package data."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import pfdea

PACKAGE = Path(pfdea.__file__).parent
REPO = PACKAGE.parent
#: Families below the flat toolkit; everything else directly in pfdea/ is the toolkit.
FAMILIES = ("aims", "synth", "viz", "bench")
#: Entry points that may use every layer.
ENTRY_POINTS = ("cli", "__main__", "batch")
#: layer -> layers it must never import.
FORBIDDEN = {
    "toolkit": {"aims", "synth", "viz", "bench", "entry"},
    "aims": {"synth", "bench", "entry"},
    "synth": {"aims", "viz", "bench", "entry"},
    "viz": {"aims", "synth", "bench", "entry"},
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "toolkit"          # pfdea/__init__.py
    if parts[1] in FAMILIES:
        return parts[1]
    if parts[1] in ENTRY_POINTS:
        return "entry"
    return "toolkit"


def _imports(path: Path) -> list[tuple[str, int]]:
    """pfdea modules imported anywhere in the file (module level or inside functions)."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "pfdea"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "pfdea":
                continue
            out.append((target, node.lineno))
            for alias in node.names:        # `from pfdea import contact` imports pfdea.contact
                candidate = f"{target}.{alias.name}"
                if (PACKAGE.parent / (candidate.replace(".", "/") + ".py")).exists() or \
                        (PACKAGE.parent / candidate.replace(".", "/") / "__init__.py").exists():
                    out.append((candidate, node.lineno))
    return out


MODULES = sorted(PACKAGE.rglob("*.py"))


def test_layers_import_one_way():
    bad = []
    for path in MODULES:
        src = _module_name(path)
        if src == "pfdea":
            continue                # the lazy attribute loader names every submodule
        for target, line in _imports(path):
            if _layer(target) in FORBIDDEN.get(_layer(src), set()) and target != "pfdea":
                bad.append(f"{path.relative_to(REPO)}:{line} ({_layer(src)}) imports {target} ({_layer(target)})")
    assert not bad, "imports against the house plan:\n" + "\n".join(bad)


def test_no_import_cycles():
    graph = {}
    for path in MODULES:
        src = _module_name(path)
        if src == "pfdea":
            continue
        graph[src] = {t for t, _ in _imports(path) if t != src and t != "pfdea" and not src.startswith(t + ".")}
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt] if nxt in stack else [node, nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


_PRIVATE_FROM = re.compile(r"^\s*from\s+(pfdea[\w.]*)\s+import\s+\(?([^)#\n]*)", re.M)
_PRIVATE_ATTR = re.compile(r"\b(?!self\b|cls\b)([a-z][\w]*)\.(_[a-z]\w*)\b")


def _python_files():
    return MODULES + sorted((REPO / "tests").glob("*.py"))


def test_no_private_name_crosses_a_module_boundary():
    """``from pfdea.x import _y`` is refused everywhere (pfdea._checks is the one private module
    meant to be shared); so is ``<pfdea module>._name`` and trimesh's private ``_cache``."""
    bad = []
    for path in _python_files():
        text = path.read_text()
        pfdea_aliases = set()
        for m in _PRIVATE_FROM.finditer(text):
            names = [n.strip().split(" as ") for n in m.group(2).split(",") if n.strip()]
            for parts in names:
                name = parts[0].strip()
                if name.startswith("_") and name != "_checks" and not name.startswith("__"):
                    bad.append(f"{path.relative_to(REPO)}: from {m.group(1)} import {name}")
                pfdea_aliases.add(parts[-1].strip())
        for m in re.finditer(r"^\s*import\s+(pfdea[\w.]*)(?:\s+as\s+(\w+))?", text, re.M):
            pfdea_aliases.add(m.group(2) or m.group(1).split(".")[0])
        for m in _PRIVATE_ATTR.finditer(text):
            owner, name = m.groups()
            if owner in pfdea_aliases and name != "_checks" and not name.startswith("__"):
                bad.append(f"{path.relative_to(REPO)}: {owner}.{name}")
        if re.search(r"\.\s*_cache\b", text):
            bad.append(f"{path.relative_to(REPO)}: uses trimesh's private _cache")
    assert not bad, "private names used across modules:\n" + "\n".join(sorted(set(bad)))


def test_docstrings_cite_the_projects_own_architecture_note():
    note = REPO / "docs" / "architecture.md"
    assert note.is_file()
    stale = [str(p.relative_to(REPO)) for p in MODULES if "DESIGN.md" in p.read_text()]
    assert not stale, f"docstrings cite a DESIGN.md outside the repository: {stale}"


def test_reports_folder_exists_in_a_checkout():
    assert (REPO / "reports").is_dir()


@pytest.mark.parametrize("table", ["3.1", "4.1", "4.2", "5.4", "D.1", "C", "reported"])
def test_dissertation_tables_are_package_data(table):
    from importlib import resources

    from pfdea.datasets import TABLE_FILES, dissertation_table

    assert resources.files("pfdea").joinpath("data", "dissertation", TABLE_FILES[table]).is_file()
    assert len(dissertation_table(table)) > 0
