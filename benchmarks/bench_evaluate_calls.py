"""Benchmark: wall time of one ``evaluate`` call, the batch an optimizer sends each iteration.

Times ``imptune.sim.rollout.evaluate_prepared`` on the prepared paper scenario
for ``--n`` gain vectors (32: two blocks of 16 lanes) on ``--workers`` threads,
``--calls`` calls in a row, and prints the per-call wall time of each of
``--rounds`` rounds and their minimum. What is beside the kernel (the task
split, the threads) shows as the difference to ``--workers 1`` divided by the
thread count. Measures, never asserts.

Usage::

    python benchmarks/bench_evaluate_calls.py [--n 32] [--workers 2] [--calls 50] [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import imptune
from imptune.sim.plan import prepare
from imptune.sim.rollout import evaluate_prepared


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=32, help="gain vectors per call")
    ap.add_argument("--workers", type=int, default=2, help="threads")
    ap.add_argument("--calls", type=int, default=50, help="calls per round")
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    prepared = prepare(imptune.paper_scenario())
    rng = np.random.default_rng(0)
    gains = rng.uniform([20.0, 5.0, 0.0], [250.0, 50.0, 20.0], (a.n, 3))
    evaluate_prepared([prepared], gains, a.workers)  # compile or load the kernel
    rounds = []
    for _ in range(a.rounds):
        t = time.perf_counter()
        for _ in range(a.calls):
            evaluate_prepared([prepared], gains, a.workers)
        rounds.append((time.perf_counter() - t) / a.calls)
    print(f"paper scenario, N = {a.n}, {a.workers} thread(s): "
          + " ".join(f"{1e3 * r:.2f}" for r in rounds)
          + f" ms a call; minimum {1e3 * min(rounds):.2f} ms")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
