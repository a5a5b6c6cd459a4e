"""Benchmark: K worlds by N gains in one ``evaluate_worlds`` call against K ``evaluate`` calls.

Measures (never asserts) wall time, the minimum over interleaved repeats, on
the worlds of ``paper-robust`` (its controller planning, each world's plant):

* ``loop``: ``for world: evaluate(world, gains)`` on ``--workers`` threads,
  the plans prepared beforehand (so both sides run the same rollouts);
* ``batched``: one ``evaluate_prepared(plans, gains)`` call, every
  (world, block of 16) task in one thread pool.

With N <= 16 a per-world call has one block, so its second thread idles; the
batched call keeps both busy. Compile time is spent in a warm-up before timing.

Usage::

    python benchmarks/bench_worlds.py [--n 16] [--repeats 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import imptune
from imptune.sim.rollout import evaluate_prepared
from imptune.tuning.robust import world_set


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-robust")
    p.add_argument("--n", type=int, nargs="+", default=[16, 64])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    sc = imptune.bundled_scenario(args.scenario)
    ws = world_set(sc)
    plans = ws.plans[: ws.n_sampled]
    rng = np.random.default_rng(0)
    evaluate_prepared(plans[:1], [sc.controller.gains], 1)  # compile / load the kernel
    for n in args.n:
        G = rng.uniform(sc.tuning.p_min, sc.tuning.p_max, size=(n, len(sc.tuning.p_min)))
        best = {"loop": np.inf, "batched": np.inf}
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            loop = np.array([evaluate_prepared([pl], G, args.workers)[0][0] for pl in plans])
            best["loop"] = min(best["loop"], time.perf_counter() - t0)
            t0 = time.perf_counter()
            batched = evaluate_prepared(plans, G, args.workers)[0]
            best["batched"] = min(best["batched"], time.perf_counter() - t0)
        same = np.array_equal(loop, batched)
        print(
            f"K = {len(plans)} worlds x N = {n} gains, {args.workers} threads: "
            f"loop {best['loop']:.2f} s, batched {best['batched']:.2f} s, "
            f"ratio {best['loop'] / best['batched']:.2f}; identical: {same}"
        )


if __name__ == "__main__":
    main()
