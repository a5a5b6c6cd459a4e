"""The full-pose examples: tuned with ``imptune optimize`` in a small budget, tool kept on target.

examples/panda-wipe.toml (a Panda wiping a table at 10 N, tool vertical) and
examples/ur5-tilted-plate.toml (a UR5 pressing on a 15-degree plate, tool
along its normal), with their task durations cut to keep CI short.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

import imptune
from imptune.cli import main
from imptune.scenario import save_scenario, with_values

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: example, segment durations of the short task [s], orientation tolerance held [rad],
#: drift without orientation control at least [rad]; measured on the short task at the
#: tuned gains: Panda 0.0039 held (0.048 when the posture projector used J_v only), 0.61
#: free; UR5 0.00057 held, 0.69 free
CASES = [
    ("panda-wipe", [0.4, 0.4, 0.4, 0.3], 0.02, 0.3),
    ("ur5-tilted-plate", [0.8, 0.4], 0.002, 0.3),
]


@pytest.mark.parametrize(("name", "durations", "held", "drift"), CASES, ids=[c[0] for c in CASES])
def test_example_is_tuned_by_optimize_and_keeps_the_tool_on_target(
    name, durations, held, drift, tmp_path, capsys
):
    full = imptune.load_scenario(EXAMPLES / f"{name}.toml")
    assert full.controller.orientation == "surface-normal"
    values = {f"task.segments[{i}].duration": d for i, d in enumerate(durations)}
    short = with_values(full, values)
    path = tmp_path / f"{name}.toml"
    save_scenario(short, path)
    out = tmp_path / "run"
    code = main(["optimize", "-s", str(path), "--evals", "12", "--out", str(out), "--no-progress",
                 "--no-figures", "--workers", "1"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    data = json.loads((out / "results.json").read_text())
    assert data["nfev"] == 12
    history = np.load(out / "history.npz")
    assert data["objective"] == pytest.approx(history["f"].min(), rel=1e-12)
    lo, hi = np.array(short.tuning.p_min), np.array(short.tuning.p_max)
    gains = np.array(data["best_gains"])
    assert np.all((gains >= lo) & (gains <= hi))
    # the tuned run, again through the public API: same objective, force held, tool on target
    best = imptune.simulate(short, gains)
    assert best.objective == pytest.approx(data["objective"], rel=1e-12)
    assert not best.diverged
    pressing = best.force_desired > 0
    target = best.force_desired[pressing].max()
    assert np.median(best.normal_force[pressing]) == pytest.approx(target, rel=0.15)
    assert best.metrics["max_orientation_error_rad"] < held
    free = imptune.simulate(with_values(short, {"controller.orientation": "off"}), gains)
    assert free.metrics["max_orientation_error_rad"] > drift
