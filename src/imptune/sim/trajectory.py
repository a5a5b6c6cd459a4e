"""Desired end-point path: waypoints joined by segments with a time-scaling profile."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def time_scaling(profile: str, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Path fraction sigma(s) and its first two derivatives for s in [0, 1].

    ``ramp`` is the paper's constant-velocity ramp (velocity jumps at the
    waypoints, zero acceleration inside a segment); ``cubic`` and ``quintic``
    start and stop each segment at rest (quintic also with zero acceleration).
    """
    if profile == "ramp":
        return s, np.ones_like(s), np.zeros_like(s)
    if profile == "cubic":
        return 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2, 6 - 12 * s
    if profile == "quintic":
        return (
            10 * s**3 - 15 * s**4 + 6 * s**5,
            30 * s**2 - 60 * s**3 + 30 * s**4,
            60 * s - 180 * s**2 + 120 * s**3,
        )
    raise ValueError(f"task.profile: must be one of 'ramp', 'cubic', 'quintic', got {profile!r}")


@dataclass(frozen=True)
class SampledPath:
    t: FloatArray  # (S,) [s]
    x: FloatArray  # (S, 3) [m]
    xd: FloatArray  # (S, 3) [m/s]
    xdd: FloatArray  # (S, 3) [m/s^2]
    segment: NDArray[np.int64]  # (S,) segment index; len(durations) during the final hold


def sample_path(
    waypoints: FloatArray, durations: FloatArray, profile: str, dt: float, final_hold: float
) -> SampledPath:
    """Sample the path at ``t_k = k dt`` for the whole run (segments plus final hold)."""
    ends = np.cumsum(durations)
    total = ends[-1] + final_hold
    n_steps = round(total / dt)
    t = np.arange(n_steps) * dt
    seg = np.searchsorted(ends, t, side="right")
    in_motion = seg < len(durations)
    segc = np.minimum(seg, len(durations) - 1)
    starts = ends - durations
    s = np.where(in_motion, (t - starts[segc]) / durations[segc], 1.0)
    sigma, dsigma, ddsigma = time_scaling(profile, s)
    delta = waypoints[segc + 1] - waypoints[segc]
    T = durations[segc][:, None]
    x = waypoints[segc] + sigma[:, None] * delta
    xd = np.where(in_motion[:, None], dsigma[:, None] * delta / T, 0.0)
    xdd = np.where(in_motion[:, None], ddsigma[:, None] * delta / T**2, 0.0)
    return SampledPath(t, x, xd, xdd, seg.astype(np.int64))
