"""Study: a surface that is not where the task was planned (``surface.true_offset``).

Runs ``examples/polishing-dome.toml`` (and the tilted-plate example) with the real
surface moved along its normal by -4 ... +4 mm and prints the contact
transients beside the position error. The path starts on the planned
surface: a surface that stands proud is touched at once, with the controller
spring already compressed; one that lies lower is reached after the feed-forward
force has accelerated the arm through the gap.

Usage::

    python benchmarks/study_surface_offset.py [--gains 400,60,5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imptune
from imptune.scenario import with_values

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = (
    ("impact_force_peak_n", "impact peak [N]"),
    ("impact_overshoot_pct", "overshoot [%]"),
    ("settling_time_s", "settling [s]"),
    ("contact_losses", "losses"),
    ("chatter_events", "bounces"),
    ("steady_state_force_error_n", "steady error [N]"),
    ("rms_force_error_n", "RMS force error [N]"),
    ("rms_position_error_m", "RMS position error [mm]"),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default=None, help="k,b,i (default: each example's own)")
    args = ap.parse_args()
    for name in ("polishing-dome", "polishing-tilted-plate"):
        base = imptune.load_scenario(ROOT / "examples" / f"{name}.toml")
        gains = None if args.gains is None else [float(v) for v in args.gains.split(",")]
        print(f"\n{name} (gains {gains or list(base.controller.gains)})")
        print("| offset [mm] | " + " | ".join(c[1] for c in COLUMNS) + " |")
        print("|---" * (len(COLUMNS) + 1) + "|")
        for mm in (-4.0, -2.0, 0.0, 2.0, 4.0):
            r = imptune.simulate(with_values(base, {"surface.true_offset": mm / 1000}), gains)
            cells = []
            for key, _ in COLUMNS:
                v = r.metrics[key]
                cells.append(f"{v * 1000:.1f}" if key.endswith("_m") else f"{v:.3g}")
            status = "" if not r.diverged else f" (diverged: {r.status})"
            print(f"| {mm:+.0f}{status} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
