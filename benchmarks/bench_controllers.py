"""Benchmark: every control law on the paper task, with its defaults, and its kernel speed.

Measures (never asserts) and prints:

1. each ``controller.law`` with only the law named (its default gains) on the
   paper scenario: objective, its parts, RMS force error, first force peak,
   RMS position error (the table of docs/controllers.md);
2. kernel speed per law: ``imptune.evaluate`` of 64 gain vectors around the
   defaults on one thread, process CPU time, the best of 3; with
   ``--baseline DIR`` (another checkout's ``src`` parent) the impedance law
   is also run from there, interleaved with this checkout's runs, so both
   see the same load (docs/performance.md).

Usage::

    python benchmarks/bench_controllers.py [--rounds 3] [--baseline /tmp/imptune-main]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAWS = ["impedance", "variable-impedance", "admittance", "hybrid", "force-tracking"]

SCENARIO = r"""
import imptune
from imptune.scenario import scenario_from_dict, scenario_to_dict

def law_scenario(law):
    sc = imptune.paper_scenario()
    if law == "impedance":
        return sc
    d = scenario_to_dict(sc)
    d["controller"] = {"law": law}
    d.pop("tuning")
    return scenario_from_dict(d)
"""

SPEED = (
    SCENARIO
    + r"""
import json, sys, time
import numpy as np
sc = law_scenario(sys.argv[1])
g0 = np.array(sc.controller.gains)
g = g0 * np.random.default_rng(0).uniform(0.8, 1.2, (64, g0.size))
imptune.evaluate(sc, g[:2], workers=1)  # compile or load
best = float("inf")
for _ in range(3):
    t = time.process_time()
    obj = imptune.evaluate(sc, g, workers=1)
    best = min(best, time.process_time() - t)
steps = imptune.simulate(sc, g[0]).planned_steps * len(g)
print(json.dumps({"msteps": steps / best / 1e6, "objective0": float(obj[0])}))
"""
)


def speed(law: str, src: Path | None = None) -> dict:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
        env["IMPTUNE_CACHE_DIR"] = str(src.parent / ".bench-cache")
    out = subprocess.run(
        [sys.executable, "-c", SPEED, law], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def defaults_table() -> None:
    namespace: dict = {}
    exec(SCENARIO, namespace)
    print("| law | objective | position part | force part | RMS force error [N] "
          "| max force [N] | RMS position error [mm] |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|")
    import imptune

    for law in LAWS:
        r = imptune.simulate(namespace["law_scenario"](law))
        m = r.metrics
        flag = " (diverged)" if r.diverged else ""
        print(
            f"| {law}{flag} | {r.objective:.4g} | {m['objective_position']:.3g} | "
            f"{m['objective_force']:.4g} | {m['rms_force_error_n']:.3g} | "
            f"{m['force_peak_max_n']:.4g} | {1e3 * m['rms_position_error_m']:.3g} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="another checkout (its root) for impedance")
    args = ap.parse_args()
    defaults_table()
    print()
    for k in range(args.rounds):
        row = {}
        for law in LAWS:
            if law == "impedance" and args.baseline is not None:
                row["impedance (baseline)"] = speed(law, args.baseline / "src")["msteps"]
            row[law] = speed(law)["msteps"]
        print(f"round {k + 1}: " + ", ".join(f"{n} {v:.1f}" for n, v in row.items()) +
              " M steps/s")  # fmt: skip


if __name__ == "__main__":
    main()
