"""The layout's rules (DESIGN.md): no import cycle between sncosim's packages and top-level modules,
and libsumo / sumolib imported only inside sncosim/sumo/."""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "sncosim"


def _unit(module: str) -> str:
    """'sncosim.fallback.decide' -> 'fallback'; 'sncosim.geometry' -> 'geometry'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[str]:
    """Every module imported anywhere in the file (lazy imports inside functions included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = _module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" else _module_name(path)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                out.append(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                out.append(node.module)
    return out


def _files() -> list[Path]:
    return sorted(PKG.rglob("*.py"))


def import_graph() -> dict[str, set[str]]:
    """unit -> the units it imports (sub-packages and top-level modules), lazy imports included."""
    g: dict[str, set[str]] = {}
    for f in _files():
        src = _unit(_module_name(f))
        deps = g.setdefault(src, set())
        for mod in _imports(f):
            if mod.startswith("sncosim.") and _unit(mod) != src:
                deps.add(_unit(mod))
    return g


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import cycle as a list of units, or [] when the graph is acyclic."""
    try:
        TopologicalSorter(graph).prepare()
    except CycleError as e:
        return list(e.args[1])
    return []


def test_no_import_cycle_between_packages():
    cycle = find_cycle(import_graph())
    assert not cycle, f"import cycle between sncosim packages: {' -> '.join(cycle)}"


def test_only_sumo_package_imports_libsumo_or_sumolib():
    offenders = []
    for f in _files():
        if "sumo" in f.relative_to(PKG).parts[:1]:
            continue
        for mod in _imports(f):
            if mod.split(".")[0] in ("libsumo", "sumolib", "traci"):
                offenders.append(f"{f.relative_to(PKG.parent)} imports {mod}")
    assert not offenders, offenders


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}})
    assert not find_cycle({"a": {"b"}, "b": {"c"}, "c": set()})
