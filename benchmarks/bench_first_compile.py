"""Benchmark: the CPU time of a first ``imptune.simulate`` with an empty kernel cache.

Each (checkout, scenario) runs in a fresh process with a fresh, empty cache
folder (``IMPTUNE_CACHE_DIR``), imports imptune from that checkout's ``src``
and simulates the scenario once; it reports the process's user + system CPU
time (compile included, the planner's too) and the objective, so checkouts
can be compared in one run (docs/performance.md, "What the new capabilities
cost a first run"). Checkouts run one after the other: two compiles side by
side on a 2-core machine slow each other down.

Usage::

    python benchmarks/bench_first_compile.py [--checkout PATH ...] [--scenario NAME_OR_TOML ...]

Defaults: this checkout, the paper scenario.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, resource, sys, time
t = time.perf_counter()
import imptune
r = imptune.simulate(sys.argv[1])
u = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"cpu": u.ru_utime + u.ru_stime, "wall": time.perf_counter() - t,
                  "objective": r.objective, "module": imptune.__file__}))
"""


def first_simulate(checkout: Path, scenario: str) -> dict[str, object]:
    with tempfile.TemporaryDirectory(prefix="imptune-first-compile-") as cache:
        env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",)}
        env |= {"IMPTUNE_CACHE_DIR": cache, "PYTHONPATH": str(checkout / "src")}
        res = subprocess.run([sys.executable, "-c", CHILD, scenario], env=env,
                             capture_output=True, text=True, check=True)  # fmt: skip
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkout", action="append", type=Path,
                    help="a checkout to measure (repeatable; default: this one)")  # fmt: skip
    ap.add_argument("--scenario", action="append",
                    help="scenario name or TOML path (repeatable; default: paper)")  # fmt: skip
    args = ap.parse_args(argv)
    checkouts = args.checkout or [ROOT]
    scenarios = args.scenario or ["paper"]
    for checkout in checkouts:
        if not (checkout / "src" / "imptune").is_dir():
            ap.error(f"--checkout: {checkout} has no src/imptune")
    print("| checkout | scenario | first simulate [s CPU] | wall [s] | objective |")
    print("|---|---|---:|---:|---:|")
    for scenario in scenarios:
        for checkout in checkouts:
            r = first_simulate(checkout.resolve(), scenario)
            print(f"| {checkout} | {scenario} | {r['cpu']:.1f} | {r['wall']:.1f} | "
                  f"{r['objective']!r} |", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
