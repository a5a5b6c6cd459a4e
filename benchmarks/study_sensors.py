"""Study: what sensor delay and noise do to the paper's gains on the calibrated scenario.

Measures (never asserts) and prints one table per gain set: for each
``sensor.pose_delay`` and ``sensor.position_noise`` (one at a time, the other
ideal; and
``sensor.velocity_noise``) the objective (eq. 17), the RMS position error, the RMS force error,
the largest force and the number of contact losses, and whether the run
diverged. The noise record is seeded (``sensor.seed = 0``).

Usage::

    python benchmarks/study_sensors.py [--scenario paper-calibrated]
"""

from __future__ import annotations

import argparse
import sys

import imptune
from imptune.scenario import with_values
from imptune.scenario.loader import as_scenario

GAINS = {
    "paper's initial": (238.84, 49.62, 10.66),
    "paper's optimum": (79.17, 32.41, 6.65),
    "stiff (10x the initial)": (2388.4, 496.2, 106.6),
}
DELAYS_MS = (0, 1, 2, 5, 10, 20, 40)
NOISE_MM = (0.01, 0.1, 1.0)
VELOCITY_NOISE = (0.001, 0.01, 0.1)  # [m/s]


def row(label: str, scenario, gains) -> str:
    r = imptune.simulate(scenario, gains)
    m = r.metrics
    state = r.status if r.diverged else "ok"
    return (
        f"| {label} | {r.objective:.2f} | {1e3 * m['rms_position_error_m']:.2f} | "
        f"{m['rms_force_error_n']:.2f} | {m['force_peak_max_n']:.2f} | "
        f"{m['contact_losses']:.0f} | {state} |"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper-calibrated")
    a = ap.parse_args(argv)
    base = as_scenario(a.scenario)
    dt = base.simulation.dt
    for name, gains in GAINS.items():
        print(f"\n{a.scenario}, {name} gains {gains}")
        print("| sensor | objective | RMS position error [mm] | RMS force error [N] | "
              "force peak [N] | contact losses | run |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        for ms in DELAYS_MS:
            delay = round(ms * 1e-3 / dt) * dt
            sc = with_values(base, {"sensor.pose_delay": delay})
            print(row(f"pose delay {1e3 * delay:g} ms", sc, gains))
        for mm in NOISE_MM:
            sc = with_values(base, {"sensor.position_noise": mm * 1e-3})
            print(row(f"position noise {mm:g} mm", sc, gains))
        for v in VELOCITY_NOISE:
            sc = with_values(base, {"sensor.velocity_noise": v})
            print(row(f"velocity noise {v:g} m/s", sc, gains))
    return 0


if __name__ == "__main__":
    sys.exit(main())
