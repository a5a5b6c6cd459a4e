"""Benchmark: the time an ``optimize`` run spends outside the kernel.

The optimizer loop of :func:`imptune.tuning.tune` runs against a trivially
cheap evaluator (a quadratic bowl over the gains, microseconds per batch), so
what remains is the run's own bookkeeping: optimizer, callback, progress bar,
checkpoints, and at the end the best run's simulation, ``results.json``, the
history, the CSV time series and the figures. The best run is simulated on the
real scenario (by default the paper's 14 s task), so the files at the end have
their real size.

Printed (no assertions): wall time of the loop minus the evaluator's own time,
and the time of each final step, for ``--iterations`` Bees Algorithm
iterations (Table 3: 10 + 32 per iteration evaluations).

Usage::

    python benchmarks/bench_run_overhead.py [--iterations 1000] [--scenario paper] [--no-figures]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import imptune
import imptune.tuning.run as run_module
from imptune.tuning import TuningSettings, tune


class BowlEvaluator:
    """A cheap stand-in for the simulator: a quadratic bowl, timed."""

    description = "quadratic bowl (benchmark)"

    def __init__(self, centre) -> None:
        self.centre = np.asarray(centre, dtype=float)
        self.seconds = 0.0
        self.calls = 0

    def __call__(self, X):
        t0 = time.perf_counter()
        f = np.sum((np.asarray(X) - self.centre) ** 2, axis=1) + 3000.0
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return f

    def close(self) -> None:
        pass


def _timed(name: str, timings: dict[str, float], fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0

    return wrapper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()

    scenario = imptune.scenario.as_scenario(args.scenario)
    imptune.simulate(scenario)  # compile and warm caches outside the measurement
    bowl = BowlEvaluator([79.17, 32.41, 6.65])
    run_module.make_evaluator = lambda *a, **k: bowl
    timings: dict[str, float] = {}
    run_module.simulate = _timed("simulate best run", timings, run_module.simulate)
    settings = TuningSettings.from_scenario(scenario, iterations=args.iterations, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        t0 = time.perf_counter()
        r = tune(scenario, settings, out_dir=out, progress=True, figures=not args.no_figures)
        total = time.perf_counter() - t0
        sizes = {
            p.name: p.stat().st_size
            for p in sorted(out.iterdir())
            if p.is_file() and not p.name.startswith(".")
        }
    loop = r.elapsed_s
    print(
        f"\n{args.iterations} iterations, {r.optimize.nfev} evaluations, scenario {scenario.name}"
    )
    print(f"evaluator (bowl) time            {bowl.seconds:8.3f} s")
    print(f"loop without evaluator           {loop - bowl.seconds:8.3f} s")
    print(f"simulate best run (kernel)       {timings['simulate best run']:8.3f} s")
    final = total - loop - timings["simulate best run"]
    print(f"final writes (results, figures)  {final:8.3f} s")
    outside = total - bowl.seconds - timings["simulate best run"]
    print(f"non-kernel total                 {outside:8.3f} s")
    print("files: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sizes.items()))


if __name__ == "__main__":
    main()
