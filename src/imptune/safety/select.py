"""The best screened point of a search: what a tuning recommends.

A search ranks its candidates by the objective and the scenario's own limits
(``[[objective.constraints]]``, feasibility-first). The screen then walks the
search's distinct points in that order, best first: each is run once and
judged by the metric checks of :mod:`imptune.safety.screen`, and the first
that passes them is certified for stability; the first that passes every
check is the recommendation. The search's own best, when it fails, is kept
beside it with the reasons.

Why a walk rather than the screen inside the ranking: the search ranks with
the batch kernel's objective alone (about 50 times cheaper per candidate on
the paper arm than a recorded run with metrics); limits the search itself must
respect go into ``[[objective.constraints]]``, which the ranking honours. The
walk screens at most ``safety.candidates`` points (64 by default), plus the
scenario's starting gains as the last resort.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imptune.optim.feasibility import feasibility_rank
from imptune.safety.screen import METRIC_CHECKS, ScreenReport, _Context, screen
from imptune.scenario.schema import ConstraintSpec, Scenario
from imptune.sim.result import SimulationResult

FloatArray = NDArray[np.float64]

__all__ = ["Selection", "screened_best", "select"]


@dataclass
class Selection:
    """The recommendation of a search, and what was rejected on the way to it."""

    #: index into the candidates of the recommended point; None: nothing passed
    index: int | None
    x: FloatArray
    objective: float
    run: SimulationResult
    report: ScreenReport
    #: the search's own best point, its objective, run and screen
    best_x: FloatArray
    best_objective: float
    best_run: SimulationResult
    best_report: ScreenReport
    screened: int = 0  # points run and screened
    refined_evals: int = 0  # evaluations of the screened refinement
    #: the recommendation is the scenario's starting gains (no searched point passed)
    from_start: bool = False
    rejected: list[dict[str, Any]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return self.index is not None

    @property
    def replaced_best(self) -> bool:
        """The recommendation is not the search's own best point."""
        return self.passed and not np.array_equal(self.x, self.best_x)

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "screened_points": self.screened,
            "refinement_evaluations": self.refined_evals,
            "recommended_is_search_best": not self.replaced_best,
            "recommended_is_start": self.from_start,
            "search_best": {
                "gains": self.best_x.tolist(),
                "objective": self.best_objective,
                "screen": self.best_report.to_dict(),
            },
            "rejected": self.rejected[:10],
        }


def _distinct_order(
    X: FloatArray, f: FloatArray, violation: FloatArray | None, first: FloatArray, limit: int
) -> list[int]:
    """Indices of distinct points, best first by the search's own ranking."""
    rank = feasibility_rank(f, violation)
    order = np.argsort(rank, kind="stable")
    span = np.ptp(X, axis=0) if len(X) else np.ones(X.shape[1])
    span = np.where(span > 0, span, 1.0)
    lo = X.min(axis=0)
    seen: set[tuple[int, ...]] = set()
    out: list[int] = []
    first_i = [int(i) for i in np.flatnonzero(np.all(X == first[None, :], axis=1))[:1]]
    for i in [*first_i, *order.tolist()]:
        if not np.isfinite(f[i]):
            continue
        # points closer than 1e-4 of the searched span on every axis are one point
        key = tuple(np.round((X[i] - lo) / span * 1e4).astype(np.int64).tolist())
        if key in seen:
            continue
        seen.add(key)
        out.append(int(i))
        if len(out) >= limit:
            break
    return out


def screen_limits(scenario: Scenario, context: _Context) -> list[ConstraintSpec]:
    """The screen's checks as ``[[objective.constraints]]`` limits (for a search).

    Stability enters, where the certificate applies, as a bound on
    ``stability_margin`` (``1 - spectral radius``) that implies the screen's
    growth bound: a radius at most ``1 + ln(stability_growth) dt / T`` at every
    operating point, ``T`` the longest contact segment, cannot compound to more
    than ``stability_growth`` along it. It is stricter than the screen (which
    weighs each point by the time it stands for), so the refinement stays inside
    what the screen accepts.
    """
    s = scenario.safety
    out = [
        ConstraintSpec(metric="rms_position_error_m", max=s.rms_position_error_m),
        ConstraintSpec(metric="max_position_error_m", max=s.max_position_error_m),
        ConstraintSpec(metric="elbow_flips", max=float(s.elbow_flips), scale=1.0),
    ]
    target = max((seg.force for seg in scenario.task.segments), default=0.0)
    bounds = [v for v in (s.max_force_n, s.force_ratio * target if target > 0 else None) if v]
    if bounds:
        out.append(ConstraintSpec(metric="max_normal_force_n", max=min(bounds)))
    if context.finite_torque:
        out.append(ConstraintSpec(metric="max_torque_limit_ratio", max=s.torque_fraction))
    if context.finite_speed:
        out.append(ConstraintSpec(metric="max_velocity_limit_ratio", max=s.velocity_fraction))
    if s.manipulability_fraction > 0 and context.w_max > 0:
        w = s.manipulability_fraction * context.w_max
        out.append(ConstraintSpec(metric="min_manipulability", min=w))
    certified = scenario.controller.law == "impedance" and scenario.plate.shape == "plane"
    longest = max((seg.duration for seg in scenario.task.segments if seg.contact), default=0.0)
    if s.stability == "required" and certified and longest > 0:
        slack = math.log(s.stability_growth) * scenario.simulation.dt / longest
        out.append(ConstraintSpec(metric="stability_margin", min=-slack, scale=1e-4))
    return out


def _refine(
    scenario: Scenario, x0: FloatArray, context: _Context, workers: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A Hooke-Jeeves search from ``x0`` ranked by the screen's limits: its X, f, violation."""
    from imptune.optim import minimize
    from imptune.scenario.loader import with_values
    from imptune.tuning.evaluators import LocalEvaluator

    limits = [c.model_dump(exclude_none=True) for c in scenario.objective.constraints]
    limits += [c.model_dump(exclude_none=True) for c in screen_limits(scenario, context)]
    ranked = with_values(scenario, {"objective.constraints": limits})
    t = scenario.tuning
    lo, hi = np.asarray(t.p_min, dtype=float), np.asarray(t.p_max, dtype=float)
    evaluator = LocalEvaluator(ranked, workers=workers)
    try:
        res = minimize(
            None, list(zip(lo, hi, strict=True)), "hooke-jeeves",
            max_evals=scenario.safety.refine_evals, evaluator=evaluator,
            options={"x0": np.clip(x0, lo, hi).tolist(), "step": 0.05},
        )  # fmt: skip
    finally:
        evaluator.close()
    h = res.history
    return h.X, h.f, h.violation


def select(
    scenario: Scenario,
    X: FloatArray,
    f: FloatArray,
    violation: FloatArray | None,
    best: FloatArray,
    *,
    workers: int = 1,
    start: FloatArray | None = None,
    refine: bool = True,
) -> Selection:
    """The best point of a search that passes the safety screen.

    Parameters
    ----------
    scenario : the scenario tuned
    X, f, violation : the search's history (every evaluated point, objective, violation)
    best : the search's own best point (screened first)
    workers : threads for the screening runs
    start : the scenario's starting gains, screened last when no searched point passes
    refine : run the screened refinement when the search's best fails (``compare``
        screens each of its many runs by the walk alone)

    Returns
    -------
    Selection (``passed`` False when nothing passed; the search's best is then the
    recommendation's stand-in, reported as failed)
    """
    from imptune.sim.rollout import simulate
    from imptune.tuning.evaluators import map_runs

    X = np.asarray(X, dtype=float)
    f = np.asarray(f, dtype=float)
    v = None if violation is None else np.asarray(violation, dtype=float)
    best = np.asarray(best, dtype=float)
    limit = scenario.safety.candidates
    idx = _distinct_order(X, f, v, best, limit) if len(X) else []
    if not idx or not np.array_equal(X[idx[0]], best):
        idx = [-1, *idx][:limit]  # -1: the search's best, not found in its history
    cand = [best if i < 0 else X[i] for i in idx]
    objs = [math.nan if i < 0 else float(f[i]) for i in idx]
    viol = [0.0 if (i < 0 or v is None) else float(v[i]) for i in idx]
    # with the scenario's own limits met somewhere, only points that meet them qualify
    need_limits = v is not None and bool(np.any(v == 0.0))
    best_run = simulate(scenario, best)
    if math.isnan(objs[0]):
        objs[0] = best_run.objective
    ctx = _Context(best_run)

    def metric_screen(r: SimulationResult) -> tuple[SimulationResult, ScreenReport]:
        return r, screen(r, checks=METRIC_CHECKS, context=ctx)

    screened = 0
    rejected: list[dict[str, Any]] = []
    best_full = screen(best_run, context=ctx)
    chosen = None
    pool = [(best_run, best_full)]
    for k in range(len(cand)):
        if k == 1:  # the search's best failed: the rest of the walk, on the thread pool
            pool += map_runs(scenario, np.array(cand[1:]), metric_screen, workers)
        run, rep = pool[k]
        screened += 1
        if k > 0 and rep.passed:
            rep = screen(run, context=ctx)  # the stability check on top
        qualifies = rep.passed and not (need_limits and viol[k] > 0)
        if qualifies:
            chosen = (k, run, rep)
            break
        failed = [c.name for c in rep.failed] + (["objective.constraints"] if viol[k] else [])
        rejected.append({"gains": cand[k].tolist(), "objective": objs[k], "failed": failed})
    from_start = False
    if chosen is None and start is not None and len(start) == len(best):
        run = simulate(scenario, start)
        rep = screen(run, context=ctx)
        screened += 1
        if rep.passed:
            chosen, from_start = (len(cand), run, rep), True
            cand.append(np.asarray(start, dtype=float))
            objs.append(run.objective)
    refined = 0
    if (
        refine
        and scenario.safety.refine_evals > 0
        and scenario.uncertainty is None
        and (chosen is None or chosen[0] != 0)
    ):
        x0 = cand[chosen[0]] if chosen is not None else best
        RX, Rf, Rv = _refine(scenario, np.asarray(x0, dtype=float), ctx, workers)
        refined = len(Rf)
        # the refinement's feasible points, best first, screened in full until one passes
        ok = np.flatnonzero((Rv == 0.0) & np.isfinite(Rf))
        ok = ok[np.argsort(Rf[ok], kind="stable")]
        bar = math.inf if chosen is None else objs[chosen[0]]
        for i in ok[:8]:
            if not Rf[i] < bar:
                break
            run = simulate(scenario, RX[i])
            rep = screen(run, context=ctx)
            screened += 1
            if rep.passed:
                cand.append(np.asarray(RX[i], dtype=float))
                objs.append(float(Rf[i]))
                chosen, from_start = (len(cand) - 1, run, rep), False
                break
    if chosen is None:
        return Selection(
            None, best, objs[0], best_run, best_full, best, objs[0], best_run, best_full,
            screened, refined, False, rejected,
        )  # fmt: skip
    k, run, rep = chosen
    return Selection(
        k, np.asarray(cand[k]), objs[k] if not from_start else run.objective, run, rep,
        best, objs[0], best_run, best_full, screened, refined, from_start, rejected,
    )  # fmt: skip


def screened_best(
    scenario: Scenario, result: Any, *, workers: int = 1, refine: bool = False
) -> tuple[FloatArray, float, bool, Selection | None]:
    """The answer of one search (an :class:`~imptune.optim.OptimizeResult`) after the screen.

    Returns the recommended point, its objective, whether it passes the screen and
    meets the scenario's limits, and the selection (None with the screen off, when
    the search's own best and its feasibility are returned).
    """
    if not scenario.safety.enabled:
        return np.asarray(result.x, dtype=float), float(result.fun), bool(result.feasible), None
    h = result.history
    pick = select(scenario, h.X, h.f, h.violation, result.x, workers=workers, refine=refine)
    meets = bool(result.feasible) if np.array_equal(pick.x, result.x) else True
    return pick.x, float(pick.objective), bool(pick.passed) and meets, pick
