"""Limits on the metrics of a run: how far each is met, and the total violation.

A scenario states limits in ``[[objective.constraints]]`` tables (see
:class:`imptune.scenario.schema.ConstraintSpec`). The optimizers only see one number
per candidate, the *total normalised violation* (``0``: every limit met), and rank
candidates feasibility-first by Deb's rules (:mod:`imptune.optim.feasibility`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from imptune.scenario.schema import ConstraintSpec, Scenario

__all__ = [
    "constraint_report",
    "constraints_of",
    "limit_scale",
    "metric_value",
    "total_violation",
]


def constraints_of(scenario: Scenario) -> list[ConstraintSpec]:
    """The scenario's limits (``objective.constraints``)."""
    return list(scenario.objective.constraints)


def limit_scale(c: ConstraintSpec) -> float:
    """What one unit of normalised violation is, in the metric's unit.

    ``c.scale`` if given; otherwise the magnitude of the limit (of ``max`` when both
    are given), or 1 for a limit of 0.
    """
    if c.scale is not None:
        return float(c.scale)
    limit = c.max if c.max is not None else c.min
    assert limit is not None  # the schema requires one of them
    return abs(limit) if limit != 0.0 else 1.0


def metric_value(metrics: Mapping[str, float], objective: float, name: str) -> float:
    """The value of metric ``name`` (``objective`` is the eq. 17 value); nan if absent."""
    if name == "objective":
        return float(objective)
    return float(metrics.get(name, math.nan))


def _violation(c: ConstraintSpec, value: float) -> float:
    if math.isnan(value):
        return math.inf  # a limit that cannot be checked is not met
    scale = limit_scale(c)
    over = 0.0
    if c.max is not None and value > c.max:
        over = (value - c.max) / scale
    if c.min is not None and value < c.min:
        over = (c.min - value) / scale
    return over


def total_violation(
    constraints: Sequence[ConstraintSpec],
    metrics: Mapping[str, float],
    objective: float,
    diverged: bool = False,
) -> float:
    """Sum of the normalised violations of every limit (``0``: all met).

    A diverged run meets no limit: its metrics describe only the part before the
    divergence, so its violation is infinite.
    """
    if not constraints:
        return 0.0
    if diverged:
        return math.inf
    return float(
        sum(_violation(c, metric_value(metrics, objective, c.metric)) for c in constraints)
    )


def constraint_report(
    constraints: Sequence[ConstraintSpec],
    metrics: Mapping[str, float],
    objective: float,
    diverged: bool = False,
) -> list[dict[str, Any]]:
    """One row per limit: the achieved value, whether it is met and by how much.

    ``margin`` is the distance to the nearest stated limit in the metric's unit,
    positive when the limit is met, negative when it is missed (``nan`` when the
    metric is undefined, e.g. a force peak of a run that never touches the plate).
    """
    rows = []
    for c in constraints:
        value = metric_value(metrics, objective, c.metric)
        margins = []
        if c.max is not None:
            margins.append(c.max - value)
        if c.min is not None:
            margins.append(value - c.min)
        margin = min(margins) if not math.isnan(value) else math.nan
        violation = math.inf if diverged else _violation(c, value)
        rows.append(
            {
                "metric": c.metric,
                "min": c.min,
                "max": c.max,
                "value": value,
                "margin": margin,
                "violation": violation,
                "satisfied": violation == 0.0,
            }
        )
    return rows


def format_constraint_rows(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Human-readable lines of :func:`constraint_report` rows."""
    out = []
    for r in rows:
        limit = " and ".join(
            text
            for text in (
                None if r["min"] is None else f">= {r['min']:g}",
                None if r["max"] is None else f"<= {r['max']:g}",
            )
            if text
        )
        verdict = "met" if r["satisfied"] else "NOT MET"
        out.append(
            f"  {r['metric']:24s} {r['value']:.6g} (limit {limit}; margin {r['margin']:+.4g}) "
            f"{verdict}"
        )
    return out
