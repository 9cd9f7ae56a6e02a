"""The long fuzz run: many more mutated map and bag files than CI's 200 each, and CLI cases.

Targets and mutators are the CI test's (``tests/test_guarantee_bad_files.py``): the map reader
(``PathMap.open`` and every read) must raise only a ``MapError`` or read back exactly what was
written; the bag ingestion (``snapnav.io.bags.RunReader``) of mutated ROS 1, ROS 2 sqlite3 and ROS 2
mcap bags must raise only a ``SnapnavError``. Anything else is a failure, reported with the
mutation that caused it. The ``cli`` target (hypothesis only) runs the command-line fuzzer of
``tests/test_guarantee_commands.py``: random commands, options, values and files; every exit must
be 0, 1 or 2 with a failure on one line of stderr, never a traceback.

Engines:

- ``hypothesis`` (default): random structured mutations (byte flips, random overwrites,
  truncation, insertion, deletion, zeroed pages, duplicated chunks; 1–4 per case), no shrinking
  beyond the first failure;
- ``atheris`` (if installed; ``pip install atheris``): coverage-guided libFuzzer mutation of the
  raw bytes of each pristine file, one subprocess per target, ``-runs`` cases each.

    .venv/bin/python bench/fuzz.py                          # 5,000 cases per target
    .venv/bin/python bench/fuzz.py --cases 500 --engine both
    .venv/bin/python bench/fuzz.py --targets cli --cli-cases 2000
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

import test_guarantee_bad_files as targets  # noqa: E402
from provenance import load_average, provenance  # noqa: E402

TARGETS = ("map", *targets.BAG_KINDS, "cli")

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def cli_target(cases: int, tmp: Path) -> dict[str, Any]:
    """Run ``cases`` CLI fuzz cases (hypothesis); exit-code counts and the first failure."""
    import test_guarantee_commands as commands

    files = commands.build_files(tmp / "cli_files")
    outcomes: collections.Counter[str] = collections.Counter()
    failure: dict[str, Any] = {}

    @settings(
        max_examples=cases, deadline=None, database=None, phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )  # fmt: skip
    @given(case=commands.cli_case())
    def case(case: tuple[str, list[str]]) -> None:
        command, args = case
        try:
            out = commands.fuzz_cli_once(files, tmp / "cli_case", command, args)
        except AssertionError as exc:
            outcomes["FAILURE"] += 1
            failure.setdefault("error", str(exc))
            return
        outcomes[f"{command}: {out}"] += 1

    started = time.perf_counter()
    case()
    return {
        "engine": "hypothesis",
        "cases": sum(outcomes.values()),
        "seconds": round(time.perf_counter() - started, 1),
        "outcomes": dict(sorted(outcomes.items())),
        "failure": failure or None,
    }


def hypothesis_target(
    target: str, cases: int, corpus: targets.Corpus, work: Path
) -> dict[str, Any]:
    """Run ``cases`` hypothesis cases on one target; outcome counts and the first failure."""
    outcomes: collections.Counter[str] = collections.Counter()
    failure: dict[str, Any] = {}

    @settings(
        max_examples=cases, deadline=None, database=None, phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )  # fmt: skip
    @given(mutations=targets.MUTATIONS)
    def case(mutations: list[targets.Mutation]) -> None:
        try:
            if target == "map":
                data = targets.mutate(corpus.map_bytes, mutations)
                out = targets.fuzz_map_once(corpus.map_bytes, corpus.map_reference, data, work)
            else:
                bag, name, original = corpus.bags[target]
                out = targets.fuzz_bag_once(bag, name, targets.mutate(original, mutations), work)
        except targets.UndocumentedError as exc:
            outcomes["FAILURE"] += 1
            failure.setdefault("error", str(exc))
            failure.setdefault("mutations", [m.__dict__ for m in mutations])
            return  # keep counting; reported below
        outcomes[out] += 1

    started = time.perf_counter()
    case()
    return {
        "engine": "hypothesis",
        "cases": sum(outcomes.values()),
        "seconds": round(time.perf_counter() - started, 1),
        "outcomes": dict(outcomes),
        "failure": failure or None,
    }


# -- atheris: one subprocess per target ------------------------------------------------------------
ATHERIS_CHILD = r"""
import sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import atheris
with atheris.instrument_imports():
    import snapnav.io.pathmap, snapnav.io.bags
import test_guarantee_bad_files as targets

target, corpus_dir, work = sys.argv[2], Path(sys.argv[3]), Path(sys.argv[4])
corpus = targets.build_corpus(corpus_dir)

def one(data: bytes) -> None:
    if target == "map":
        targets.fuzz_map_once(corpus.map_bytes, corpus.map_reference, data, work)
    else:
        bag, name, _ = corpus.bags[target]
        targets.fuzz_bag_once(bag, name, data, work)

seed_dir = Path(sys.argv[5])
seed = corpus.map_bytes if target == "map" else corpus.bags[target][2]
(seed_dir / "seed").write_bytes(seed)
atheris.Setup([sys.argv[0], *sys.argv[6:], str(seed_dir)], one)
atheris.Fuzz()
"""


def atheris_target(target: str, cases: int, tmp: Path) -> dict[str, Any]:
    d = tmp / f"atheris_{target}"
    for sub in ("corpus", "work", "seeds"):
        (d / sub).mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", ATHERIS_CHILD, str(ROOT / "tests"), target, str(d / "corpus"),
         str(d / "work"), str(d / "seeds"), f"-runs={cases}", "-max_len=200000",
         "-rss_limit_mb=4096", f"-artifact_prefix={d}/"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    log = proc.stdout + proc.stderr
    done = re.search(r"Done (\d+) runs", log)
    crashed = proc.returncode != 0
    return {
        "engine": "atheris",
        "cases": int(done.group(1)) if done else None,
        "seconds": round(time.perf_counter() - started, 1),
        "returncode": proc.returncode,
        "failure": log[-3000:] if crashed else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=5000, help="cases per target and engine")
    parser.add_argument("--engine", choices=("hypothesis", "atheris", "both"), default="both")
    parser.add_argument("--targets", nargs="*", default=list(TARGETS), choices=TARGETS)
    parser.add_argument("--cli-cases", type=int, default=2000, help="cases of the cli target")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "fuzz.json")
    args = parser.parse_args()
    console = Console()
    engines = ["hypothesis", "atheris"] if args.engine == "both" else [args.engine]
    if "atheris" in engines:
        try:
            import atheris  # noqa: F401
        except ImportError:
            console.print("atheris is not installed: hypothesis only")
            engines.remove("atheris")
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="snapnav-fuzz-") as tmp_name:
        tmp = Path(tmp_name)
        corpus = targets.build_corpus(tmp / "corpus")
        for engine in engines:
            for target in args.targets:
                if target == "cli" and engine != "hypothesis":
                    continue
                work = tmp / f"work_{engine}_{target}"
                work.mkdir()
                n = args.cli_cases if target == "cli" else args.cases
                with console.status(f"{engine}: {target}, {n} cases"):
                    if target == "cli":
                        res = cli_target(n, work)
                    elif engine == "hypothesis":
                        res = hypothesis_target(target, args.cases, corpus, work)
                    else:
                        res = atheris_target(target, args.cases, tmp)
                results[f"{engine}:{target}"] = res
                console.print(
                    f"{engine:10s} {target:13s} {res['cases']} cases in {res['seconds']} s"
                    f" — {'FAILURE' if res['failure'] else 'no undocumented exception'}"
                )
    table = Table(title="fuzzing: cases run and outcomes")
    for column in ("engine:target", "cases", "seconds", "outcomes", "failure"):
        table.add_column(column)
    for key, res in results.items():
        table.add_row(key, str(res["cases"]), str(res["seconds"]), str(res.get("outcomes", "")),
                      "yes" if res["failure"] else "none")  # fmt: skip
    console.print(table)
    report = {
        "cases_per_target": args.cases,
        "results": results,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    report["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    console.print(f"wrote {args.out}")
    if any(r["failure"] for r in results.values()):
        sys.exit(1)


if __name__ == "__main__":
    main()
