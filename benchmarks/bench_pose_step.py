"""Benchmark: the generic 7-DOF kernel step with and without full-pose control, interleaved.

Times one block of ``LANES`` rollouts of ``examples/panda-press.toml``
(``imptune.sim.kernel.run_block``, 3500 steps) in a child process per
configuration and checkout, alternating between this checkout and a
baseline (``--baseline DIR``, a checkout of an earlier commit) so that both
see the same load, and reports process CPU time (``time.process_time``,
one thread) per step of one rollout: the minimum over ``--repeats`` within a
child, the median over ``--rounds``. Measures, never asserts.

Configurations: the example as given (null-space posture control on), and,
in this checkout only (in the baseline too with ``--baseline-configs``), with
``controller.orientation = "fixed"`` and with the joint-limit springs on.

Usage::

    python benchmarks/bench_pose_step.py --baseline /tmp/imptune-base --rounds 3

The first round compiles the kernel of each checkout into its cache (minutes);
the timings exclude it (each child runs a block before timing).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import numpy as np
import imptune
from imptune.scenario import with_values
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare
example, config, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])
sc = imptune.load_scenario(example)
values = {
    "as-given": {},
    "orientation": {"controller.orientation": "fixed", "controller.orientation_stiffness": 50.0,
                    "controller.orientation_damping": 3.0},
    "limits": {"controller.joint_limit_stiffness": 100.0, "controller.joint_limit_damping": 5.0},
}[config]
sc = with_values(sc, values)
plan = prepare(sc).plan
block = np.repeat(gains_to_axes([sc.controller.gains]), Kn.LANES, axis=0)
Kn.run_block(plan, block)
best = float("inf")
for _ in range(repeats):
    t0 = time.process_time()
    Kn.run_block(plan, block)
    best = min(best, time.process_time() - t0)
print(json.dumps(best / (Kn.LANES * plan.task.x_d.shape[0])))
"""


def child(tree: Path, config: str, repeats: int, cache: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree / "src"), "IMPTUNE_CACHE_DIR": cache,
           "NUMBA_NUM_THREADS": "1"}  # fmt: skip
    example = str(tree / "examples" / "panda-press.toml")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, example, config, str(repeats)],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--cache-base",
        default="/tmp/imptune-bench-cache-base",
        help="IMPTUNE_CACHE_DIR of the baseline's children",
    )
    ap.add_argument(
        "--cache-new",
        default="/tmp/imptune-bench-cache-new",
        help="IMPTUNE_CACHE_DIR of this checkout's children",
    )
    ap.add_argument(
        "--baseline-configs",
        default="as-given",
        help="comma-separated configurations run in the baseline too (a baseline from "
        "before full-pose control has 'as-given' only)",
    )
    args = ap.parse_args()
    runs = []
    for config in ("as-given", "orientation", "limits"):
        if config in args.baseline_configs.split(","):
            runs.append((args.baseline, config))
        runs.append((ROOT, config))
    times: dict[tuple[str, str], list[float]] = {}
    for r in range(args.rounds):
        for tree, config in runs:
            cache = args.cache_base if tree == args.baseline else args.cache_new
            t = child(tree, config, args.repeats, cache)
            times.setdefault((str(tree), config), []).append(t)
            print(f"round {r + 1}: {tree} {config}: {t * 1e6:.3f} us/step", flush=True)
    print("\nmedian over rounds (process CPU time per rollout-step, one thread):")
    for (tree, config), ts in times.items():
        label = "baseline" if tree == str(args.baseline) else "this checkout"
        print(f"  {label:<14s} {config:<12s} {statistics.median(ts) * 1e6:8.3f} us")


if __name__ == "__main__":
    main()
