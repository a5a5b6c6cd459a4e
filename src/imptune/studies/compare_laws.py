"""``imptune compare --laws``: control laws side by side, each tuned with the same budget.

Every law is tuned on the same scenario (its task, surface, sensor and
objective) by the same optimizer with the same seeds 0..N-1 and the same
evaluation budget, in its own gain box (docs/controllers.md). Each run's
answer is its best point that passes the safety screen
(:func:`imptune.safety.select`, the walk of the search's best points); the
laws are ranked by how many of their runs found a screened point, then by
the median objective. The table gives the spread over seeds and the best
run's contact metrics, the figure overlays the best runs' normal forces, and
the same warnings as ``compare --optimizers`` follow it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imptune import controllers
from imptune.infra import jsonio
from imptune.infra.errors import InputError
from imptune.infra.runfolder import locked, staged
from imptune.optim import available_optimizers, minimize
from imptune.safety import ScreenReport, screen, screened_best
from imptune.scenario import scenario_from_dict, scenario_to_dict
from imptune.scenario.schema import Scenario
from imptune.sim.result import SimulationResult
from imptune.sim.rollout import simulate
from imptune.tuning.evaluators import check_workers, make_evaluator

#: the metrics of each law's best run the table shows
SHOWN = (
    ("rms_force_error_n", "RMS force error [N]", 1.0),
    ("force_peak_max_n", "max force in contact segments [N]", 1.0),
    ("rms_position_error_m", "RMS position error [mm]", 1000.0),
)


def law_scenario(scenario: Scenario, law: str) -> Scenario:
    """``scenario`` under ``law``: its own gains and box, the law's defaults for another law."""
    controllers.law(law)  # an unknown name is refused with the choices
    if scenario.controller.law == law:
        return scenario
    d = scenario_to_dict(scenario)
    d["controller"] = {k: v for k, v in d["controller"].items() if k != "gains"} | {"law": law}
    d["tuning"] = {k: v for k, v in d["tuning"].items() if k not in ("p_min", "p_max")}
    if law == "impedance":  # the impedance law's defaults are the schema's
        d["controller"]["gains"] = list(controllers.impedance.DEFAULT_GAINS)
        d["tuning"]["p_min"] = list(controllers.impedance.DEFAULT_P_MIN)
        d["tuning"]["p_max"] = list(controllers.impedance.DEFAULT_P_MAX)
    return scenario_from_dict(d, f"controller.law = {law!r}")


@dataclass
class LawTable:
    optimizer: str
    evals: int
    seeds: int
    best: dict[str, list[float]] = field(default_factory=dict)
    gains: dict[str, list[list[float]]] = field(default_factory=dict)
    names: dict[str, tuple[str, ...]] = field(default_factory=dict)
    seconds: dict[str, list[float]] = field(default_factory=dict)
    #: whether each run's best gains meet the scenario's [[objective.constraints]]
    feasible: dict[str, list[bool]] = field(default_factory=dict)
    constrained: bool = False
    #: the best run of each law (over the seeds; feasible first)
    runs: dict[str, SimulationResult] = field(default_factory=dict)
    #: the safety screen of each law's best run
    screens: dict[str, ScreenReport] = field(default_factory=dict)
    #: the run at the scenario's own gains, the reference of the warnings
    start_metrics: dict[str, float] | None = None
    scenario: Scenario | None = None

    def order(self) -> list[str]:
        """Laws best first: most runs that pass the screen and limits, then fewest checks
        failed by the law's best run, then median best."""

        def failed(n: str) -> int:
            rep = self.screens.get(n)
            return 0 if rep is None else len(rep.failed)

        return sorted(
            self.best,
            key=lambda n: (-sum(self.feasible[n]), failed(n), float(np.median(self.best[n]))),
        )

    def warnings(self) -> list[str]:
        """Each law's best run: screen failures, position trade and singular passes."""
        from imptune.sim.metrics import singularity_warnings
        from imptune.tuning.tradeoff import position_warnings

        out = []
        for law in self.order():
            run = self.runs[law]
            rep = self.screens.get(law)
            if rep is not None and not rep.passed:
                out.append(
                    f"{law}: NO RUN FOUND GAINS THAT PASS THE SAFETY SCREEN; its best run "
                    f"is not safe to try: {rep.why()}"
                )
            sc = self.scenario if self.scenario is not None else run.scenario
            out += [f"{law}: {w}" for w in position_warnings(run.metrics, self.start_metrics, sc)]
            out += [f"{law}: {w}" for w in singularity_warnings(run.metrics, run.robot_model)]
        return out

    def markdown(self) -> str:
        head = ["law", "median best", "IQR", "min", "max"] + [h for _, h, _ in SHOWN]
        head += ["max force anywhere [N]"]  # impacts on free legs count nowhere else
        head += ["screened runs", "safety screen of the best run"]
        md = [
            f"Each law tuned by {self.optimizer}, {self.evals} evaluations, seeds "
            f"0..{self.seeds - 1} (objective: the scenario's eq. 17); metrics of each law's "
            "best run.",
            "",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
        ]
        for law in self.order():
            b = np.array(self.best[law])
            q1, q3 = np.percentile(b, [25, 75])
            m = self.runs[law].metrics
            cells = [law, f"{np.median(b):.4g}", f"{q1:.4g} - {q3:.4g}", f"{b.min():.4g}"]
            cells += [f"{b.max():.4g}"] + [f"{scale * m[key]:.3g}" for key, _, scale in SHOWN]
            cells.append(f"{float(np.max(self.runs[law].normal_force, initial=0.0)):.4g}")
            cells.append(f"{sum(self.feasible[law])} of {len(b)}")
            rep = self.screens.get(law)
            cells.append("not screened" if rep is None else rep.verdict)
            md.append("| " + " | ".join(cells) + " |")
        md.append("")
        for law in self.best:
            k = self.best_seed(law)
            values = ", ".join(
                f"{n} = {v:.4g}" for n, v in zip(self.names[law], self.gains[law][k], strict=True)
            )
            md.append(f"- {law}: best gains {values}")
        md += [f"\n**Warning:** {w}" for w in self.warnings()]
        return "\n".join(md)

    def best_seed(self, law: str) -> int:
        """The seed whose run is best by Deb's rules (screened and feasible first)."""
        b = np.array(self.best[law])
        ok = np.array(self.feasible[law], dtype=bool)
        if ok.any():
            return int(np.flatnonzero(ok)[np.argmin(b[ok])])
        return int(np.argmin(b))

    def payload(self) -> dict:
        return {
            "optimizer": self.optimizer,
            "evals": self.evals,
            "seeds": self.seeds,
            "best": self.best,
            "gains": self.gains,
            "gain_names": {k: list(v) for k, v in self.names.items()},
            "seconds": self.seconds,
            # each run's answer passed the safety screen and the scenario's limits
            "feasible": self.feasible,
            "ranking": self.order(),
            "metrics_of_best": {law: r.metrics for law, r in self.runs.items()},
            "screen_of_best": {law: rep.to_dict() for law, rep in self.screens.items()},
            "warnings": self.warnings(),
        }


def compare_laws(
    scenario: Scenario,
    laws: list[str],
    optimizer: str | None = None,
    seeds: int = 5,
    evals: int = 640,
    out_dir: str | Path | None = "out/compare-laws",
    workers: int | None = None,
    progress: bool = True,
) -> LawTable:
    """Tune each of ``laws`` on ``scenario`` with ``optimizer`` (default: the scenario's).

    Writes ``compare-laws.json``, ``compare-laws.md`` and ``forces.png`` (the best
    run of each law, normal force against time) to ``out_dir``.
    """
    if not laws:
        raise InputError("laws", f"none given; known: {', '.join(controllers.names())}")
    unknown = [n for n in laws if n not in controllers.LAWS]
    if unknown:
        raise InputError("laws", f"unknown {unknown}; known: {', '.join(controllers.names())}")
    if len(set(laws)) != len(laws):
        raise InputError("laws", f"a law is given twice in {laws}")
    name = optimizer or scenario.tuning.optimizer
    if name not in available_optimizers():
        raise InputError(
            "optimizer", f"unknown {name!r}; known: {', '.join(available_optimizers())}"
        )
    for arg, value in (("seeds", seeds), ("evals", evals)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(arg, f"must be an integer >= 1, got {value!r}")
    check_workers(workers)
    scenarios = {law: law_scenario(scenario, law) for law in laws}  # all checked first
    table = LawTable(name, evals, seeds)
    table.constrained = bool(scenario.objective.constraints)
    table.scenario = scenario
    if len(scenario.controller.gains) == len(scenario.tuning.p_min):
        table.start_metrics = simulate(scenario).metrics
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(laws) * seeds, unit="run", desc="compare laws")
    try:
        with locked(out_dir, "compare"):
            for law, sc in scenarios.items():
                _tune_law(table, law, sc, name, seeds, evals, workers, bar)
            if out_dir is not None:
                with staged(out_dir) as stage:
                    (stage / "compare-laws.json").write_text(jsonio.dumps(table.payload()))
                    (stage / "compare-laws.md").write_text(table.markdown() + "\n")
                    plot_forces(table.runs, stage / "forces.png")
    finally:
        if bar is not None:
            bar.close()
    return table


def _tune_law(table, law, sc, name, seeds, evals, workers, bar) -> None:
    t = sc.tuning
    bounds = list(zip(t.p_min, t.p_max, strict=True))
    options = dict(t.options) if name == t.optimizer else {}
    table.names[law] = controllers.law(law).tuned(len(sc.task.segments)).names
    if law == "impedance" and len(t.p_min) == 3:
        table.names[law] = ("k", "b", "i")
    elif law == "impedance":
        table.names[law] = tuple(f"{g}{a}" for g in "kbi" for a in "xyz")
    table.best[law], table.gains[law], table.seconds[law] = [], [], []
    table.feasible[law] = []
    evaluator = make_evaluator(sc, workers=workers)
    try:
        for seed in range(seeds):
            t0 = time.perf_counter()
            r = minimize(
                None, bounds, name, seed=seed, max_evals=evals, options=options,
                evaluator=evaluator,
            )  # fmt: skip
            x, fun, ok, _ = screened_best(sc, r, workers=_threads(workers))
            table.seconds[law].append(time.perf_counter() - t0)
            table.best[law].append(fun)
            table.gains[law].append(np.asarray(x).tolist())
            table.feasible[law].append(ok)
            if bar is not None:
                bar.set_postfix(law=law, refresh=False)
                bar.update(1)
    finally:
        evaluator.close()
    table.runs[law] = run = simulate(sc, table.gains[law][table.best_seed(law)])
    if sc.safety.enabled:
        table.screens[law] = screen(run)


def _threads(workers: int | None) -> int:
    from imptune.sim.rollout import default_workers

    return default_workers() if workers is None else workers


def plot_forces(runs: dict[str, SimulationResult], path: str | Path) -> Path:
    """The normal force of each law's best run against time, with the desired force."""
    import matplotlib.pyplot as plt

    from imptune.report.plotting import STYLE

    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7.0, 3.6))
        first = next(iter(runs.values()))
        ax.plot(first.t, first.force_desired, "k--", lw=1.0, label="desired")
        for k, (law, r) in enumerate(runs.items()):
            ax.plot(r.t, r.normal_force, lw=1.0, color=f"C{k}", label=law)
        # impacts can be 100x the target: the scale is the target's, the peaks clipped
        top = 2.5 * max(float(np.max(first.force_desired)), 1.0)
        if max(float(np.max(r.normal_force, initial=0.0)) for r in runs.values()) > top:
            ax.set_ylim(-0.05 * top, top)
            ax.set_title(f"forces above {top:.0f} N clipped", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("normal force [N]")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return Path(path)
