"""Regenerate "Layout of the code" from the imports: docs/layout.md and docs/figures/layout.png.

    python docs/make_layout.py            # rewrite both
    python docs/make_layout.py --check    # exit 1 if docs/layout.md is stale (tests do this)

Reads every module of dobc_cli with ``ast`` (nothing is imported, nothing compiled): its
package, its one-line job (the first line of its docstring), its length, and the modules it
imports at run time (module level or inside functions; ``if TYPE_CHECKING:`` blocks aside).
The floors and their order are those ``tests/test_layers.py`` enforces (its ``LAYERS``); the
arrows are the imports between packages and flat modules, so the picture cannot drift from the
code. Takes about a second.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_layers import LAYERS, MODULES, PKG, RANK, import_graph  # noqa: E402

DOC = ROOT / "docs" / "layout.md"
FIGURE = ROOT / "docs" / "figures" / "layout.png"


def unit_of(module: str) -> str:
    """The floor unit of a module: its package under dobc_cli, or the flat module itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def job(path: Path) -> str:
    """The first line of a module's docstring."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    return doc.strip().splitlines()[0].strip() if doc.strip() else "(no docstring)"


def unit_arrows() -> dict[str, dict[str, int]]:
    """unit -> {unit it imports: number of module-to-module imports}."""
    out: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for m, deps in import_graph().items():
        for d in deps:
            a, b = unit_of(m), unit_of(d)
            if a != b and b != "__init__":
                out[a][b] += 1
    return out


def units() -> dict[str, list[str]]:
    """unit -> its modules (a package's, or the flat module alone), sorted."""
    out: dict[str, list[str]] = defaultdict(list)
    for m in MODULES:
        out[unit_of(m)].append(m)
    return {u: sorted(ms) for u, ms in out.items()}


def layout_markdown() -> str:
    us = units()
    arrows = unit_arrows()
    top = sorted(p.name for p in PKG.glob("*.py") if p.name != "__init__.py")
    pkgs = sorted(u for u in us if (PKG / u).is_dir())
    out = [
        "# Layout of the code",
        "",
        "Generated from the imports by `python docs/make_layout.py` (do not edit by hand; "
        "`tests/test_layers.py` fails when this file is stale and enforces the floors).",
        "",
        f"`dobc_cli/` holds {len(MODULES)} modules: {len(pkgs)} packages "
        f"({', '.join(f'`{p}/`' for p in pkgs)}) and {len(top)} flat modules at the top. "
        "Each module imports only from its own floor or the floors below it; no module imports "
        "one that imports it back; nothing but the command line imports `cli/`.",
        "",
        "![packages and their imports](figures/layout.png)",
        "",
        "| floor | packages and modules | imports from |",
        "|---|---|---|",
    ]
    for name, members in LAYERS:
        present = [u for u in sorted(members) if u in us and u != "__init__"]
        if not present:
            continue
        cells = ", ".join(f"`{u}/`" if (PKG / u).is_dir() else f"`{u}`" for u in present)
        deps = sorted({d for u in present for d in arrows.get(u, {})} - set(present))
        out.append(f"| {name} | {cells} | {', '.join(deps) or '-'} |")
    out += ["", "## Modules, floor by floor", ""]
    for name, members in LAYERS:
        present = [u for u in sorted(members) if u in us and u != "__init__"]
        if not present:
            continue
        out += [f"### {name}", "", "| module | job |", "|---|---|"]
        for u in present:
            for m in us[u]:
                rel = MODULES[m].relative_to(PKG).as_posix()
                out.append(f"| `{rel}` | {job(MODULES[m]).replace('|', '/')} |")
        out.append("")
    out += ["## Arrows between packages and flat modules", "",
            "Each line: a unit, then the units it imports, lowest floor first.", ""]
    for u in sorted(arrows, key=lambda u: (RANK.get(u, 99), u)):
        deps = sorted(arrows[u], key=lambda d: (RANK.get(d, 99), d))
        out.append(f"- `{u}` -> " + ", ".join(f"`{d}`" for d in deps))
    return "\n".join(out) + "\n"


def _order_rows(rows: list[list[str]], arrows: dict[str, dict[str, int]]) -> list[list[str]]:
    """Order each floor's units by the mean position of their neighbours (a few sweeps of
    the barycentre heuristic), so that fewer arrows cross."""
    rows = [sorted(r) for r in rows]
    nbr: dict[str, set[str]] = defaultdict(set)
    for a, ds in arrows.items():
        for b in ds:
            nbr[a].add(b)
            nbr[b].add(a)
    for _ in range(4):
        pos = {u: (k + 0.5) / len(r) for r in rows for k, u in enumerate(r)}
        rows = [sorted(r, key=lambda u: (sum(pos[v] for v in nbr[u] if v in pos) /
                                          max(1, len([v for v in nbr[u] if v in pos])), u))
                for r in rows]
    return rows


def draw(path: Path) -> None:
    """The floors as rows (the ground floor at the bottom), an arrow per imported unit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    us = units()
    arrows = unit_arrows()
    rows, names = [], []
    for name, members in LAYERS:
        present = [u for u in sorted(members) if u in us and u != "__init__"]
        if present:
            rows.append(present)
            names.append(name)
    rows = _order_rows(rows, arrows)
    slot = 1.45  # a box is 1.2 wide
    width = slot * max(len(r) for r in rows)
    xy = {}
    for k, r in enumerate(rows):
        for j, u in enumerate(r):
            xy[u] = ((j + 0.5) * width / len(r), 1.6 * k)
    fig, ax = plt.subplots(figsize=(max(9.0, 1.1 * width), 1.35 * len(rows) + 1.0))
    for (a, ds) in arrows.items():
        for b, n in ds.items():
            if a not in xy or b not in xy:
                continue
            (x0, y0), (x1, y1) = xy[a], xy[b]
            same = y0 == y1
            ground = y1 == 0.0 and not same  # into the foundations: faint
            ax.add_patch(FancyArrowPatch(
                (x0, y0 - 0.22 if not same else y0), (x1, y1 + 0.22 if not same else y1),
                arrowstyle="-|>", mutation_scale=9, lw=0.5 + 0.25 * min(n, 6),
                color="#555555" if not same else "#c0392b", alpha=0.2 if ground else 0.5,
                connectionstyle="arc3,rad=0.25" if same else "arc3,rad=0.0",
                shrinkA=12, shrinkB=12, zorder=1))
    for u, (x, y) in xy.items():
        pkg = (PKG / u).is_dir()
        n = len(us[u])
        ax.add_patch(FancyBboxPatch((x - 0.6, y - 0.22), 1.2, 0.44,
                                    boxstyle="round,pad=0.02,rounding_size=0.08",
                                    fc="#dbe7fb" if pkg else "#f4f4f4",
                                    ec="#1f4fd8" if pkg else "#888888", lw=1.0, zorder=2))
        ax.text(x, y, f"{u}/\n{n} modules" if pkg else u, ha="center", va="center",
                fontsize=8 if pkg else 7.5, fontweight="bold" if pkg else "normal", zorder=3)
    for k, name in enumerate(names):
        ax.text(-0.35, 1.6 * k, name, ha="right", va="center", fontsize=9, style="italic",
                color="#333333")
    ax.set_xlim(-2.4, width + 0.2)
    ax.set_ylim(-0.6, 1.6 * (len(rows) - 1) + 0.6)
    ax.axis("off")
    ax.set_title("dobc_cli: floors (bottom: foundations) and imports between packages (blue) "
                 "and flat modules; red: within a floor; faint: into the foundations\n"
                 "generated by python docs/make_layout.py", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str]) -> int:
    text = layout_markdown()
    if "--check" in argv:
        if not DOC.exists() or DOC.read_text(encoding="utf-8") != text:
            print(f"{DOC.relative_to(ROOT)} is stale: run python docs/make_layout.py")
            return 1
        return 0
    DOC.write_text(text, encoding="utf-8")
    draw(FIGURE)
    print(f"wrote {DOC.relative_to(ROOT)} and {FIGURE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
