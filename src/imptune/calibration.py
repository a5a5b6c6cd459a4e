"""Parameter estimation: fit scenario parameters so simulated figures match targets.

This is what engineers know from Simulink Design Optimization: choose the
unknown parameters (with bounds), the measured figures (targets), and let an
optimizer of the project minimise the relative mismatch

    loss = sum_t w_t ((achieved_t - value_t) / value_t)^2

Structural choices that are not continuous (feed-forward mode, units, plate
model...) are ``variants``: the fit runs once per combination and the table
says which combination matches best.

A target file (TOML)::

    optimizer = "cmaes"        # any registered optimizer
    evals = 300                # budget per variant
    seed = 0

    [[parameters]]
    path = "plate.stiffness"   # dotted scenario path; [*] or a slice [0:3] sets list items
    min = 1e4
    max = 1e6
    scale = "log"

    [[targets]]
    gains = [238.84, 49.62, 10.66]
    quantity = "objective"     # or a metric, e.g. "force_peak_max_n"
    value = 6602.60

    [[checks]]                 # reported, not fitted
    gains = [79.17, 32.41, 6.65]
    quantity = "force_peak_max_n"
    value = 54.01

    [variants]                 # optional: every combination is fitted
    "controller.feedforward" = ["desired", "measured"]
"""

from __future__ import annotations

import itertools
import math
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from imptune import jsonio
from imptune.gains import layout_for
from imptune.optim import available_optimizers, minimize
from imptune.runfolder import locked, staged
from imptune.scenario.loader import (
    ScenarioError,
    format_validation_error,
    get_value,
    read_toml,
    save_scenario,
    with_values,
)
from imptune.scenario.schema import Scenario
from imptune.sim.metrics import METRIC_NAMES
from imptune.sim.rollout import simulate


class _Spec(BaseModel):
    # NaN and infinite numbers are refused everywhere: a NaN target would make
    # every loss NaN, and the fit would silently pick an arbitrary point
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ParameterSpec(_Spec):
    path: str
    min: float
    max: float
    scale: Literal["linear", "log"] = "linear"

    @model_validator(mode="after")
    def _range(self) -> ParameterSpec:
        if not self.min < self.max:
            raise ValueError(f"min ({self.min}) must be < max ({self.max})")
        if self.scale == "log" and self.min <= 0:
            raise ValueError("scale = 'log' needs min > 0")
        return self


class TargetSpec(_Spec):
    gains: list[float]
    quantity: str = "objective"
    value: float
    weight: Annotated[float, Field(ge=0)] = 1.0
    name: str = ""

    @model_validator(mode="after")
    def _nonzero(self) -> TargetSpec:
        if self.value == 0:
            raise ValueError("value: must be non-zero (the mismatch is relative)")
        layout_for(len(self.gains), "gains")
        if self.quantity not in METRIC_NAMES:
            raise ValueError(
                f"quantity: unknown {self.quantity!r}; known: {', '.join(METRIC_NAMES)}"
            )
        return self

    def label(self) -> str:
        return self.name or f"{self.quantity} at gains {tuple(self.gains)}"


class CalibrationSpec(_Spec):
    optimizer: str = "cmaes"
    evals: Annotated[int, Field(ge=1, le=1_000_000)] = 300  # each one simulates every target
    seed: Annotated[int, Field(ge=0)] = 0
    options: dict[str, Any] = {}
    parameters: Annotated[list[ParameterSpec], Field(min_length=1)]
    targets: Annotated[list[TargetSpec], Field(min_length=1)]
    checks: list[TargetSpec] = []
    variants: dict[str, list[Any]] = {}

    @model_validator(mode="after")
    def _known_optimizer(self) -> CalibrationSpec:
        for key, values in self.variants.items():
            if not values:
                raise ValueError(f"variants.{key}: needs at least one value")
        if self.optimizer not in available_optimizers():
            known = ", ".join(available_optimizers())
            raise ValueError(f"optimizer: unknown {self.optimizer!r}; known: {known}")
        return self


def load_calibration(path: str | Path) -> CalibrationSpec:
    path = Path(path)
    data = read_toml(path, "target")
    try:
        return CalibrationSpec.model_validate(data, strict=True)  # no text read as a number
    except ValidationError as err:
        raise ScenarioError(f"{path}:\n" + format_validation_error(err)) from None


_RANGE = re.compile(r"\[(\*|\d*:\d*)\]")


def _expand(scenario: Scenario, path: str) -> list[str]:
    """``task.segments[*].duration`` (or ``[0:3]``, a slice) -> one path per item."""
    m = _RANGE.search(path)
    if m is None:
        return [path]
    head, tail = path[: m.start()], path[m.end() :]
    items = get_value(scenario, head)
    if not isinstance(items, list):
        raise ScenarioError(f"{path}: {head} is not a list")
    index = range(len(items))
    if m.group(1) != "*":
        lo, hi = (int(v) if v else None for v in m.group(1).split(":"))
        index = index[slice(lo, hi)]
        if not index:
            raise ScenarioError(f"{path}: the slice selects no item of {head}")
    return [p for k in index for p in _expand(scenario, f"{head}[{k}]{tail}")]


class Calibrator:
    """Loss of a parameter vector for one structural variant of the scenario."""

    def __init__(self, scenario: Scenario, spec: CalibrationSpec) -> None:
        self.scenario = scenario
        self.spec = spec
        self.paths = [_expand(scenario, p.path) for p in spec.parameters]
        for paths in self.paths:
            for p in paths:
                get_value(scenario, p)  # unknown fields fail here, naming the path
        gains = {tuple(t.gains) for t in (*spec.targets, *spec.checks)}
        self.gains = sorted(gains)
        # a parameter set that can never make a valid scenario fails now, not as
        # a fit whose every evaluation is silently infinite
        centre = np.array([(lo + hi) / 2.0 for lo, hi in self.bounds()])
        self.scenario_at(centre)
        self._pool = ThreadPoolExecutor(max_workers=2)

    def bounds(self) -> list[tuple[float, float]]:
        return [
            (math.log10(p.min), math.log10(p.max)) if p.scale == "log" else (p.min, p.max)
            for p in self.spec.parameters
        ]

    def parameter_values(self, u: np.ndarray) -> dict[str, float]:
        """Fitted value of each parameter as written in the spec (wildcards unexpanded)."""
        return {
            p.path: 10.0**x if p.scale == "log" else float(x)
            for p, x in zip(self.spec.parameters, u, strict=True)
        }

    def values(self, u: np.ndarray) -> dict[str, float]:
        """Scenario paths to set (wildcards expanded)."""
        vals = self.parameter_values(u).values()
        return {path: v for paths, v in zip(self.paths, vals, strict=True) for path in paths}

    def scenario_at(self, u: np.ndarray) -> Scenario:
        return with_values(self.scenario, self.values(u))

    def achieved(self, scenario: Scenario) -> dict[tuple[float, ...], dict[str, float]]:
        runs = list(self._pool.map(lambda g: simulate(scenario, list(g)), self.gains))
        return {
            g: {"objective": r.objective, **r.metrics, "diverged": float(r.diverged)}
            for g, r in zip(self.gains, runs, strict=True)
        }

    def loss(self, u: np.ndarray) -> float:
        try:
            sc = self.scenario_at(u)
            got = self.achieved(sc)
        except ScenarioError:
            return math.inf
        total = 0.0
        for t in self.spec.targets:
            a = got[tuple(t.gains)].get(t.quantity)
            if a is None:
                raise ScenarioError(f"targets: unknown quantity {t.quantity!r}")
            if not math.isfinite(a) or got[tuple(t.gains)]["diverged"]:
                return math.inf
            total += t.weight * ((a - t.value) / t.value) ** 2
        return total

    def close(self) -> None:
        self._pool.shutdown()


def _table(spec: CalibrationSpec, got) -> list[dict[str, Any]]:
    rows = []
    for kind, items in (("target", spec.targets), ("check", spec.checks)):
        for t in items:
            a = got[tuple(t.gains)].get(t.quantity, float("nan"))
            rows.append(
                {
                    "kind": kind,
                    "what": t.label(),
                    "target": t.value,
                    "achieved": a,
                    "error_percent": 100.0 * (a - t.value) / t.value,
                }
            )
    return rows


def calibrate(
    scenario: Scenario,
    spec: CalibrationSpec,
    out_dir: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Fit the parameters for every variant; return and write the comparison.

    Writes ``calibrated.toml`` (the best variant's fitted scenario),
    ``calibration.json`` and ``calibration.md`` (target against achieved).
    """
    # every variant's parameter set must make a valid scenario: checked before the
    # output folder is touched
    keys = list(spec.variants)
    for combo in itertools.product(*(spec.variants[k] for k in keys)):
        Calibrator(with_values(scenario, dict(zip(keys, combo, strict=True))), spec).close()
    if out_dir is None:
        return _calibrate(scenario, spec, None, progress)
    with locked(out_dir, "calibrate"):
        return _calibrate(scenario, spec, Path(out_dir), progress)


def _calibrate(scenario, spec, out: Path | None, progress: bool) -> dict[str, Any]:
    keys = list(spec.variants)
    combos = list(itertools.product(*(spec.variants[k] for k in keys))) or [()]
    results = []
    best_loss = [math.inf]  # over every variant so far, for the progress bar
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(combos) * spec.evals, unit="eval", desc="calibrate")
    for combo in combos:
        variant = dict(zip(keys, combo, strict=True))
        base = with_values(scenario, variant) if variant else scenario
        cal = Calibrator(base, spec)

        def cb(state, bar=bar):
            if bar is not None:
                best_loss[0] = min(best_loss[0], state.fun)
                bar.update(len(state.f))
                bar.set_postfix(best_loss=f"{best_loss[0]:.3g}", refresh=False)

        try:
            res = minimize(
                cal.loss,
                cal.bounds(),
                spec.optimizer,
                seed=spec.seed,
                max_evals=spec.evals,
                options=spec.options,
                callback=cb,
            )
            if bar is not None:  # a last batch cut short by the budget has no callback
                best_loss[0] = min(best_loss[0], float(res.fun))
                bar.set_postfix(best_loss=f"{best_loss[0]:.3g}", refresh=False)
                bar.update(spec.evals * (len(results) + 1) - bar.n)
            fitted = cal.scenario_at(res.x)
            got = cal.achieved(fitted)
        finally:
            cal.close()
        results.append(
            {
                "variant": variant,
                "loss": float(res.fun),
                "fitted": cal.parameter_values(res.x),
                "table": _table(spec, got),
                "scenario": fitted,
            }
        )
    if bar is not None:
        bar.close()
    results.sort(key=lambda r: r["loss"])
    if out is not None:
        best = results[0]["scenario"]
        plain = [{k: v for k, v in r.items() if k != "scenario"} for r in results]
        with staged(out) as stage:
            save_scenario(
                best.model_copy(update={"name": f"{scenario.name}-calibrated"}),
                stage / "calibrated.toml",
            )
            (stage / "calibration.json").write_text(jsonio.dumps(plain))
            (stage / "calibration.md").write_text(calibration_markdown(results) + "\n")
    return {"results": results}


def calibration_markdown(results: list[dict[str, Any]]) -> str:
    lines = ["# Calibration", ""]
    for rank, r in enumerate(results, 1):
        v = ", ".join(f"`{k}` = {val!r}" for k, val in r["variant"].items()) or "(no variants)"
        lines += [f"## {rank}. {v}: loss {r['loss']:.4g}", ""]
        fitted = ", ".join(f"`{k}` = {val:.6g}" for k, val in r["fitted"].items())
        lines += [f"Fitted: {fitted}", ""]
        lines += ["| | what | target | achieved | error |", "|---|---|---|---|---|"]
        for row in r["table"]:
            lines.append(
                f"| {row['kind']} | {row['what']} | {row['target']:.2f} | "
                f"{row['achieved']:.2f} | {row['error_percent']:+.1f} % |"
            )
        lines.append("")
    return "\n".join(lines)
