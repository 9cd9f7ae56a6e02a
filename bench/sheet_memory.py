"""The memory ceiling of ``snapnav inspect --sheet`` on crafted maps.

Two maps, each measured in a fresh process under ``/usr/bin/time -v`` (maximum resident set
size, the whole process: Python, NumPy, OpenCV, matplotlib):

- **bomb**: a 4-node map whose three thumbnails were replaced by 20000×20000 grey PNGs
  (1.2 MB together, 1.2 GB decoded): the reader refuses them from their header;
- **at the caps**: 100 nodes, a 2048×2048 camera in the metadata (so the 4 Mpx hard cap is the
  limit) and a 2048×2048 BGRA thumbnail on every node — the largest a map may hold — drawn on a
  100-thumbnail sheet.

    .venv/bin/python bench/sheet_memory.py      # writes bench/results/sheet_memory.json

A benchmark, never a test: ``tests/test_guarantee_bad_files.py`` asserts the bomb's bound.
"""

from __future__ import annotations

import json
import re
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from provenance import load_average, provenance  # noqa: E402
from snapnav.core.camera import kinect_camera  # noqa: E402
from snapnav.core.path import MapMetadata  # noqa: E402
from snapnav.core.view import View  # noqa: E402
from snapnav.io.pathmap import PathMap  # noqa: E402
from test_guarantee_bad_files import build_map, png_bomb  # noqa: E402

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def bomb_map(file: Path) -> None:
    build_map(file)
    bomb = png_bomb(20000, 20000)
    conn = sqlite3.connect(file)
    conn.executemany("UPDATE nodes SET thumbnail = ? WHERE idx = ?", [(bomb, i) for i in (0, 2, 3)])
    conn.commit()
    conn.close()


def capped_map(file: Path, nodes: int = 100) -> None:
    camera = kinect_camera().with_(width=2048, height=2048, cx=1023.5, cy=1023.5)
    rng = np.random.default_rng(0)
    with PathMap.create(file, MapMetadata(camera=camera, name="at the caps")) as m:
        for i in range(nodes):
            thumb = np.zeros((2048, 2048, 4), np.uint8)
            thumb[::64, ::64] = rng.integers(0, 256, (32, 32, 4), dtype=np.uint8)
            m.append(View.empty("brisk", 2048, 2048), float(i), thumbnail=thumb)


def measure(map_file: Path, sheet: Path) -> dict[str, Any]:
    code = "import sys; from snapnav.cli import main; sys.argv[0] = 'snapnav'; main()"
    cmd = ["/usr/bin/time", "-v", sys.executable, "-c", code, "inspect", str(map_file),
           "--sheet", str(sheet)]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    peak_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", run.stderr)[1])  # type: ignore[index]
    first = next((ln for ln in run.stderr.splitlines() if ln.startswith("snapnav")), "")
    return {
        "map_bytes": map_file.stat().st_size,
        "exit_code": run.returncode,
        "error": first,
        "peak_rss_mb": round(peak_kb / 1024, 1),
        "sheet_bytes": sheet.stat().st_size if sheet.exists() else None,
    }


def main() -> None:
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="snapnav-sheet-") as tmp_name:
        tmp = Path(tmp_name)
        bomb_map(tmp / "bomb.snapmap")
        capped_map(tmp / "capped.snapmap")
        results["bomb"] = measure(tmp / "bomb.snapmap", tmp / "bomb.png")
        results["at_the_caps"] = measure(tmp / "capped.snapmap", tmp / "capped.png")
    for name, res in results.items():
        print(f"{name:12s} exit {res['exit_code']}, peak RSS {res['peak_rss_mb']} MB, "
              f"map {res['map_bytes'] / 1e6:.2f} MB {res['error']}")  # fmt: skip
    out = ROOT / "bench" / "results" / "sheet_memory.json"
    results["provenance"] = provenance(LOAD_AT_START)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
