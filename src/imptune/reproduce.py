"""``imptune reproduce``: the paper's Table 4, force peaks and Figs. 4-6 under our model."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imptune import jsonio
from imptune.runfolder import locked, staged
from imptune.scenario.loader import with_values
from imptune.scenario.schema import Scenario
from imptune.sim.result import SimulationResult
from imptune.sim.rollout import simulate
from imptune.tuning.evaluators import make_evaluator
from imptune.tuning.run import TuningResult, TuningSettings, check_run_folder, tune
from imptune.tuning.tradeoff import position_warnings

#: What the paper reports (Table 4, section 3, conclusions).
PAPER = {
    "initial_gains": (238.84, 49.62, 10.66),
    "initial_objective": 6602.60,
    "optimum_gains": (79.17, 32.41, 6.65),
    "optimum_objective": 3374.35,
    "improvement_percent": 48.9,
    "force_peak_max_n": 54.01,
    "force_peak_min_n": 31.21,
    "iterations": 1000,
}


def compare_force_methods(scenario: Scenario, gains) -> list[dict[str, float | str]]:
    """The eq. 16 feed-forward against the virtual trajectory, same gains and plate.

    The virtual trajectory is also run without integral action (i = 0), the
    setting it is designed for.
    """
    rows = []
    g0 = list(gains)
    cases = [
        ("feedforward", g0),
        ("virtual-trajectory", g0),
        ("virtual-trajectory, i = 0", [g0[0], g0[1], 0.0]),
    ]
    for label, g in cases:
        method = label.split(",")[0]
        sc = with_values(scenario, {"task.force_method": method})
        r = simulate(sc, g)
        m = r.metrics
        rows.append(
            {
                "method": label,
                "objective": r.objective,
                "rms_force_error_n": m["rms_force_error_n"],
                "max_force_error_n": m["max_force_error_n"],
                "force_peak_max_n": m["force_peak_max_n"],
                "force_peak_min_n": m["force_peak_min_n"],
                "rms_position_error_mm": 1000 * m["rms_position_error_m"],
                "max_position_error_mm": 1000 * m["max_position_error_m"],
                "final_contact_force_n": float(r.normal_force[r.force_desired > 0][-1])
                if np.any(r.force_desired > 0)
                else float("nan"),
            }
        )
    return rows


def force_methods_markdown(rows: list[dict[str, float | str]]) -> str:
    keys = [k for k in rows[0] if k != "method"]
    md = ["| method | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for r in rows:
        md.append(f"| {r['method']} | " + " | ".join(f"{r[k]:.2f}" for k in keys) + " |")
    return "\n".join(md)


@dataclass
class Reproduction:
    scenario: Scenario
    initial: SimulationResult
    paper_optimum: SimulationResult
    tuned: TuningResult
    force_methods: list[dict[str, float | str]]

    @property
    def improvement_percent(self) -> float:
        return 100.0 * (1.0 - self.tuned.fun / self.initial.objective)

    @property
    def warnings(self) -> list[str]:
        """Position-for-force trade warnings of our optimum against the initial gains, and
        the singular passes of our optimum and of the paper's."""
        best = self.tuned.best_run
        out = position_warnings(best.metrics, self.initial.metrics, self.scenario)
        out += [f"at our optimum, {w}" for w in best.warnings]
        out += [f"at the paper's optimum, {w}" for w in self.paper_optimum.warnings]
        return out

    def rows(self) -> list[tuple[str, ...]]:
        P = PAPER
        k, b, i = self.tuned.x[:3]
        f = self.initial.objective
        fo = self.paper_optimum.objective
        m_opt, m_ours = self.paper_optimum.metrics, self.tuned.best_run.metrics
        m_init = self.initial.metrics

        def mm(m: dict[str, float], key: str) -> str:
            return f"{1000 * m[key]:.1f}"

        return [
            ("", "k", "b", "i", "paper objective", "our objective"),
            (
                "initial (previous study)",
                *map("{:.2f}".format, P["initial_gains"]),
                f"{P['initial_objective']:.2f}",
                f"{f:.2f}",
            ),
            (
                "paper's Bees Algorithm result",
                *map("{:.2f}".format, P["optimum_gains"]),
                f"{P['optimum_objective']:.2f}",
                f"{fo:.2f}",
            ),
            (
                f"our Bees Algorithm result ({self.tuned.optimize.nit} it.)",
                f"{k:.2f}",
                f"{b:.2f}",
                f"{i:.2f}",
                "-",
                f"{self.tuned.fun:.2f}",
            ),
            (
                "our optimum against the paper's",
                *(f"{100 * (v / p - 1):+.1f} %" for v, p in zip((k, b, i), P["optimum_gains"])),
                "-",
                f"{100 * (self.tuned.fun / P['optimum_objective'] - 1):+.1f} % "
                f"(vs {P['optimum_objective']:.2f}), {100 * (self.tuned.fun / fo - 1):+.1f} % "
                "(vs the paper's optimum here)",
            ),
            (
                "improvement over initial",
                "",
                "",
                "",
                f"{P['improvement_percent']:.1f} %",
                f"{self.improvement_percent:.1f} % (paper's optimum: {100 * (1 - fo / f):.1f} %)",
            ),
            (
                "force peak max [N] (paper optimum / ours)",
                "",
                "",
                "",
                f"{P['force_peak_max_n']:.2f}",
                f"{m_opt['force_peak_max_n']:.2f} / {m_ours['force_peak_max_n']:.2f}",
            ),
            (
                "force peak min [N] (paper optimum / ours)",
                "",
                "",
                "",
                f"{P['force_peak_min_n']:.2f}",
                f"{m_opt['force_peak_min_n']:.2f} / {m_ours['force_peak_min_n']:.2f}",
            ),
            (
                "RMS position error [mm] (initial / paper optimum / ours)",
                "",
                "",
                "",
                "-",
                " / ".join(mm(m, "rms_position_error_m") for m in (m_init, m_opt, m_ours)),
            ),
            (
                "max position error [mm] (initial / paper optimum / ours)",
                "",
                "",
                "",
                "-",
                " / ".join(mm(m, "max_position_error_m") for m in (m_init, m_opt, m_ours)),
            ),
        ]

    def table(self) -> str:
        rows = self.rows()
        widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)) for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def markdown(self) -> str:
        rows = self.rows()
        md = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
        md += ["| " + " | ".join(r) + " |" for r in rows[1:]]
        t = self.tuned
        return "\n".join(
            [
                f"# Reproduction of Erdemir's Table 4 on scenario `{self.scenario.name}`",
                "",
                *md,
                "",
                *(f"**Warning:** {w}\n" for w in self.warnings),
                f"Bees Algorithm: {t.settings.options}, bounds p_min={t.settings.p_min}, "
                f"p_max={t.settings.p_max}, seed {t.settings.seed}; {t.optimize.nfev} "
                f"evaluations in {t.elapsed_s:.1f} s ({t.evaluator}).",
                "",
                "## Fig. 4: convergence of the objective",
                "![convergence](convergence.png)",
                "",
                "## Fig. 5: reaction force of the plate (our optimum)",
                "![force](force.png)",
                "",
                "Under the paper's reported optimum:",
                "![force at the paper's optimum](paper_optimum/force.png)",
                "",
                "## Fig. 6: movement of the end point (our optimum)",
                "![path](path.png)",
                "",
                "Position errors and joint torques: `position_error.png`, `torques.png`.",
                "",
                "## Desired force: eq. 16 feed-forward against the virtual trajectory",
                "",
                f"At the paper's optimum gains {list(PAPER['optimum_gains'])}:",
                "",
                force_methods_markdown(self.force_methods),
                *(f"\nNote: {n}" for n in self.initial.notes),
            ]
        )


def reproduce(
    scenario: Scenario,
    out_dir: str | Path = "out/reproduce",
    iterations: int | None = None,
    seed: int | None = None,
    dask: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    resume: bool = False,
    overwrite: bool = False,
    checkpoint_every: float = 30.0,
) -> Reproduction:
    """Score the paper's gains, run the Bees Algorithm (Table 3), write the report.

    The folder is written as in :func:`imptune.tuning.tune` (checked first,
    locked, every file whole); the report files follow the run.
    """
    if len(scenario.tuning.p_min) != 3:
        raise ValueError(
            "tuning.p_min/p_max: reproduce tunes the paper's scalar k, b, i (3 values); use "
            "imptune optimize for per-axis gains"
        )
    settings = TuningSettings.from_scenario(
        scenario,
        optimizer="bees",
        seed=seed,
        iterations=scenario.tuning.iterations if iterations is None else iterations,
    )
    out = Path(out_dir)
    initial = simulate(scenario, PAPER["initial_gains"])
    paper_opt = simulate(scenario, PAPER["optimum_gains"])
    # every check before the folder is touched, then one lock for the run and the report
    check_run_folder(out, scenario, settings, resume=resume, overwrite=overwrite)
    evaluator = make_evaluator(scenario, dask=dask, workers=workers)
    try:
        with locked(out, "tuning"):
            tuned = tune(
                scenario,
                settings,
                out_dir=out,
                progress=progress,
                resume=resume,
                overwrite=overwrite,
                checkpoint_every=checkpoint_every,
                evaluator=evaluator,
            )
            return _report(scenario, out, initial, paper_opt, tuned)
    finally:
        evaluator.close()


def _report(scenario, out: Path, initial, paper_opt, tuned) -> Reproduction:
    from imptune.plotting import plot_convergence

    rep = Reproduction(
        scenario,
        initial,
        paper_opt,
        tuned,
        compare_force_methods(scenario, PAPER["optimum_gains"]),
    )
    summary = {
        "paper": PAPER,
        "ours": {
            "initial_objective": initial.objective,
            "paper_optimum_objective": paper_opt.objective,
            "bees_gains": tuned.x.tolist(),
            "bees_objective": tuned.fun,
            "improvement_percent": rep.improvement_percent,
            "warnings": rep.warnings,
            "paper_optimum_metrics": paper_opt.metrics,
            "bees_metrics": tuned.best_run.metrics,
            "initial_metrics": initial.metrics,
            "force_methods": rep.force_methods,
        },
    }
    with staged(out) as stage:
        plot_convergence(
            tuned.optimize.history.best_per_iteration,
            stage / "convergence.png",
            reference={"paper's optimum under this model": paper_opt.objective},
            title=f"Convergence of the objective (Bees Algorithm, {scenario.name})",
        )
        paper_opt.save(stage / "paper_optimum")
        initial.save(stage / "paper_initial", figures=False)
        np.savetxt(
            stage / "convergence.csv",
            tuned.optimize.history.best_per_iteration,
            header="best objective after each iteration",
            fmt="%.9g",
        )
        (stage / "reproduction.json").write_text(jsonio.dumps(summary, indent=2))
        # the report last: it is what a reader opens first
        (stage / "report.md").write_text(rep.markdown() + "\n")
    return rep
