"""The closed-loop tables of ``docs/appearance.md`` from ``bench/appearance.py``'s files.

    .venv/bin/python bench/appearance_table.py                 # the presets' table
    .venv/bin/python bench/appearance_table.py --combinations  # the combinations' table

Reads ``bench/results/appearance_closed_loop_default.json`` (dense, taught start),
``appearance_closed_loop_sparse_default.json`` (sparse, taught start) and
``appearance_basin_default.json`` (dense basin) and prints one row per preset, in the order the
dense file lists them; the basin's tracking error after the first metre and after 3 m of progress
(once the approach from 0.5 m is over; "—" for a file written before that figure existed). It
only formats what the files hold; ``tests/test_readme_numbers.py`` checks that the table in the
docs is this output. ``--combinations`` reads ``appearance_closed_loop_combinations.json``
(dense and sparse, taught start) and ``appearance_basin_combinations.json`` instead.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
FILES = (
    "appearance_closed_loop_default.json",
    "appearance_closed_loop_sparse_default.json",
    "appearance_basin_default.json",
)
COMBINATION_FILES = (
    "appearance_closed_loop_combinations.json",
    "appearance_closed_loop_combinations.json",
    "appearance_basin_combinations.json",
)
HEADER = (
    "| preset | dense, taught start: lateral RMS / max | sparse, taught start | dense basin "
    "(8 starts): completed | basin, completed runs: lateral RMS after 1 m, median / worst | "
    "after 3 m: RMS median / worst, max worst |"
)


def _runs(name: str, variant: str) -> list[dict[str, Any]]:
    runs = json.loads((RESULTS / name).read_text())["closed_loop"]["runs"]
    return [r for r in runs if r["variant"] == variant]


def _cm(run: dict[str, Any]) -> str:
    return f"{100 * run['lateral_rms_m']:.1f} / {100 * run['lateral_max_m']:.1f} cm"


def _start(run: dict[str, Any]) -> str:
    return f"{run['start_lateral_m']:+.1f} m {run['start_heading_deg']:+.0f}°"


def rows(files: tuple[str, str, str] = FILES) -> list[str]:
    """The table's lines: header, rule, one row per preset (``files``: dense, sparse, basin)."""
    variants = ("dense", "sparse", "dense")
    dense, sparse, basin = (_runs(f, v) for f, v in zip(files, variants, strict=True))
    out = [HEADER, "| --- | --- | --- | --- | --- | --- |"]
    for run in dense:
        name = run["appearance"]
        sp = [r for r in sparse if r["appearance"] == name]
        sp_cell = (
            "not run"
            if not sp
            else ("completes, " if sp[0]["completed"] else f"{sp[0]['final_state']}, ") + _cm(sp[0])
        )
        ba = [r for r in basin if r["appearance"] == name]
        done = [r for r in ba if r["completed"]]
        failed = [r for r in ba if not r["completed"]]
        ba_cell = f"{len(done)} of {len(ba)}"
        if failed:
            lost = ", ".join(f"{r['final_state']} from {_start(r)}" for r in failed)
            ba_cell += f" ({lost})"
        settled = [r["lateral_rms_settled_m"] for r in done]
        st_cell = (
            f"{100 * statistics.median(settled):.1f} / {100 * max(settled):.1f} cm"
            if settled
            else "—"
        )
        after = [(r["lateral_rms_after3_m"], r["lateral_max_after3_m"]) for r in done
                 if "lateral_rms_after3_m" in r]  # fmt: skip
        a3_cell = (
            f"{100 * statistics.median(a for a, _ in after):.1f} / "
            f"{100 * max(a for a, _ in after):.1f} cm, {100 * max(m for _, m in after):.1f} cm"
            if after
            else "—"
        )
        out.append(f"| {name} | {_cm(run)} | {sp_cell} | {ba_cell} | {st_cell} | {a3_cell} |")
    return out


def main() -> int:
    print("\n".join(rows(COMBINATION_FILES if "--combinations" in sys.argv[1:] else FILES)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
