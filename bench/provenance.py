"""Where a benchmark's figures come from: the commit, the command line and the machine.

Every results file under ``bench/results/`` carries :func:`provenance` under the key
``"provenance"``: the commit (with ``-dirty`` when tracked files differed from it), the command
that wrote it, and the machine (cores, CPU model, library versions, load average before and
after) — timings from a loaded machine are then recognisable as such.
"""

from __future__ import annotations

import contextlib
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any


def git_commit() -> str:
    """HEAD of the repository the benchmarks live in, with ``-dirty`` when tracked files other
    than ``bench/results`` differ from it ("unknown" outside a git checkout)."""
    here = Path(__file__).parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, check=True).stdout.strip()  # fmt: skip
        # results files being written by another benchmark do not make the code dirty
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                ":/", ":(exclude,top)bench/results"],
                               cwd=here, capture_output=True, text=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; the platform's processor string elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> list[float]:
    """The 1-, 5- and 15-minute load averages (NaN where the platform has none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return [float("nan")] * 3


def machine() -> dict[str, Any]:
    """Cores, CPU model, OS and the versions of what the timings depend on."""
    import cv2
    import numpy as np

    out: dict[str, Any] = {
        "cores": os.cpu_count(),
        "cpu_model": cpu_model(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "opencv_threads": cv2.getNumThreads(),
    }
    try:
        import faiss

        out["faiss"] = getattr(faiss, "__version__", "unknown")
    except ImportError:  # pragma: no cover - a declared dependency
        out["faiss"] = None
    return out


def command_line() -> str:
    """The command that is running, as typed (``python bench/x.py --flag``)."""
    script = Path(sys.argv[0])
    with contextlib.suppress(ValueError):
        script = script.resolve().relative_to(Path(__file__).resolve().parent.parent)
    return shlex.join(["python", str(script), *sys.argv[1:]])


#: The commit when the benchmark started (imported this module): the code that ran, even if
#: commits land while a long benchmark runs.
COMMIT_AT_START = git_commit()


def provenance(load_at_start: list[float] | None = None) -> dict[str, Any]:
    """Commit (the one the benchmark started from; ``commit_at_end`` as well when HEAD moved
    while it ran), command line, machine and load averages (at the start, if given, and now)."""
    now = git_commit()
    return {
        "commit": COMMIT_AT_START,
        **({"commit_at_end": now} if now != COMMIT_AT_START else {}),
        "command": command_line(),
        "machine": machine(),
        "load_average_start": load_at_start,
        "load_average_end": load_average(),
    }
