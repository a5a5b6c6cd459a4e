"""Nominal versus robust gains on held-out plates (docs/robust-tuning.md).

Tunes the gains of ``paper-robust`` twice with the same optimizer, seed and
budget: once for the nominal plate only (the scenario without its
``[uncertainty]`` table) and once for the range (CVaR of eq. 17 over its K
sampled worlds, every limit in every world). Both answers, and the paper's
initial gains, are then simulated on held-out plates that no tuning saw: 10
log-spaced stiffnesses across the range, two outside it, and the range's
damping extremes. Prints a markdown table, writes the numbers as JSON and the
figure as PNG.

    python benchmarks/robust_study.py --evals 320 --out out/robust-study \
        --figure docs/figures/robust-heldout.png

Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import imptune
from imptune.scenario import with_values
from imptune.tuning import TuningSettings, tune
from imptune.tuning.constraints import constraint_report, constraints_of

COLUMNS = ("objective", "rms_force_error_n", "rms_position_error_m", "force_peak_max_n",
           "loss_of_contact_s")  # fmt: skip


def held_out_plates(scenario: imptune.Scenario) -> list[dict[str, float]]:
    """Plates not used in tuning: a log grid across the stiffness range and beyond."""
    u = scenario.uncertainty
    lo, hi = u.plate.stiffness.parameters
    c_nom = scenario.plate.damping_value
    grid = np.geomspace(lo, hi, 10) * 1.07  # off the range's ends and the sampled worlds
    grid[-1] = hi  # the stiffest plate of the range itself
    plates = [{"plate.stiffness": float(k), "plate.damping": c_nom} for k in grid]
    plates += [{"plate.stiffness": lo / 3, "plate.damping": c_nom}]  # softer than the range
    plates += [{"plate.stiffness": hi * 3, "plate.damping": c_nom}]  # stiffer than the range
    if u.plate.damping is not None:  # the damping's ends, at held-out stiffnesses (not corners)
        c_lo, c_hi = u.plate.damping.parameters
        plates += [{"plate.stiffness": float(k), "plate.damping": c} for k in (grid[0], grid[-2])
                   for c in (c_lo, c_hi)]  # fmt: skip
    return plates


def score(nominal: imptune.Scenario, gains, plate: dict[str, float]) -> dict:
    run = imptune.simulate(with_values(nominal, plate), gains)
    rows = constraint_report(constraints_of(nominal), run.metrics, run.objective, run.diverged)
    out = {"objective": run.objective, "diverged": run.diverged}
    out.update({k: run.metrics.get(k, float("nan")) for k in COLUMNS[1:]})
    out["feasible"] = all(r["satisfied"] for r in rows)
    out["limits_missed"] = [r["metric"] for r in rows if not r["satisfied"]]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-robust")
    p.add_argument("--evals", type=int, default=320, help="evaluations per tuning run")
    p.add_argument("--optimizer", default=None, help="default: the scenario's")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--samples", type=int, default=None, help="override uncertainty.samples")
    p.add_argument("--no-corners", action="store_true", help="set uncertainty.corners = false")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="out/robust-study")
    p.add_argument("--figure", default=None, help="PNG to write (e.g. docs/figures/...)")
    args = p.parse_args()

    robust = imptune.bundled_scenario(args.scenario)
    if args.samples is not None:
        robust = with_values(robust, {"uncertainty.samples": args.samples})
    if args.no_corners:
        robust = with_values(robust, {"uncertainty.corners": False})
    nominal = robust.model_copy(update={"uncertainty": None})
    answers: dict[str, dict] = {"paper initial": {"x": list(robust.controller.gains)}}
    for label, sc in (("nominal-tuned", nominal), ("robust-tuned", robust)):
        s = TuningSettings.from_scenario(sc, optimizer=args.optimizer, seed=args.seed,
                                         evals=args.evals)  # fmt: skip
        t0 = time.perf_counter()
        r = tune(sc, s, progress=False, figures=False, workers=args.workers)
        answers[label] = {
            "x": r.x.tolist(), "fun": r.fun, "feasible": r.feasible, "nfev": r.optimize.nfev,
            "elapsed_s": time.perf_counter() - t0, "optimizer": s.optimizer,
            "robust": None if r.robust is None else {
                k: r.robust[k] for k in ("objective", "spread", "feasible", "feasible_worlds")
            },
        }  # fmt: skip
        print(f"{label}: gains {np.round(r.x, 3).tolist()}, objective {r.fun:.6g}, "
              f"feasible {r.feasible}, {r.optimize.nfev} evaluations, "
              f"{answers[label]['elapsed_s']:.1f} s", flush=True)  # fmt: skip

    plates = held_out_plates(robust)
    table = {label: [score(nominal, a["x"], pl) for pl in plates] for label, a in answers.items()}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robust-study.json").write_text(
        json.dumps({"answers": answers, "plates": plates, "held_out": table}, indent=1)
    )

    print(
        "\n| plate k [N/m] | c [N s/m] | gains | objective | RMS force error [N] | "
        "RMS position error [mm] | force peak [N] | loss of contact [s] | limits |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for i, pl in enumerate(plates):
        for label in answers:
            r = table[label][i]
            verdict = "met" if r["feasible"] else "missed: " + ", ".join(r["limits_missed"])
            print(f"| {pl['plate.stiffness']:.4g} | {pl['plate.damping']:.0f} | {label} | "
                  f"{r['objective']:.5g} | {r['rms_force_error_n']:.2f} | "
                  f"{1000 * r['rms_position_error_m']:.1f} | {r['force_peak_max_n']:.1f} | "
                  f"{r['loss_of_contact_s']:.3f} | {verdict} |")  # fmt: skip
    for label in answers:
        ok = sum(r["feasible"] for r in table[label])
        inside = [r for pl, r in zip(plates, table[label], strict=True) if _inside(robust, pl)]
        met_inside = sum(r["feasible"] for r in inside)
        print(f"{label}: limits met on {ok} of {len(plates)} held-out plates "
              f"({met_inside} of {len(inside)} inside the range)")  # fmt: skip
    if args.figure:
        plot(robust, plates, table, Path(args.figure))
        print(f"wrote {args.figure}")


def _inside(scenario, plate) -> bool:
    lo, hi = scenario.uncertainty.plate.stiffness.parameters
    return lo <= plate["plate.stiffness"] <= hi * (1 + 1e-12)


def plot(robust, plates, table, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c_nom = robust.plate.damping_value
    idx = [i for i, pl in enumerate(plates) if pl["plate.damping"] == c_nom]
    idx.sort(key=lambda i: plates[i]["plate.stiffness"])
    k = np.array([plates[i]["plate.stiffness"] for i in idx])
    limits = {c.metric: c.max for c in constraints_of(robust)}
    panels = [("objective", "eq. 17 objective", 1.0),
              ("rms_position_error_m", "RMS position error [mm]", 1000.0),
              ("rms_force_error_n", "RMS force error [N]", 1.0),
              ("force_peak_max_n", "force peak [N]", 1.0)]  # fmt: skip
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    lo, hi = robust.uncertainty.plate.stiffness.parameters
    for ax, (key, title, unit) in zip(axes.ravel(), panels, strict=True):
        ax.axvspan(lo, hi, color="0.92", label="tuning range")
        for label, style in (("paper initial", ":"), ("nominal-tuned", "--"),
                             ("robust-tuned", "-")):  # fmt: skip
            v = np.array([table[label][i][key] for i in idx]) * unit
            ax.plot(k, v, style, marker="o", ms=3, label=label)
        if limits.get(key) is not None:
            ax.axhline(limits[key] * unit, color="r", lw=0.8, label="limit")
        ax.axvline(robust.plate.stiffness, color="k", lw=0.6, ls="-.", label="nominal plate")
        ax.set_xscale("log")
        ax.set_title(title)
        if key == "objective":
            ax.set_yscale("log")
    for ax in axes[1]:
        ax.set_xlabel(f"held-out plate stiffness [N/m] (damping {c_nom:g} N s/m)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{robust.name}: nominal versus robust gains on held-out plates")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
