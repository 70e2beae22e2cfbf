"""The house drawn from the imports: each module imports only from its own layer or the layers
below it (README, "Layout of the code"), so configuration and data flow one way; no module
imports another that imports it back (no circle, at module or function level); the library
never imports the command line; no room is too big and the ground floor stays short.

docs/layout.md and docs/figures/layout.png are drawn from the same imports
(``python docs/make_layout.py``)."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "dobc_cli"

LAYERS = [
    ("foundations", {"errors", "conventions", "safe_yaml", "outpaths", "dryden",
                     "reference_file", "dirlock", "argcheck", "cachefiles"}),
    ("scenario", {"scenario"}),
    ("numerics", {"disturbance", "trajectory", "design", "design_model", "baselines", "core",
                  "metrics",
                  "robustness", "advise", "plugins"}),
    ("writers", {"results", "plots"}),
    ("orchestration", {"runner", "montecarlo", "check", "sweep", "tune"}),
    ("front", {"cli", "__init__"}),
]
RANK = {m: k for k, (_, mods) in enumerate(LAYERS) for m in mods}


def _unit(path: Path) -> str:
    """The layer unit of a file: its top-level module or package under dobc_cli."""
    return path.relative_to(PKG).parts[0].removesuffix(".py")


def _runtime_nodes(tree: ast.AST):
    """Every node except those under ``if TYPE_CHECKING:`` (annotations carry no data)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            stack.extend(node.orelse)
            continue
        yield node
        stack.extend(ast.iter_child_nodes(node))


def _imports(path: Path) -> set[str]:
    """dobc_cli units a file imports at run time (at module level or inside functions)."""
    rel = path.relative_to(PKG).parts
    pkg = ["dobc_cli", *rel[:-1]]
    out = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg[: len(pkg) - (node.level - 1)]
            parts = [*base, *(node.module.split(".") if node.module else [])]
            if len(parts) == 1:  # from . import x
                out.update(a.name for a in node.names)
            else:
                out.add(parts[1])
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dobc_cli."):
            out.add(node.module.split(".")[1])
    return out


def test_every_module_has_a_layer():
    units = {_unit(p) for p in PKG.rglob("*.py")}
    assert units - set(RANK) == set()


def test_no_import_reaches_up_a_layer():
    bad = []
    for path in PKG.rglob("*.py"):
        me = _unit(path)
        for dep in _imports(path) - {me, "__version__"}:
            if dep in RANK and RANK[dep] > RANK[me]:
                bad.append(f"{path.relative_to(PKG)} ({LAYERS[RANK[me]][0]}) imports {dep} "
                           f"({LAYERS[RANK[dep]][0]})")
    assert not bad, "\n".join(sorted(bad))


# --------------------------------------------------------------------------------------------
# Module by module
# --------------------------------------------------------------------------------------------

#: The one module allowed past MAX_LINES: the scenario language, one class per section.
LONG_MODULES = {"scenario/schema.py"}
MAX_LINES = 600
#: Modules (``*.py`` other than ``__init__.py``) allowed at the top of dobc_cli/.
MAX_TOP_MODULES = 20


def _module(path: Path) -> str:
    """Dotted name of a file under dobc_cli (a package's ``__init__`` is the package)."""
    parts = ["dobc_cli", *path.relative_to(PKG).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module(p): p for p in PKG.rglob("*.py")}


def _module_imports(path: Path) -> set[str]:
    """dobc_cli modules a file imports at run time (module level or inside functions):
    ``from .a import b`` is module ``a.b`` when that is a module, else ``a``."""
    me = _module(path)
    pkg = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
    out = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join([*pkg[: len(pkg) - (node.level - 1)],
                                 *(node.module.split(".") if node.module else [])])
            else:
                base = node.module or ""
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                     for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != me:
                out.add(name)
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the dobc_cli modules it imports (also read by docs/make_layout.py)."""
    return {m: _module_imports(p) for m, p in MODULES.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_circles_finds_a_circle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e2"}, "e2": set()}
    assert circles(g) == [["a", "b", "c"]]


def test_no_import_circle_between_modules():
    graph = import_graph()
    found = circles(graph)
    assert not found, "\n".join(
        " <-> ".join(c) + ": " + "; ".join(f"{m} imports {sorted(graph[m] & set(c))}" for m in c)
        for c in found)


def test_no_library_module_imports_the_command_line():
    bad = [f"{m} imports {sorted(d for d in deps if d.split('.')[1:2] == ['cli'])}"
           for m, deps in import_graph().items()
           if m.split(".")[1:2] != ["cli"] and any(d.split(".")[1:2] == ["cli"] for d in deps)]
    assert not bad, bad


def test_no_module_over_600_lines_but_the_schema():
    long = {str(p.relative_to(PKG)): n for p in PKG.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    # Being split on other branches of issue 25; until they land (then delete the line):
    for pending in ("advise.py", "core/batch.py"):  # the advise/ package; the one loop body
        long.pop(pending, None)
    assert set(long) <= LONG_MODULES, long


def test_the_top_of_the_package_stays_short():
    top = sorted(p.name for p in PKG.glob("*.py") if p.name != "__init__.py")
    assert len(top) <= MAX_TOP_MODULES, top


def test_every_sub_package_says_what_it_may_import():
    for init in sorted(PKG.glob("*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
        assert "May import" in doc, init.relative_to(PKG)
        for mod in init.parent.glob("*.py"):  # each module says its job in its first line
            first = (ast.get_docstring(ast.parse(mod.read_text(encoding="utf-8"))) or "")
            assert first.strip(), mod.relative_to(PKG)


def test_the_generated_layout_of_the_code_is_current():
    import importlib.util

    root = PKG.parent
    spec = importlib.util.spec_from_file_location("make_layout", root / "docs" / "make_layout.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (root / "docs" / "layout.md").read_text(encoding="utf-8") == mod.layout_markdown(), \
        "docs/layout.md is stale: run python docs/make_layout.py"
