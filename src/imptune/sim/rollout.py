"""Public entry points: :func:`simulate` one gain vector, :func:`evaluate` a batch."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.scenario.loader import as_scenario
from imptune.scenario.schema import Scenario
from imptune.sim import kernel as Kn
from imptune.sim.metrics import run_metrics, singularity_metrics
from imptune.sim.plan import Prepared, gains_to_axes, prepare
from imptune.sim.result import SimulationResult

FloatArray = NDArray[np.float64]


def _resolve_gains(scenario: Scenario, gains: ArrayLike | None) -> FloatArray:
    g = scenario.controller.gains if gains is None else gains
    arr = gains_to_axes(g)
    if arr.shape[0] != 1:
        raise ValueError(f"gains: simulate takes one gain vector, got {arr.shape[0]}")
    return arr[0]


def simulate(scenario: Scenario | str, gains: ArrayLike | None = None) -> SimulationResult:
    """Simulate ``scenario`` with ``gains`` (k, b, i) or 9 per-axis values.

    ``gains=None`` takes ``scenario.controller.gains``. A diverging run is
    not an exception: the result says ``diverged`` and why, holds the series
    up to that step, and carries the finite penalty objective.
    """
    scenario = as_scenario(scenario)
    prepared = prepare(scenario)
    g = _resolve_gains(scenario, gains)
    n, S = prepared.robot.n_joints, prepared.n_steps
    rec = Kn.empty_recording(n, S)
    objective, status, steps = Kn.rollout(prepared.plan, g, True, rec)
    return _result(prepared, g, rec, float(objective), int(status), int(steps))


def _result(
    prepared: Prepared, g: FloatArray, rec: Kn.Recording, objective: float, status: int, steps: int
) -> SimulationResult:
    path, sc = prepared.path, prepared.scenario
    task, obj, surface = prepared.plan.task, prepared.plan.objective, prepared.plan.surface
    k = steps
    normal = rec.f_contact[:k] @ surface.normal
    segs = sc.task.segments
    seg = np.minimum(path.segment[:k], len(segs) - 1)
    moving = path.segment[:k] < len(segs)
    counted = np.array([s.counts_force for s in segs])[seg] & moving
    metrics = run_metrics(
        path.t[:k],
        rec.x[:k],
        path.x[:k],
        normal,
        task.f_des[:k],
        prepared.contact_steps[:k],
        counted,
        prepared.plan.run.dt,
    )
    metrics["objective_position"] = float(
        np.sum(obj.w_pos[:k] * np.sum((path.x[:k] - rec.x[:k]) ** 2, axis=1))
    )
    metrics["objective_force"] = float(np.sum(obj.w_force[:k] * (normal - task.f_des[:k]) ** 2))
    metrics.update(singularity_metrics(prepared.robot, rec.q[:k]))
    diverged = status != Kn.OK
    text = Kn.STATUS_TEXT[status]
    if diverged:
        text += f" at t = {k * prepared.plan.run.dt:.3f} s (step {k} of {prepared.n_steps})"
    return SimulationResult(
        scenario=sc,
        gains=g,
        t=path.t[:k],
        q=rec.q[:k],
        qd=rec.qd[:k],
        x=rec.x[:k],
        x_desired=path.x[:k],
        x_reference=rec.xr[:k],
        contact_force=rec.f_contact[:k],
        normal_force=normal,
        force_desired=task.f_des[:k],
        interaction_force=rec.f_int[:k],
        tau=rec.tau[:k],
        objective=objective,
        status=text,
        diverged=diverged,
        steps=k,
        planned_steps=prepared.n_steps,
        metrics=metrics,
        notes=list(prepared.notes),
    )


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def evaluate(
    scenario: Scenario | str,
    gains: ArrayLike,
    workers: int | None = None,
    return_status: bool = False,
) -> FloatArray | tuple[FloatArray, NDArray[np.int64]]:
    """Objectives of many gain vectors, in parallel threads.

    Parameters
    ----------
    scenario : Scenario, TOML path or bundled name (``"paper"``, ``"paper-calibrated"``)
    gains : (N, 3) ``k, b, i`` or (N, 9) per-axis gains
    workers : threads to use (default: all cores)
    return_status : also return the kernel status code of each run
        (0 ok, see ``imptune.sim.kernel.STATUS_TEXT``)

    Returns
    -------
    objective : (N,) equal, value for value, to ``simulate(scenario, g).objective``
    """
    prepared = prepare(as_scenario(scenario))
    g = gains_to_axes(gains)
    N = g.shape[0]
    obj = np.zeros(N)
    status = np.zeros(N, dtype=np.int64)
    steps = np.zeros(N, dtype=np.int64)
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers):
        raise ValueError(f"workers: must be an integer >= 1, got {workers!r}")
    w = default_workers() if workers is None else int(workers)
    if w < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    if N == 0:
        return (obj, status) if return_status else obj
    blocks = [(a, min(a + Kn.LANES, N)) for a in range(0, N, Kn.LANES)]

    def run(block: tuple[int, int]) -> None:
        a, b = block
        obj[a:b], status[a:b], steps[a:b] = Kn.run_block(prepared.plan, g[a:b])

    w = min(w, len(blocks))
    if w == 1:
        for block in blocks:
            run(block)
    else:
        # the kernel releases the GIL; lanes are independent, so the result does
        # not depend on how blocks are shared between threads
        with ThreadPoolExecutor(max_workers=w) as pool:
            list(pool.map(run, blocks))
    return (obj, status) if return_status else obj
