"""Public entry points: :func:`simulate` one gain vector, :func:`evaluate` a batch."""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.scenario.loader import as_scenario
from imptune.scenario.schema import Scenario
from imptune.sim import kernel as Kn
from imptune.sim.metrics import (
    limit_metrics,
    orientation_metrics,
    run_metrics,
    singularity_metrics,
)
from imptune.sim.plan import Prepared, gain_rows, gains_to_axes, prepare, prepare_world
from imptune.sim.result import SimulationResult
from imptune.sim.transients import transient_metrics

FloatArray = NDArray[np.float64]


def _resolve_gains(scenario: Scenario, gains: ArrayLike | None) -> FloatArray:
    g = scenario.controller.gains if gains is None else gains
    arr = gain_rows(scenario, g)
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
    return simulate_prepared(prepare(scenario), _resolve_gains(scenario, gains))


def simulate_prepared(prepared: Prepared, g: FloatArray) -> SimulationResult:
    """Simulate a prepared plan (:func:`prepare` or :func:`prepare_world`) with its law's rows.

    ``g`` is one row of :func:`imptune.sim.plan.gain_rows` (impedance: 9 per-axis gains).
    """
    n, S = prepared.robot.n_joints, prepared.n_steps
    rec = Kn.empty_recording(n, S)
    objective, status, steps = Kn.rollout(prepared.plan, g, True, rec)
    return _result(prepared, g, rec, float(objective), int(status), int(steps))


def _result(
    prepared: Prepared, g: FloatArray, rec: Kn.Recording, objective: float, status: int, steps: int
) -> SimulationResult:
    path, sc = prepared.path, prepared.scenario
    task, obj = prepared.plan.task, prepared.plan.objective
    k = steps
    normal = rec.f_normal[:k]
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
    metrics.update(
        transient_metrics(
            path.t[:k],
            normal,
            path.segment[:k],
            [s.force for s in segs],
            [s.contact for s in segs],
            [s.duration for s in segs],
            prepared.plan.run.dt,
        )
    )
    metrics["objective_position"] = float(
        np.sum(obj.w_pos[:k] * np.sum((path.x[:k] - rec.x[:k]) ** 2, axis=1))
    )
    metrics["objective_force"] = float(np.sum(obj.w_force[:k] * (normal - task.f_des[:k]) ** 2))
    robot = prepared.robot
    metrics.update(
        limit_metrics(
            rec.q[:k], rec.qd[:k], rec.tau[:k], robot.position_limits, robot.velocity_limit,
            prepared.plan.controller.torque_limit, prepared.plan.run.dt,
        )
    )  # fmt: skip
    metrics.update(singularity_metrics(prepared.robot, rec.q[:k]))
    metrics.update(orientation_metrics(robot, rec.q[:k], prepared.orientation_target))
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
        x_measured=rec.x_measured[:k],
        metrics=metrics,
        notes=list(prepared.notes),
        robot=prepared.robot,
    )


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _check_workers(workers: object) -> int:
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers):
        raise ValueError(f"workers: must be an integer >= 1, got {workers!r}")
    w = default_workers() if workers is None else int(workers)
    if w < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    return w


def _batch_rows(plans: Sequence[Prepared], gains: ArrayLike) -> FloatArray:
    """The kernel rows of ``gains`` for plans that must share one control law's layout."""
    if not plans:  # nothing to run: the gains are still checked, as impedance gains
        return gains_to_axes(gains)
    rows = gain_rows(plans[0].scenario, gains)
    for p in plans[1:]:
        c0, c = plans[0].scenario.controller, p.scenario.controller
        if (c.law, len(p.scenario.task.segments)) != (
            c0.law,
            len(plans[0].scenario.task.segments),
        ):
            raise ValueError(
                f"scenarios: one batch of gains needs one control law; got {c0.law!r} and "
                f"{c.law!r} (or a different number of variable-impedance segments)"
            )
    return rows


def evaluate_prepared(
    plans: Sequence[Prepared], gains: ArrayLike, workers: int | None = None
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Objectives and status of every (plan, gain vector) pair, in one thread pool.

    The work is split into tasks of one plan by one block of ``LANES`` gain
    vectors; every task goes to the same pool, so K worlds cost one batch.

    Returns
    -------
    objective : (S, N) for S plans and N gain vectors
    status : (S, N) kernel status codes
    """
    g = _batch_rows(plans, gains)
    w = _check_workers(workers)
    S, N = len(plans), g.shape[0]
    obj = np.zeros((S, N))
    status = np.zeros((S, N), dtype=np.int64)
    steps = np.zeros((S, N), dtype=np.int64)
    tasks = [(s, a, min(a + Kn.LANES, N)) for s in range(S) for a in range(0, N, Kn.LANES)]

    def run(task: tuple[int, int, int]) -> None:
        s, a, b = task
        obj[s, a:b], status[s, a:b], steps[s, a:b] = Kn.run_block(plans[s].plan, g[a:b])

    if min(w, len(tasks)) <= 1:
        for task in tasks:
            run(task)
    else:
        # the kernel releases the GIL; lanes and plans are independent, so the result
        # does not depend on how tasks are shared between threads
        # one pool per requested count, not per batch size: a pool starts a thread
        # only when a task finds none idle
        list(_pool(w).map(run, tasks))
    return obj, status


_POOLS: dict[tuple[int, int], ThreadPoolExecutor] = {}


def _pool(workers: int) -> ThreadPoolExecutor:
    """A thread pool of ``workers`` threads kept for the process's later batches.

    An optimizer calls :func:`evaluate_prepared` once per iteration; starting
    and joining two threads each time cost 0.38 ms when timed alone (about 5 %
    of a paper-scenario batch of 32; docs/performance.md). Keyed by process id
    too: a forked child inherits the pool object but not its threads.
    """
    key = (os.getpid(), workers)
    pool = _POOLS.get(key)
    if pool is None:
        pool = _POOLS[key] = ThreadPoolExecutor(max_workers=workers,
                                                thread_name_prefix="imptune-evaluate")  # fmt: skip
    return pool


def evaluate_worlds(
    scenarios: Sequence[Scenario | str],
    gains: ArrayLike,
    workers: int | None = None,
    return_status: bool = False,
    plan_from: Scenario | str | None = None,
) -> FloatArray | tuple[FloatArray, NDArray[np.int64]]:
    """Objectives of many scenarios by many gain vectors in one batched call.

    Parameters
    ----------
    scenarios : S scenarios (or TOML paths / bundled names)
    gains : (N, 3) or (N, 9) gains, the same for every scenario
    workers : threads to use (default: all cores)
    return_status : also return the (S, N) kernel status codes
    plan_from : None: each scenario is run as :func:`evaluate` runs it (its own
        controller knows its plant). A scenario: the controller plans from it
        and each of ``scenarios`` is only the plant it acts on (plate, payload),
        see :func:`imptune.sim.plan.prepare_world`; this is how the worlds of an
        ``[uncertainty]`` set are scored.

    Returns
    -------
    objective : (S, N); row ``s`` equals ``evaluate(scenarios[s], gains)`` when
        ``plan_from`` is None
    """
    worlds = [as_scenario(s) for s in scenarios]
    if plan_from is None:
        plans = [prepare(s) for s in worlds]
    else:
        nominal = as_scenario(plan_from)
        plans = [prepare_world(nominal, s) for s in worlds]
    obj, status = evaluate_prepared(plans, gains, workers)
    return (obj, status) if return_status else obj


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
    obj, status = evaluate_prepared([prepare(as_scenario(scenario))], gains, workers)
    return (obj[0], status[0]) if return_status else obj[0]


def warm_up(scenario: Scenario | str, screen: bool = False) -> float:
    """Compile, or load from the cache, every kernel a run of ``scenario`` uses.

    One run at the scenario's gains (the path planner and the recording kernel)
    and one evaluation (the lockstep kernel); with ``screen``, the safety screen
    of that run too (the certificate's step). Returns the seconds it took: a
    second or less once everything is cached.
    """
    import time

    t0 = time.perf_counter()
    sc = as_scenario(scenario)
    gains = np.asarray(sc.controller.gains, dtype=float)
    r = simulate(sc, gains)
    evaluate(sc, gains[None, :], workers=1)
    if screen and sc.safety.enabled:
        from imptune.safety import screen as run_screen

        run_screen(r)
    return time.perf_counter() - t0
