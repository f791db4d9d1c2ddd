"""The package's structure: no import circles among trajax's modules (counting imports inside functions too),
the library never imports the application, and ``import trajax.ga`` gives the GA module."""
import ast
import importlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "trajax"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """{module: the trajax modules it imports anywhere in its body}. ``from pkg import name`` counts as an
    import of ``pkg.name`` when that is a module, else of ``pkg``; the root package ``trajax`` (whose
    __init__ re-exports the API) is left out, as every submodule's import goes through it."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = ".".join(pkg[:len(pkg) - node.level + 1] + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            for t in targets:
                while t and t not in modules:
                    t = t.rpartition(".")[0]
                if t and t != "trajax" and t != name:
                    graph[name].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    graph = _imports()
    assert "trajax.app.cycle_config" in graph["trajax.app.config"] and "trajax.urdf" in graph["trajax.parsers"]
    assert _cycles(graph) == []
    # the detector finds a circle when there is one
    assert _cycles({**graph, "trajax.urdf": graph["trajax.urdf"] | {"trajax.parsers"}}) == [
        ["trajax.parsers", "trajax.urdf"]]


def test_the_library_never_imports_the_application():
    graph = _imports()
    library = [m for m in graph if not m.startswith("trajax.app") and m != "trajax.run"]
    assert {m: sorted(t for t in graph[m] if t.startswith("trajax.app")) for m in library
            if any(t.startswith("trajax.app") for t in graph[m])} == {}


def test_import_trajax_ga_is_the_ga_module():
    ga = importlib.import_module("trajax.ga")
    import trajax
    from trajax.optimisers import ga as optimisers_ga

    assert ga is trajax.ga is optimisers_ga and callable(ga.ask) and callable(ga.tell)


