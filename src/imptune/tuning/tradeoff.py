"""Position error beside every claimed improvement, and a warning when it is traded away.

Eq. 17 adds a position term in m^2 s to a force term in N^2 s. In SI units the
force term dominates by orders of magnitude, so an optimizer can "improve" the
objective by giving up position tracking almost entirely (on the calibrated
paper scenario: k = 2.5 N/m and a position error of hundreds of millimetres). Every
report that claims an improvement therefore prints the RMS and maximum position
error next to the objective, and warns when the best point tracks worse than

* ``POSITION_RMS_LIMIT_M`` (20 mm RMS), or the scenario's own limit when it
  constrains ``rms_position_error_m`` with a ``max``, or
* ``POSITION_RATIO_LIMIT`` (2) times the RMS position error at the starting gains.

Why these defaults: the legs of the paper's task are 1 to 1.8 m long, and its
initial gains track them with 15.9 mm RMS on the calibrated scenario; 20 mm (2 %
of a leg) is just above that, so a tuned point flagged by it tracks worse than the
hand-tuned start. The paper's own optimum (79.17, 32.41, 6.65) gives 26.6 mm there
and is flagged; k = 2.5 N/m gives 135 mm. A factor of 2 flags a trade that the
objective hides on scenarios where every error is small.
"""

from __future__ import annotations

from collections.abc import Mapping

from imptune.scenario.schema import Scenario

__all__ = [
    "POSITION_RATIO_LIMIT",
    "POSITION_RMS_LIMIT_M",
    "position_limit_m",
    "position_text",
    "position_warnings",
]

POSITION_RMS_LIMIT_M = 0.02
"""Default RMS position error [m] above which a tuned point is flagged."""

POSITION_RATIO_LIMIT = 2.0
"""Default ratio to the starting point's RMS position error above which it is flagged."""


def position_limit_m(scenario: Scenario | None) -> float:
    """The RMS position error limit: the scenario's constraint if any, else 20 mm."""
    if scenario is not None:
        limits = [
            c.max
            for c in scenario.objective.constraints
            if c.metric == "rms_position_error_m" and c.max is not None
        ]
        if limits:
            return float(min(limits))
    return POSITION_RMS_LIMIT_M


def position_text(metrics: Mapping[str, float]) -> str:
    """``"position error RMS 12.3 mm, max 45.6 mm"``."""
    rms = 1000.0 * metrics["rms_position_error_m"]
    peak = 1000.0 * metrics["max_position_error_m"]
    return f"position error RMS {rms:.1f} mm, max {peak:.1f} mm"


def position_warnings(
    best: Mapping[str, float],
    start: Mapping[str, float] | None = None,
    scenario: Scenario | None = None,
    *,
    rms_limit_m: float | None = None,
    ratio_limit: float = POSITION_RATIO_LIMIT,
) -> list[str]:
    """Warnings when the best point trades position tracking for force.

    Parameters
    ----------
    best : metrics of the best point
    start : metrics of the starting point (the scenario's ``controller.gains``)
    scenario : its ``rms_position_error_m`` constraint, if any, replaces the default
    rms_limit_m : explicit RMS limit [m] (overrides the scenario and the default)
    ratio_limit : allowed ratio to the starting point's RMS position error

    Returns
    -------
    list of str, empty when the position error is acceptable
    """
    limit = position_limit_m(scenario) if rms_limit_m is None else rms_limit_m
    rms = best["rms_position_error_m"]
    out = []
    if rms > limit:
        out.append(
            f"the best point tracks the path poorly: RMS position error {1000 * rms:.1f} mm "
            f"exceeds {1000 * limit:.1f} mm; the objective trades position for force (add a "
            "[[objective.constraints]] limit on rms_position_error_m, or raise "
            "objective.position_weight)"
        )
    if start is not None:
        rms0 = start["rms_position_error_m"]
        if rms0 > 0 and rms > ratio_limit * rms0:
            out.append(
                f"the RMS position error grew {rms / rms0:.1f}x over the starting point's "
                f"({1000 * rms0:.1f} mm -> {1000 * rms:.1f} mm; flagged above {ratio_limit:g}x)"
            )
    return out
