"""The package layout stays as built: every import points down the layers, and no module imports itself
back through another (docs/architecture.md).

The layers, bottom to top: errors and parallel (used everywhere) → model → site → io → coverage →
candidates → formulations → solvers → placement → localization → reports → cli. The package's
``__init__`` is the façade over all of them and nothing inside the package imports it.

The imports are read with ``ast`` — every ``import`` and ``from … import`` anywhere in a module, inside
functions and ``if TYPE_CHECKING:`` blocks too — so a lazy import cannot hide a cycle.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "markeropt"

#: Layer of each top-level part of the package, bottom (0) to top.
LAYERS = {
    "errors": 0, "parallel": 0,
    "model": 1,
    "site": 2,
    "io": 3,
    "coverage": 4,
    "candidates": 5,
    "formulations": 6,
    "solvers": 7,
    "placement": 8,
    "localization": 9,
    "reports": 10,
    "cli": 11,
}
FACADE = {"markeropt", "markeropt.__main__"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that module ``name`` imports (a ``from pkg import sub`` counts ``pkg.sub``).

    The parent packages Python initialises on the way to a submodule are not counted: every submodule
    import implies them, and a package's ``__init__`` re-exports its own modules.
    """
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from pkg import sub`` imports the module pkg.sub; ``from mod import name`` the module mod
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules]
            targets = subs + ([mod] if len(subs) < len(node.names) else [])
        else:
            continue
        for t in targets:
            # the longest prefix that is a module of the package
            parts = t.split(".")
            while parts and ".".join(parts) not in modules:
                parts.pop()
            if parts and ".".join(parts) != name:
                out.add(".".join(parts))
    return out


def _layer(name: str) -> int | None:
    if name in FACADE:
        return None
    return LAYERS[name.split(".")[1]]


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_every_part_of_the_package_has_a_layer():
    parts = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir() if not p.name.startswith("__")}
    parts.discard("py")  # not a part
    assert parts - LAYERS.keys() == set(), "give each new part of the package its layer here and in docs/architecture.md"


def test_imports_point_down_the_layers(graph):
    """Mutation guarded: ``from markeropt.placement.result import Placement`` in a solver fails here."""
    up = []
    for src, targets in graph.items():
        for dst in targets:
            if dst in FACADE and src not in FACADE:
                up.append(f"{src} imports the façade {dst}")
            elif src not in FACADE and _layer(dst) > _layer(src):
                up.append(f"{src} (layer {_layer(src)}) imports {dst} (layer {_layer(dst)})")
    assert not up, "imports pointing up the layers:\n" + "\n".join(sorted(up))


def test_no_import_cycle(graph):
    """Mutation guarded: a module importing back one that imports it (even lazily, in a function)."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, "import cycles: " + "; ".join(" ↔ ".join(c) for c in cycles)


def test_no_module_is_loaded_by_name():
    """Commands and back ends are imported explicitly, so the graph above is the whole truth. The one
    exception is the façade's lazy loading, whose table must name exactly the modules and names its
    ``TYPE_CHECKING`` imports (which the graph reads) name."""
    facade = PACKAGE / "__init__.py"
    hits = [str(p.relative_to(PACKAGE.parent)) for p in PACKAGE.rglob("*.py")
            if p != facade and "import_module(" in p.read_text(encoding="utf-8")]
    assert not hits, f"importlib.import_module in {hits}"
    import markeropt

    tree = ast.parse(facade.read_text(encoding="utf-8"))
    typed = {alias.name: node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
             and node.module and node.module.startswith("markeropt.") for alias in node.names}
    assert typed == markeropt._WHERE
    assert set(markeropt.__all__) == set(markeropt._WHERE)


def test_nothing_writes_into_a_frozen_object():
    """The derived arrays belong to a Site; a frozen dataclass is never written through its __dict__."""
    bad = []
    for p in PACKAGE.rglob("*.py"):
        text = p.read_text(encoding="utf-8")
        for pattern in ("__dict__[", "object.__setattr__(", "vars(sub)["):
            if pattern in text:
                bad.append(f"{p.relative_to(PACKAGE.parent)}: {pattern}")
    assert not bad, bad
