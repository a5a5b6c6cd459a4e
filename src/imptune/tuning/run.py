"""Tune a scenario's gains: optimizer loop, progress bar, checkpoints, results file."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imptune import jsonio
from imptune.optim import (
    Checkpoint,
    OptimizeResult,
    available_optimizers,
    make_optimizer,
    minimize,
)
from imptune.scenario.loader import scenario_to_dict
from imptune.scenario.schema import Scenario
from imptune.sim.result import SimulationResult
from imptune.sim.rollout import simulate
from imptune.tuning.constraints import constraint_report, constraints_of
from imptune.tuning.evaluators import make_evaluator
from imptune.tuning.tradeoff import position_warnings

FloatArray = NDArray[np.float64]
CHECKPOINT = "checkpoint.pkl"
SETTINGS = "run.json"
RESULTS = "results.json"


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("imptune", "numpy", "scipy", "numba", "cma", "pydantic", "dask", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@dataclass
class TuningSettings:
    optimizer: str
    seed: int
    iterations: int | None
    evals: int | None
    options: dict[str, Any]
    p_min: list[float]
    p_max: list[float]

    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario,
        optimizer: str | None = None,
        seed: int | None = None,
        iterations: int | None = None,
        evals: int | None = None,
        options: dict[str, Any] | None = None,
    ) -> TuningSettings:
        t = scenario.tuning
        name = optimizer or t.optimizer
        if name not in available_optimizers():
            raise ValueError(
                f"optimizer: unknown {name!r}; known: {', '.join(available_optimizers())}"
            )
        if options is None:
            # the scenario's options belong to its optimizer (Table 3 is for bees)
            options = dict(t.options) if name == t.optimizer else {}
        if iterations is None and evals is None:
            iterations = t.iterations
        settings = cls(
            name,
            t.seed if seed is None else seed,
            iterations,
            evals,
            options,
            list(t.p_min),
            list(t.p_max),
        )
        # build it once now: bad options or bounds fail before any run starts
        make_optimizer(name, settings.bounds, seed=0, options=options).close()
        return settings

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.p_min, self.p_max, strict=True))

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class TuningResult:
    """Best gains, the optimizer's result with its history, and the best run."""

    x: FloatArray
    fun: float
    optimize: OptimizeResult
    best_run: SimulationResult
    settings: TuningSettings
    elapsed_s: float
    evaluator: str
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)
    #: the run at the scenario's ``controller.gains`` (the starting point of reports)
    start_run: SimulationResult | None = None

    @property
    def feasible(self) -> bool:
        """Whether the best gains meet every ``[[objective.constraints]]`` limit."""
        return all(row["satisfied"] for row in self.constraints)

    @property
    def constraints(self) -> list[dict[str, Any]]:
        """Each limit of the scenario with its achieved value at the best gains."""
        b = self.best_run
        return constraint_report(constraints_of(b.scenario), b.metrics, b.objective, b.diverged)

    @property
    def warnings(self) -> list[str]:
        """Position-for-force trade warnings (see :mod:`imptune.tuning.tradeoff`)."""
        start = None if self.start_run is None else self.start_run.metrics
        return position_warnings(self.best_run.metrics, start, self.best_run.scenario)

    def to_dict(self) -> dict[str, Any]:
        h = self.optimize.history
        start = self.start_run
        return {
            "best_gains": self.x.tolist(),
            "objective": self.fun,
            "feasible": self.feasible,
            "constraints": self.constraints,
            "warnings": self.warnings,
            "start": None
            if start is None
            else {
                "gains": start.gains.tolist(),
                "objective": start.objective,
                "metrics": start.metrics,
            },
            "metrics": self.best_run.metrics,
            "nfev": int(self.optimize.nfev),
            "nit": int(self.optimize.nit),
            "success": bool(self.optimize.success),
            "message": self.optimize.message,
            "elapsed_s": self.elapsed_s,
            "evaluator": self.evaluator,
            "optimizer": self.settings.to_dict(),
            "history": {
                "best_per_iteration": np.asarray(h.best_per_iteration).tolist(),
                "best_per_eval": np.asarray(h.best_per_eval).tolist(),
                "X": np.asarray(h.X).tolist(),
                "f": np.asarray(h.f).tolist(),
                "violation": None if h.violation is None else np.asarray(h.violation).tolist(),
            },
            "scenario": scenario_to_dict(self.best_run.scenario),
            "versions": package_versions(),
        }


def _start_run(scenario: Scenario, n_gains: int) -> SimulationResult | None:
    """The run at the scenario's gains, when they have the tuned layout (3 or 9)."""
    gains = scenario.controller.gains
    return simulate(scenario, gains) if len(gains) == n_gains else None


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def saved_run(out: str | Path) -> tuple[Scenario, TuningSettings]:
    """The scenario and settings of the run saved in ``out`` (for ``--resume``)."""
    path = Path(out) / SETTINGS
    if not path.is_file():
        raise ValueError(f"--resume {out}: no run to resume there ({SETTINGS} missing)")
    saved = _read_settings(path)
    from imptune.scenario.loader import scenario_from_dict

    try:
        settings = TuningSettings(**saved["settings"])
    except TypeError as err:
        raise ValueError(f"--resume: {path}: not a saved run's settings ({err})") from None
    return scenario_from_dict(saved["scenario"], str(path)), settings


def _check_resume(out: Path, scenario: Scenario, settings: TuningSettings) -> Checkpoint:
    saved_path = out / SETTINGS
    if not saved_path.is_file() or not (out / CHECKPOINT).is_file():
        raise ValueError(
            f"--resume {out}: no run to resume there ({SETTINGS}/{CHECKPOINT} missing)"
        )
    saved = _read_settings(saved_path)
    if saved["scenario"] != scenario_to_dict(scenario):
        raise ValueError(
            f"--resume {out}: the run there was made with another scenario; pass the same "
            "--scenario (or a fresh --out)"
        )
    theirs, ours = saved["settings"], settings.to_dict()
    for key in ("optimizer", "seed", "options", "p_min", "p_max"):
        if theirs.get(key) != ours[key]:
            raise ValueError(
                f"--resume {out}: {key} differs from the saved run ({theirs.get(key)!r} there, "
                f"{ours[key]!r} now)"
            )
    try:
        return Checkpoint.load(out / CHECKPOINT)
    except Exception as err:  # a truncated or foreign pickle
        raise ValueError(
            f"--resume {out}: {CHECKPOINT} is not a readable checkpoint ({err})"
        ) from None


def _read_settings(path: Path) -> dict[str, Any]:
    try:
        saved = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"--resume: {path} is not valid JSON ({err})") from None
    if not isinstance(saved, dict) or not {"scenario", "settings"} <= saved.keys():
        raise ValueError(f"--resume: {path} is not a saved run (needs 'scenario' and 'settings')")
    return saved


def tune(
    scenario: Scenario,
    settings: TuningSettings | None = None,
    *,
    out_dir: str | Path | None = None,
    resume: bool = False,
    dask: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    figures: bool = True,
    stop_after: int | None = None,
) -> TuningResult:
    """Minimise eq. 17 over the gains with the chosen optimizer.

    With ``out_dir`` the run writes ``run.json`` (settings and scenario) first,
    then ``checkpoint.pkl`` atomically after every iteration, and at the end
    ``results.json``, ``convergence.png`` and the best run's CSV and figures.
    ``resume=True`` continues the run saved in ``out_dir`` and ends exactly
    where an uninterrupted run with the same seed ends. ``stop_after`` stops
    after that many iterations (for tests of resuming).
    """
    from imptune.scenario.loader import as_scenario

    scenario = as_scenario(scenario)
    settings = settings or TuningSettings.from_scenario(scenario)
    out = Path(out_dir) if out_dir is not None else None
    checkpoint = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        if resume:
            checkpoint = _check_resume(out, scenario, settings)
        # written on resume too: a resumed run may carry a new budget
        payload = {"settings": settings.to_dict(), "scenario": scenario_to_dict(scenario)}
        _atomic_write(out / SETTINGS, lambda p: p.write_text(json.dumps(payload, indent=2)))
    elif resume:
        raise ValueError("resume: needs the run's output folder")

    evaluator = make_evaluator(scenario, dask=dask, workers=workers)
    total = settings.iterations if settings.iterations is not None else settings.evals
    bar = None
    if progress:
        from tqdm.auto import tqdm

        unit = "it" if settings.iterations is not None else "eval"
        bar = tqdm(
            total=total, unit=unit, desc=settings.optimizer, file=sys.stderr, dynamic_ncols=True
        )
        if checkpoint is not None:
            done = len(checkpoint.batch_sizes) if unit == "it" else len(checkpoint.f)
            bar.update(done)
    t0 = time.perf_counter()
    evals_at_start = 0 if checkpoint is None else len(checkpoint.f)

    def callback(state) -> bool:
        if out is not None:
            ckpt = state.checkpoint()
            _atomic_write(out / CHECKPOINT, ckpt.save)
        if bar is not None:
            step = 1 if settings.iterations is not None else len(state.f)
            rate = (state.nfev - evals_at_start) / max(time.perf_counter() - t0, 1e-9)
            bar.set_postfix(best=f"{state.fun:.6g}", evals_per_s=f"{rate:.0f}", refresh=False)
            bar.update(step)
        return stop_after is not None and state.iteration >= stop_after

    try:
        res = minimize(
            None,
            settings.bounds,
            settings.optimizer,
            seed=None if checkpoint else settings.seed,
            max_iter=settings.iterations,
            max_evals=settings.evals,
            options=settings.options,
            callback=callback,
            evaluator=evaluator,
            resume_from=checkpoint,
        )
    finally:
        if bar is not None:
            bar.close()
        evaluator.close()
    elapsed = time.perf_counter() - t0
    best = simulate(scenario, res.x)
    result = TuningResult(
        np.asarray(res.x), float(res.fun), res, best, settings, elapsed, evaluator.description, out
    )
    result.start_run = _start_run(scenario, len(res.x))
    if out is not None:
        _atomic_write(out / CHECKPOINT, res.checkpoint.save)
        _atomic_write(out / RESULTS, lambda p: p.write_text(jsonio.dumps(result.to_dict())))
        result.files.append(out / RESULTS)
        best.to_csv(out / "best_timeseries.csv")
        if figures:
            from imptune.plotting import plot_convergence

            plot_convergence(res.history.best_per_iteration, out / "convergence.png")
            result.files += [out / "convergence.png", *best.plot(out_dir=out)]
    return result
