"""Independent computations the tests compare the simulator with.

Written from the scenario's fields and the recorded series only, never from
the plan's arrays or the kernel's code.
"""

from __future__ import annotations

import numpy as np


def segment_of_each_step(sc, t):
    """Segment index of every sample time (len(segments) in the final hold)."""
    ends = np.cumsum([s.duration for s in sc.task.segments])
    return np.array([int(np.sum(tk >= ends)) for tk in t])


def eq17(sc, r):
    """(position term, force term) of eq. 17 from the recorded series and the scenario."""
    o, dt = sc.objective, sc.simulation.dt
    segs = sc.task.segments
    seg = segment_of_each_step(sc, r.t)
    moving = seg < len(segs)
    counted = np.array([moving[k] and segs[seg[k]].counts_force for k in range(len(seg))])
    t_end = np.inf if o.t_end is None else o.t_end
    window = (r.t >= o.t_start) & (r.t < t_end)
    if o.reduction == "integral":
        per_sample = dt
    elif o.sample_period is None:
        per_sample = 1.0
    else:  # each step stands for dt / T_s of a sample
        per_sample = dt / o.sample_period
    unit = {"m": 1.0, "mm": 1000.0}[o.position_unit]
    e2 = np.sum(((r.x_desired - r.x) * unit) ** 2, axis=1)
    pos = o.position_weight * per_sample * np.sum(e2[window])
    ferr2 = (r.normal_force - r.force_desired) ** 2
    force = o.force_weight * per_sample * np.sum(ferr2[window & counted])
    return pos, force
