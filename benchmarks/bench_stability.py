"""Study: the stability certificate on the calibrated paper scenario (docs/stability.md).

Printed (no assertions):

1. the certificate of four gain sets (the paper's initial and optimum gains,
   the constrained and the unconstrained optimum of docs/tuning.md), with the
   time of the reference and of the kernel backend;
2. the simulation check on a static 50 N press at the paper's point 1 and
   point 4: plate stiffness at 0.9 ... 1.1 times the predicted limit, the
   largest step-to-step force change over the last quarter of the press and
   the time off the plate;
3. the same on the whole paper task (the limit is a frozen-time one: the arm
   passes through the weakest pose at the end of leg 3 in a few steps);
4. the limit against the time step and the integrator;
5. the cost per candidate of the constraint metrics against the simulation.

Usage::

    python benchmarks/bench_stability.py
"""

from __future__ import annotations

import time

import numpy as np

import imptune
from imptune.scenario import with_values
from imptune.sim.stability import stability
from imptune.tuning.evaluators import evaluate_metrics

GAINS = {
    "initial (paper)": (238.84, 49.62, 10.66),
    "paper's optimum": (79.17, 32.41, 6.65),
    "constrained optimum": (170.59, 29.74, 0.0),
    "unconstrained optimum": (2.05, 5.74, 2.34),
}
FACTORS = (0.9, 0.95, 0.98, 1.02, 1.05, 1.1)


def press(base, point, **changes):
    sc = with_values(
        base,
        {
            "task.waypoints": [point, point],
            "task.segments": [{"duration": 1.5, "contact": True, "force": 50.0}],
        },
    )
    return with_values(sc, changes) if changes else sc


def late_alternation(r) -> float:
    f = r.normal_force
    return float(np.abs(np.diff(f[3 * len(f) // 4 :])).max())


def main() -> None:
    base = imptune.bundled_scenario("paper-calibrated")
    stability(base, check_steps=False, backend="kernel")  # compile the kernel first

    print("1. certificates on paper-calibrated (5 points per contact leg)")
    print("| gains | rho | stability_margin | dominant mode wn [rad/s], zeta | k_max [N/m] "
          "| ratio | at t [s] | reference [s] | kernel [s] |")  # fmt: skip
    for name, g in GAINS.items():
        t0 = time.perf_counter()
        c = stability(base, g)
        t_ref = time.perf_counter() - t0
        t0 = time.perf_counter()
        fast = stability(base, g, backend="kernel")
        t_kernel = time.perf_counter() - t0
        worst = max(c.points, key=lambda p: p.spectral_radius)
        limit = min(c.points, key=lambda p: p.max_stable_stiffness)
        d = worst.dominant
        agree = abs(fast.spectral_radius - c.spectral_radius)
        print(
            f"| {name} {g} | {c.spectral_radius:.7f} | {c.stability_margin:.3g} | "
            f"{d.wn:.4g}, {d.zeta:.3g} | {c.max_stable_plate_stiffness:.4g} | "
            f"{c.stable_stiffness_ratio:.4g} | {limit.point.t:.3f} | {t_ref:.2f} | "
            f"{t_kernel:.2f} (rho differs by {agree:.1e}) |"
        )

    print("\n2. static 50 N press, initial gains: simulated at factor x predicted k_max")
    for point in ([0.3, 1.3, 0.25], [1.3, 1.3, 0.25]):
        sc = press(base, point)
        c = stability(sc)
        k_max = c.max_stable_plate_stiffness
        below, above = min(c.points, key=lambda p: p.max_stable_stiffness).limit_check
        print(f"press at {point}: k_max = {k_max:.5g} N/m (rho just below {below:.9f}, "
              f"just above {above:.9f})")  # fmt: skip
        for f in FACTORS:
            r = imptune.simulate(press(base, point, **{"plate.stiffness": f * k_max}))
            print(
                f"  {f:4.2f} x: status {r.status}, late |df| max {late_alternation(r):.3g} N, "
                f"off the plate {r.metrics['loss_of_contact_s']:.3f} s"
            )

    print("\n3. the whole paper task, initial gains")
    c = stability(base, backend="kernel")
    k_max = c.max_stable_plate_stiffness
    print(f"k_max = {k_max:.5g} N/m")
    for f in (*FACTORS, 1.2, 1.5):
        r = imptune.simulate(with_values(base, {"plate.stiffness": f * k_max}))
        alt = np.abs(np.diff(r.normal_force))
        legs = []
        for j in range(3):  # each contact leg after its first 0.5 s
            a, b = int((j * 5.10939 + 0.5) / 1e-3), int((j + 1) * 5.10939 / 1e-3)
            legs.append(f"{alt[a:b].max():.3g}")
        print(f"  {f:4.2f} x: status {r.status}, |df| max per leg {', '.join(legs)} N, "
              f"off the plate {r.metrics['loss_of_contact_s']:.3f} s")  # fmt: skip

    print("\n4. the limit against the time step and the integrator (initial gains)")
    for integrator, dt in (("semi-implicit-euler", 5e-4), ("semi-implicit-euler", 1e-3),
                           ("semi-implicit-euler", 2e-3), ("rk4", 1e-3)):  # fmt: skip
        sc = with_values(base, {"simulation.integrator": integrator, "simulation.dt": dt})
        t0 = time.perf_counter()
        c = stability(sc, backend="kernel", check_steps=False)
        print(f"  {integrator}, dt = {dt * 1e3:g} ms: k_max = {c.max_stable_plate_stiffness:.4g} "
              f"N/m ({time.perf_counter() - t0:.2f} s)")  # fmt: skip

    print("\n5. cost per candidate of evaluate_metrics (1 thread, 16 candidates)")
    X = np.random.default_rng(0).uniform([100, 20, 0], [250, 50, 20], (16, 3))
    for limits in (
        [],
        [{"metric": "stability_margin", "min": 0.0}],
        [{"metric": "stable_stiffness_ratio", "min": 10.0}],
    ):
        sc = with_values(base, {"objective.constraints": limits})
        evaluate_metrics(sc, X[:1], workers=1)
        t0 = time.perf_counter()
        evaluate_metrics(sc, X, workers=1)
        names = [c["metric"] for c in limits] or ["simulation metrics only"]
        print(f"  {', '.join(names)}: {(time.perf_counter() - t0) / 16 * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
