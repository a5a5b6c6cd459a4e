"""Agreement of our robot models with Pinocchio built from the same description files.

Prints, for each preset from a file and each test file, the largest
difference over random states (relative to max(1, |Pinocchio's value|)) of
the tool point, its orientation, the 6-D Jacobian, the mass matrix, bias
forces, gravity, inverse and forward dynamics. The same check, with its
tolerance 1e-9, is ``tests/test_robot_files.py``.

Usage::

    python benchmarks/robot_agreement.py [--states 200]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import imptune
from imptune.robot.description import (
    DESCRIPTION_PRESETS,
    build_pinocchio_model,
    example_robot_data_path,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_robot_files import TOOL, agreement  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--states", type=int, default=200)
    args = ap.parse_args()
    cases = []
    for name, (relative, base, tip) in sorted(DESCRIPTION_PRESETS.items()):
        file = example_robot_data_path(relative)
        cases.append((f"preset {name}", file, base, tip))
    data = ROOT / "tests" / "data" / "robots"
    cases.append(("branchy.urdf", data / "branchy.urdf", "base_link", "tcp"))
    cases.append(("arm3.xml (MJCF)", data / "arm3.xml", "base", "flange"))
    keys = None
    for label, file, base, tip in cases:
        robot = imptune.load_robot(file, base=base, tip=tip, tool=TOOL)
        worst = agreement(robot, build_pinocchio_model(file), base, tip, n_states=args.states)
        if keys is None:
            keys = list(worst)
            print(f"{'model':<18s}" + "".join(f"{k:>18s}" for k in keys))
        print(f"{label:<18s}" + "".join(f"{worst[k]:18.1e}" for k in keys))


if __name__ == "__main__":
    main()
