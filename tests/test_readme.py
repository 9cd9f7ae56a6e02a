"""The README's commands and first Python example stay true."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_starts_with_the_two_commands() -> None:
    first_block = re.search(r"```bash\n(.*?)```", README, re.S)
    assert first_block is not None
    assert README.index("```bash") < 20  # right below the title
    lines = [ln for ln in first_block.group(1).splitlines() if ln.strip()]
    assert lines == [
        "bash scripts/setup.sh && .venv/bin/snapnav demo --out out/demo",
        "bash scripts/test.sh",
    ]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in ci


def test_first_python_example_runs_and_prints_what_it_says(
    capsys: pytest.CaptureFixture[str],
) -> None:
    block = re.search(r"```python\n(.*?)```", README, re.S)
    assert block is not None
    exec(compile(block.group(1), "README.md", "exec"), {})
    printed = capsys.readouterr().out.split()
    documented = re.search(r"# (True \d+ \[.*?\] [\d.]+)", block.group(1))
    assert documented is not None
    assert printed[0] == "True"
    assert printed[-1] == documented.group(1).split()[-1]  # the magnitude
