"""Fewer points for display: traces keep their extremes, the arm a bounded number of instants.

A run of the calibrated paper scenario has 35 766 steps; a browser draws
about a thousand pixels across. Each trace is cut into buckets and keeps the
first and last sample and each bucket's minimum and maximum (so a force peak
is on the page with its exact value); the arm is shown at evenly spaced
instants plus the largest-force instant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: most points a trace puts on a page (two per bucket)
MAX_TRACE_POINTS = 5000
#: most instants of the arm's animation (the evenly spaced ones; the force peak may add one)
MAX_FRAMES = 200


def extremes(y: NDArray, max_points: int = MAX_TRACE_POINTS) -> NDArray[np.int64]:
    """Sorted indices of ``y`` to draw: all of them if few, else min and max per bucket.

    Non-finite values are never picked as an extreme (a diverged run's last rows).
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    width = -(-n // max(1, (max_points - 2) // 2))  # samples per bucket, rounded up
    buckets = -(-n // width)
    bad = ~np.isfinite(y)
    low = np.full(buckets * width, np.inf)
    high = np.full(buckets * width, -np.inf)
    low[:n], high[:n] = np.where(bad, np.inf, y), np.where(bad, -np.inf, y)
    start = np.arange(buckets) * width
    lo = start + np.argmin(low.reshape(buckets, width), axis=1)
    hi = start + np.argmax(high.reshape(buckets, width), axis=1)
    keep = [np.array([0, n - 1]), np.minimum(lo, n - 1), np.minimum(hi, n - 1)]
    return np.unique(np.concatenate(keep))


def changes(y: NDArray) -> NDArray[np.int64]:
    """Indices where a piecewise-constant series changes (a target force), ends included."""
    y = np.asarray(y, dtype=float)
    if y.size == 0:
        return np.arange(0)
    step = np.flatnonzero(np.diff(y) != 0)
    return np.unique(np.concatenate([[0, y.size - 1], step, step + 1]))


def instants(n: int, peak: int | None = None, max_frames: int = MAX_FRAMES) -> NDArray[np.int64]:
    """Step indices of the animation: evenly spaced, the last step and ``peak`` included."""
    if n <= 0:
        return np.arange(0)
    idx = np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(np.int64))
    if peak is not None and 0 <= peak < n:
        idx = np.union1d(idx, [peak])
    return idx
