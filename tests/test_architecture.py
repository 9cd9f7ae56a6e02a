"""The layer contract (docs/architecture.md) holds, and a planted upward import breaks it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LINT = Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(not LINT.exists(), reason="import-linter is a test extra")


def _lint(src: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    return subprocess.run(
        [str(LINT), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
        capture_output=True, text=True, env=env, cwd=src.parent, timeout=300,
    )  # fmt: skip


def test_the_layer_contract_holds() -> None:
    run = _lint(ROOT / "src")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 broken" in run.stdout


@pytest.mark.parametrize(
    ("module", "planted"),
    [
        ("core/camera.py", "import snapnav.sim.runner"),  # the core reaching up into an edge
        ("io/images.py", "from snapnav.ros import adapter"),  # io reaching into ROS
        ("core/view.py", "import matplotlib"),  # the core using a plotting library
    ],
)
def test_a_planted_upward_import_breaks_it(tmp_path: Path, module: str, planted: str) -> None:
    src = tmp_path / "src"
    shutil.copytree(
        ROOT / "src" / "snapnav", src / "snapnav", ignore=shutil.ignore_patterns("__pycache__")
    )
    target = src / "snapnav" / module
    target.write_text(target.read_text() + f"\n{planted}  # planted\n")
    run = _lint(src)
    assert run.returncode != 0
    assert "BROKEN" in run.stdout or "broken" in run.stdout
    assert module.replace("/", ".").removesuffix(".py") in run.stdout.replace("\n", "")


def test_the_module_table_in_docs_is_up_to_date() -> None:
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "architecture.py"), "--check"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 0, "run scripts/architecture.py: " + run.stdout + run.stderr


def test_no_import_cycles_between_the_core_parts() -> None:
    grimp = pytest.importorskip("grimp")
    graph = grimp.build_graph("snapnav")
    parts = sorted(
        {".".join(m.split(".")[:3]) for m in graph.modules if m.startswith("snapnav.core.")}
    )
    for a in parts:
        for b in parts:
            if a < b:
                assert not (
                    graph.chain_exists(importer=a, imported=b, as_packages=True)
                    and graph.chain_exists(importer=b, imported=a, as_packages=True)
                ), f"{a} and {b} import each other"
