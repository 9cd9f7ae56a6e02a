"""The runnable examples in docs/ run as written (from the repository root, files in a temp dir)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / page).read_text(), re.S)


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_the_navigator_page_teaches_and_repeats_in_the_synthetic_world(tmp_path: Path) -> None:
    code = _python_blocks("navigator.md")[-1].replace('"tests"', repr(str(ROOT / "tests")))
    run = _run(code, tmp_path)
    assert run.returncode == 0, run.stderr
    assert "REPEATING → FINISHED" in run.stdout


def test_the_path_map_page_writes_reads_copies_and_resumes_a_map(tmp_path: Path) -> None:
    run = _run(_python_blocks("pathmap.md")[0], tmp_path)
    assert run.returncode == 0, run.stderr
    assert "3 hallway 0.2" in run.stdout
    assert (tmp_path / "copy.snapmap").exists()
