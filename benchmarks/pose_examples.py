"""The full-pose examples tuned, and their figures for docs/robots.md.

For ``examples/panda-wipe.toml`` and ``examples/ur5-tilted-plate.toml``:
``imptune optimize`` with ``--evals`` evaluations (the scenario's Bees
Algorithm and bounds, seed 0), then the tuned gains simulated with the
orientation control as in the file and with ``controller.orientation = "off"``.
Prints one table row per run and writes ``docs/figures/pose-<example>.png``
(normal force and the tool's angle from its target against time, both runs).

Usage::

    python benchmarks/pose_examples.py [--evals 60] [--out out/pose-examples]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import imptune
from imptune.cli import main as cli
from imptune.scenario import with_values
from imptune.sim.orientation import orientation_errors
from imptune.sim.plan import prepare

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("panda-wipe", "ur5-tilted-plate")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--evals", type=int, default=60)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "pose-examples")
    ap.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    args = ap.parse_args()
    print("| example | orientation | gains k, b, i | objective | force median / peaks [N] "
          "| max / RMS angle from target [rad] | max position error [mm] |")  # fmt: skip
    print("|---|---|---|---:|---|---|---:|")
    for name in NAMES:
        path = ROOT / "examples" / f"{name}.toml"
        run = args.out / name
        cli(["optimize", "-s", str(path), "--evals", str(args.evals), "--out", str(run),
             "--overwrite", "--no-progress", "--no-figures", "--workers", "1"])  # fmt: skip
        gains = json.loads((run / "results.json").read_text())["best_gains"]
        scenario = imptune.load_scenario(path)
        fig, (ax_f, ax_r) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        target = prepare(scenario).orientation_target  # the file's target, for both runs
        for mode in (scenario.controller.orientation, "off"):
            sc = with_values(scenario, {"controller.orientation": mode})
            r = imptune.simulate(sc, gains)
            m = r.metrics
            angle = orientation_errors(prepare(sc).robot, r.q, target)
            pressing = r.force_desired > 0
            print(
                f"| {name} | {mode} | {', '.join(f'{g:.4g}' for g in gains)} | "
                f"{r.objective:.4g} | {np.median(r.normal_force[pressing]):.2f} / "
                f"{m['force_peak_max_n']:.2f}, {m['force_peak_min_n']:.2f} | "
                f"{angle.max():.4f} / {np.sqrt(np.mean(angle**2)):.4f} | "
                f"{m['max_position_error_m'] * 1e3:.2f} |"
            )
            ax_f.plot(r.t, r.normal_force, label=f"orientation {mode}")
            ax_r.plot(r.t, angle, label=f"orientation {mode}")
        ax_f.plot(r.t, r.force_desired, "k--", lw=0.8, label="desired")
        ax_f.set_ylabel("normal force [N]")
        ax_f.legend(fontsize=8)
        ax_r.set_ylabel("tool angle from target [rad]")
        ax_r.set_xlabel("t [s]")
        ax_r.set_yscale("log")
        ax_r.set_ylim(1e-4, 5.0)
        ax_f.set_title(f"{name}: tuned gains ({args.evals} evaluations)")
        fig.tight_layout()
        args.figures.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figures / f"pose-{name}.png", dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main()
