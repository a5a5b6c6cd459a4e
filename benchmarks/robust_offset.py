"""Force peaks when the plate is not where the controller believes (docs/robust-tuning.md).

    python benchmarks/robust_offset.py

Measures; asserts nothing.
"""

import imptune
from imptune.scenario.uncertainty import apply_world
from imptune.sim import prepare_world
from imptune.sim.plan import gains_to_axes
from imptune.sim.rollout import simulate_prepared

sc = imptune.bundled_scenario("paper-robust").model_copy(update={"uncertainty": None})
for k in (11972.3, 1e6):
    for off in (-1e-3, -2e-4, 0.0, 2e-4, 1e-3):
        w = apply_world(sc, {"plate.stiffness": k, "plate.offset": off})
        row = []
        for g in ([238.84, 49.62, 10.66], [204.224, 37.113, 2.339]):
            r = simulate_prepared(prepare_world(sc, w), gains_to_axes(g)[0])
            m = r.metrics
            row.append(f"{m['force_peak_max_n']:.0f} N, {m['rms_position_error_m'] * 1e3:.1f} mm")
        print(f"| {k:.6g} | {off * 1e3:+.1f} | " + " | ".join(row) + " |")
