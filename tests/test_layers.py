"""The house drawn from the imports: each module imports only from its own layer or the layers
below it (README, "Layout of the code"), so configuration and data flow one way."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "dobc_cli"

LAYERS = [
    ("foundations", {"errors", "conventions", "safe_yaml", "outpaths", "dryden",
                     "reference_file"}),
    ("scenario", {"scenario"}),
    ("numerics", {"disturbance", "trajectory", "design", "baselines", "core", "metrics", "lumped",
                  "robustness", "margins", "advise"}),
    ("writers", {"results", "plots", "schema_export", "starter"}),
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
