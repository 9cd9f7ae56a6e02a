"""Draw snapnav's layers from the code and list what lives in each module.

Reads the import graph with grimp (the library behind import-linter) and the layers from
``pyproject.toml`` ``[tool.importlinter]``, then

- writes ``docs/img/architecture.png``: one row per layer, one box per package or module, an
  arrow for every "imports" relation between boxes (aggregated), thicker with more imports;
- rewrites the module table of ``docs/architecture.md`` between its ``modules:start`` and
  ``modules:end`` markers: one line per module, the first line of its docstring.

Usage: ``.venv/bin/python scripts/architecture.py`` (``--check`` exits 1 if the table is stale).
"""

from __future__ import annotations

import argparse
import ast
import sys
import tomllib
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src"
DOC = ROOT / "docs" / "architecture.md"
PNG = ROOT / "docs" / "img" / "architecture.png"
START, END = "<!-- modules:start -->", "<!-- modules:end -->"


def layers() -> list[list[str]]:
    """The contract's layers, top first; each a list of sibling packages."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    contract = next(c for c in cfg["contracts"] if c["type"] == "layers")
    return [[p.strip() for p in layer.split("|")] for layer in contract["layers"]]


def modules() -> list[Path]:
    return sorted(p for p in (SRC / "snapnav").rglob("*.py") if "__pycache__" not in p.parts)


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def summary(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    line = " ".join(doc.strip().split("\n\n")[0].split())
    return line.replace("|", "\\|")


def table() -> str:
    rows = ["| module | lines | what lives there |", "| --- | --- | --- |"]
    for path in modules():
        n = len(path.read_text().splitlines())
        rows.append(f"| `{module_name(path)}` | {n} | {summary(path)} |")
    return "\n".join(rows)


def box_of(module: str) -> str:
    """The box a module is drawn in: core's subpackages and modules one each, other layers whole."""
    parts = module.split(".")
    if len(parts) >= 3 and parts[1] == "core":
        return ".".join(parts[:3])
    return ".".join(parts[:2])


def _ranks(nodes: list[str], edges: set[tuple[str, str]]) -> dict[str, int]:
    """Longest-path rank from the bottom: a node sits above everything it imports."""
    rank: dict[str, int] = {}

    def visit(n: str, seen: frozenset[str]) -> int:
        if n not in rank:
            below = [b for a, b in edges if a == n and b not in seen]
            rank[n] = 1 + max((visit(b, seen | {n}) for b in below), default=-1)
        return rank[n]

    for n in nodes:
        visit(n, frozenset())
    return rank


def draw() -> None:
    import grimp
    import matplotlib

    matplotlib.use("Agg")  # a script of its own: the library never switches backends
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    sys.path.insert(0, str(SRC))
    graph = grimp.build_graph("snapnav")
    rows = layers()
    layer_of = {pkg: r for r, layer in enumerate(rows) for pkg in layer}

    def top(m: str) -> str:
        return ".".join(m.split(".")[:2])

    outer: Counter[tuple[str, str]] = Counter()
    inner: set[tuple[str, str]] = set()
    for m in graph.modules:
        for imp in graph.find_modules_directly_imported_by(m):
            a, b = top(m), top(imp)
            if a in layer_of and b in layer_of and a != b:
                outer[(a, b)] += 1
            if a == b == "snapnav.core" and box_of(m) != box_of(imp):
                inner.add((box_of(m), box_of(imp)))
    fig, (ax, ax_core) = plt.subplots(1, 2, figsize=(15, 7.5), width_ratios=(1.25, 1))
    pos: dict[str, tuple[float, float]] = {}
    for r, layer in enumerate(rows):
        y = (len(rows) - 1 - r) * 1.0
        ax.add_patch(FancyBboxPatch((0.0, y - 0.32), 10.0, 0.64, boxstyle="round,pad=0.02",
                                    fc="0.96", ec="0.85"))  # fmt: skip
        for k, pkg in enumerate(layer):
            pos[pkg] = ((k + 0.5) * 10.0 / len(layer), y)
    for (a, b), n in outer.items():
        arrow = FancyArrowPatch(pos[a], pos[b], arrowstyle="-|>", mutation_scale=9,
                                lw=0.5 + 0.2 * min(n, 10), alpha=0.5, color="tab:blue",
                                connectionstyle="arc3,rad=0.12", shrinkA=12,
                                shrinkB=12)  # fmt: skip
        ax.add_patch(arrow)
    for name, (x, y) in pos.items():
        box = {"boxstyle": "round,pad=0.35", "fc": "white", "ec": "0.3"}
        ax.text(x, y, name.removeprefix("snapnav."), ha="center", va="center", fontsize=10,
                zorder=3, bbox=box)  # fmt: skip
    ax.set_xlim(-0.2, 10.2)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.axis("off")
    ax.set_title("layers (import-linter contract); an arrow: A imports B", fontsize=11)
    core = sorted({b for e in inner for b in e})
    rank = _ranks(core, inner)
    levels: dict[int, list[str]] = {}
    for n in core:
        levels.setdefault(rank[n], []).append(n)
    cpos = {n: ((k + 0.5) / len(ns), r) for r, ns in levels.items() for k, n in enumerate(ns)}
    for a, b in inner:
        ax_core.add_patch(FancyArrowPatch(cpos[a], cpos[b], arrowstyle="-|>", mutation_scale=8,
                                          lw=0.8, alpha=0.45, color="tab:green",
                                          connectionstyle="arc3,rad=0.1", shrinkA=14,
                                          shrinkB=14))  # fmt: skip
    for n, (x, y) in cpos.items():
        ax_core.text(x, y, n.removeprefix("snapnav.core."), ha="center", va="center",
                     fontsize=9.5, zorder=3,
                     bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "0.3"})  # fmt: skip
    ax_core.set_xlim(-0.05, 1.05)
    ax_core.set_ylim(-0.6, max(levels) + 0.6)
    ax_core.axis("off")
    ax_core.set_title("inside snapnav.core (no cycles between these)", fontsize=11)
    fig.tight_layout()
    PNG.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(PNG, dpi=100)
    plt.close(fig)


def write_table(check: bool) -> bool:
    text = DOC.read_text()
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{START}\n{table()}\n{END}{tail}"
    if check:
        return new == text
    DOC.write_text(new)
    return True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--check", action="store_true", help="only check the table is up to date")
    args = ap.parse_args()
    if args.check:
        ok = write_table(check=True)
        print("docs/architecture.md is up to date" if ok else "docs/architecture.md is stale")
        return 0 if ok else 1
    draw()
    write_table(check=False)
    print(f"wrote {PNG.relative_to(ROOT)} and the table of {DOC.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
