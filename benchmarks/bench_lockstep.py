"""Benchmark: the lockstep kernel (v2) against an earlier checkout, side by side in one run.

Measures (never asserts) and prints ratios, each from runs interleaved with
the baseline's so both see the same load from other processes:

1. the paper arm in ``imptune.evaluate`` on one thread (N gain vectors, the
   closed-form path): simulated steps per second;
2. ``evaluate`` with 2 threads against 1 for N = 1024 (new code only);
3. the generic recursive Newton-Euler path on the PUMA 560 example
   (``examples/puma560-press.toml``) on one thread;
4. a cold start: ``import imptune`` and the first ``simulate`` of the paper
   scenario in a fresh process with an empty kernel cache.

Times are process CPU times (one thread) or wall times (two threads), the
minimum over repeats. The baseline is any checkout of imptune (for example
``git worktree add /tmp/imptune-v1 3c969f2``), run from its ``src`` folder
with the same Python.

Usage::

    python benchmarks/bench_lockstep.py --baseline /tmp/imptune-v1 [--repeats 5] [--n 64]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SNIPPET = r"""
import json, sys, time
import numpy as np
import imptune
what, n, repeats, workers = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
if what == "paper":
    sc = imptune.paper_scenario()
    lo, hi = [20.0, 5.0, 0.0], [250.0, 50.0, 20.0]
else:
    sc = imptune.load_scenario(sys.argv[5])
    lo, hi = [50.0, 10.0, 0.0], [400.0, 60.0, 10.0]
g = np.random.default_rng(0).uniform(lo, hi, (n, 3))
imptune.evaluate(sc, g[:2], workers=workers)  # compile or load
clock = time.process_time if workers == 1 else time.perf_counter
best = float("inf")
for _ in range(repeats):
    t = clock()
    obj = imptune.evaluate(sc, g, workers=workers)
    best = min(best, clock() - t)
steps = imptune.simulate(sc, g[0]).planned_steps
print(json.dumps({"seconds": best, "steps": steps * n, "objective0": float(obj[0])}))
"""

COLD = r"""
import json, time
t0 = time.perf_counter()
import imptune
t1 = time.perf_counter()
imptune.simulate(imptune.paper_scenario(), [238.84, 49.62, 10.66])
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "simulate": t2 - t1}))
"""


def run(src: Path, args: list[str], env: dict[str, str] | None = None) -> dict:
    e = dict(os.environ if env is None else env, PYTHONPATH=str(src))
    out = subprocess.run([sys.executable, "-c", SNIPPET, *args], env=e, capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def cold(src: Path) -> dict:
    with tempfile.TemporaryDirectory(prefix="imptune-cold-") as cache:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True,
                             text=True, check=True).stdout  # fmt: skip
        res = json.loads(out.strip().splitlines()[-1])
        res["wall"] = time.perf_counter() - t
        return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, required=True, help="checkout of the baseline")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n", type=int, default=64, help="gain vectors per evaluate (1 thread)")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds per comparison")
    ap.add_argument("--skip-cold", action="store_true")
    a = ap.parse_args(argv)
    new, old = ROOT / "src", a.baseline.resolve() / "src"
    puma = str(ROOT / "examples" / "puma560-press.toml")
    print("load average before: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    rows = []
    for label, what, extra in (("paper arm (closed form)", "paper", []),
                               ("PUMA 560 (generic RNEA)", "puma", [puma])):  # fmt: skip
        best = {"new": float("inf"), "old": float("inf")}
        objs = {}
        for _ in range(a.rounds):
            for key, src in (("new", new), ("old", old)):
                r = run(src, [what, str(a.n), str(a.repeats), "1", *extra])
                best[key] = min(best[key], r["seconds"] / r["steps"])
                objs[key] = r["objective0"]
        rel = abs(objs["new"] - objs["old"]) / abs(objs["old"])
        rows.append((label, best["new"], best["old"], rel))
    print(f"\n{'1 thread, evaluate of N = ' + str(a.n):34s} {'new':>12s} {'baseline':>12s} "
          f"{'speed-up':>9s} {'objective rel. diff':>20s}")  # fmt: skip
    for label, tn, to, rel in rows:
        print(f"{label:34s} {1e-6 / tn:8.1f} M/s {1e-6 / to:8.1f} M/s {to / tn:8.2f}x "
              f"{rel:20.1e}")  # fmt: skip
    t1 = run(new, ["paper", "1024", str(max(2, a.repeats // 2)), "1"])
    t2 = run(new, ["paper", "1024", str(max(2, a.repeats // 2)), "2"])
    print(f"\nevaluate, paper arm, N = 1024: 2 threads {t2['steps'] / t2['seconds'] / 1e6:.1f} "
          f"M steps/s (wall), 1 thread {t1['steps'] / t1['seconds'] / 1e6:.1f} M/s (CPU): "
          f"{t1['seconds'] / t2['seconds']:.2f}x")  # fmt: skip
    if not a.skip_cold:
        for key, src in (("new", new), ("baseline", old)):
            c = cold(src)
            print(f"cold start, {key}: {c['wall']:.1f} s wall (import {c['import']:.2f} s, "
                  f"first simulate {c['simulate']:.1f} s)")  # fmt: skip
    print("load average after: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
