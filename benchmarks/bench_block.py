"""Benchmark: one block of the kernel, per rollout-step, for a scenario.

Times ``imptune.sim.kernel.run_block`` on ``LANES`` gain vectors (the
scenario's gains scaled by 0.5 ... 1.5) and prints process CPU time divided by
``LANES * steps``, the minimum over ``--repeats`` (compile excluded: a block
runs first). Measures, never asserts. To compare two checkouts, run it under
each one's ``PYTHONPATH=<checkout>/src`` in turns (docs/performance.md).

Usage::

    python benchmarks/bench_block.py paper-calibrated [--repeats 9]
    python benchmarks/bench_block.py examples/panda-press.toml
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import imptune
from imptune.scenario import bundled_scenario
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", help="a bundled scenario's name or a TOML file")
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    path = Path(args.scenario)
    scenario = imptune.load_scenario(path) if path.suffix == ".toml" else bundled_scenario(
        args.scenario
    )
    plan = prepare(scenario).plan
    rows = gains_to_axes(np.asarray(scenario.controller.gains, dtype=float))[:1]
    block = np.repeat(rows, Kn.LANES, axis=0) * np.linspace(0.5, 1.5, Kn.LANES)[:, None]
    Kn.run_block(plan, block)
    best = np.inf
    for _ in range(args.repeats):
        t = time.process_time()
        Kn.run_block(plan, block)
        best = min(best, time.process_time() - t)
    steps = plan.task.x_d.shape[0]
    print(f"{args.scenario}: {best / (Kn.LANES * steps) * 1e6:.4f} us per rollout-step "
          f"({Kn.LANES} x {steps} steps, minimum of {args.repeats})")  # fmt: skip


if __name__ == "__main__":
    main()
