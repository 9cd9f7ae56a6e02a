"""The tables of automatic experiences in ``docs/appearance.md``, from their results files.

    .venv/bin/python bench/auto_experience_table.py      # prints both tables (Markdown)

``bench/results/localize_map_experience_auto.json`` (``localize_map.py --experience season
--auto``) gives the localization table, ``bench/results/auto_experience.json``
(``auto_experience.py``) the closed-loop one; ``tests/test_readme_numbers.py`` checks that the
document shows them as printed here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def localize_table(data: dict[str, Any]) -> list[str]:
    """Season and taught-light localization without, with (default: homing only) and with
    ``localize_auto``."""
    info = data["experience"]
    rows = [
        ("taught views only", "without_experience"),
        (f"with {info['name']} ({info['nodes']} of "
         f"{data['map']['nodes']} nodes), default: homing only", "with_experience"),
        (f"with {info['name']}, `localize_auto=True`", "with_localize_auto_experience"),
    ]  # fmt: skip
    out = [
        "| map | same light | season, within 0.3 m | season, within 2 nodes |",
        "| --- | --- | --- | --- |",
    ]
    for label, key in rows:
        if key not in data:
            continue
        per = data[key]["per_light"]
        out.append(
            f"| {label} | {_pct(per['same']['correct'])} | {_pct(per['season']['correct'])} | "
            f"{_pct(per['season']['within_2_nodes'])} |"
        )
    return out


def _cm(x: Any) -> str:
    return "—" if x is None or not math.isfinite(float(x)) else f"{100 * float(x):.1f} cm"


def loop_table(data: dict[str, Any]) -> list[str]:
    """One row per world, preset and run."""
    out = [
        "| world | light | run | end | lateral RMS after 1 m | weak homings | nodes recorded |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in data["runs"]:
        weak = r["weak_share"]
        weak_s = "—" if weak is None or not math.isfinite(weak) else f"{100 * weak:.0f} %"
        out.append(
            f"| {r['world']} | {r['preset']} | {r['label']} | {r['final_state']} | "
            f"{_cm(r['lateral_rms_after_1m_m'])} | {weak_s} | "
            f"{r['nodes_recorded']} of {r['path_nodes']} |"
        )
    return out


def tables() -> tuple[list[str], list[str]]:
    loc = json.loads((RESULTS / "localize_map_experience_auto.json").read_text())
    loop = json.loads((RESULTS / "auto_experience.json").read_text())
    return localize_table(loc), loop_table(loop)


def main() -> int:
    a, b = tables()
    print("\n".join(a))
    print()
    print("\n".join(b))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
