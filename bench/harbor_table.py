"""The harbor table of ``docs/simulator.md`` from two ``bench/harbor.py`` results files.

    .venv/bin/python bench/harbor_table.py \
        bench/results/harbor_boat_law.json bench/results/harbor.json

Prints one Markdown row per run of the second file, with the same run of the first beside it
(— where the first has none). It only formats what the files hold.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def key(run: dict[str, Any]) -> tuple[Any, ...]:
    return tuple(run.get(k) for k in ("wind_mps", "seed", "variant", "start", "boat", "response_s"))


def cell(run: dict[str, Any] | None) -> str:
    if run is None:
        return "—"
    if "error" in run:
        return f"error: {run['error']}"
    state = str(run["final_state"])
    head = "**docked**" if run["docked"] else "no"
    return (
        f"{head} ({state}), {100 * run['lateral_rms_m']:.0f} / {100 * run['lateral_max_m']:.0f} cm,"
        f" final {run['final_position_error_m']:.2f} m, {100 * run['progress_fraction']:.0f} %"
    )


def main(argv: list[str]) -> int:
    before_file, after_file = (Path(a) for a in argv[1:3])
    before = {key(r): r for r in json.loads(before_file.read_text())["runs"]}
    after = json.loads(after_file.read_text())["runs"]
    print("| wind | variant | start | boat | before | after |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in sorted(after, key=lambda r: (r.get("boat") is not None, r["wind_mps"],
                                          r["variant"], r["start"])):  # fmt: skip
        boat = r.get("boat") or "nominal"
        if r.get("response_s"):
            boat += f" response_s {r['response_s']:g}"
        print(f"| {r['wind_mps']:g} m/s | {r['variant']} | {r['start']} | {boat} | "
              f"{cell(before.get(key(r)))} | {cell(r)} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
