"""Benchmark: the compiled closed-loop kernel on the paper scenario, and what it replaces.

Measures (never asserts) and prints one table:

1. JIT compile: a fresh Python process with an empty ``NUMBA_CACHE_DIR``
   imports imptune, runs one ``simulate`` and one ``evaluate`` (everything
   compiles), then a second process with that now warm cache does the same.
2. Compiled kernel: time of one 14 s rollout (14000 steps at dt = 1 ms,
   semi-implicit Euler, feed-forward "desired") through
   ``imptune.sim.kernel.rollout``, on one core, for the closed-form fast path
   and for the generic path (``KernelPlan.closed_form = False``).
3. ``imptune.evaluate`` on a batch of gain vectors, ``workers=1`` against
   ``workers=2``, and the speed-up.
4. The same scenario written "the natural way" with Pinocchio: a Python loop
   that per step calls ``pin.framesForwardKinematics``,
   ``pin.computeFrameJacobian`` and ``pin.aba`` and does the control law in
   NumPy (``tau = tau_id + J^T F``, Kelvin-Voigt plate force through
   ``J^T``, semi-implicit Euler). Its trajectory is checked against the
   kernel's.
5. The NumPy reference rollout (:mod:`imptune.sim.reference`, Lagrange-Euler
   trace formulation) on a few hundred steps.

Times are the minimum over repeats (the least disturbed run) unless noted;
ratios are per simulated step against the compiled fast path.

Usage::

    python benchmarks/bench_kernel.py [--repeats 20] [--batch 64] [--pin-steps 3000]
                                      [--ref-steps 300] [--skip-compile]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import imptune
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare
from imptune.sim.reference import reference_rollout

ROOT = Path(__file__).resolve().parents[1]
PAPER_INITIAL = [238.84, 49.62, 10.66]

COMPILE_SNIPPET = r"""
import json, time
t0 = time.perf_counter()
import imptune
t1 = time.perf_counter()
sc = imptune.paper_scenario()
imptune.simulate(sc, [238.84, 49.62, 10.66])
t2 = time.perf_counter()
imptune.evaluate(sc, [[238.84, 49.62, 10.66], [79.17, 32.41, 6.65]], workers=2)
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "simulate": t2 - t1, "evaluate": t3 - t2}))
"""


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or "unknown"


def compile_times() -> dict[str, dict[str, float]]:
    """Cold (empty cache) and warm (second process) start-up, in fresh processes."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="imptune-numba-cache-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold", "warm"):
            t = time.perf_counter()
            res = subprocess.run(
                [sys.executable, "-c", COMPILE_SNIPPET], env=env, capture_output=True,
                text=True, check=True,
            )  # fmt: skip
            wall = time.perf_counter() - t
            parts = json.loads(res.stdout.strip().splitlines()[-1])
            out[label] = {"wall": wall, **parts}
    return out


def best_of(fn, repeats: int) -> tuple[float, float]:
    """(min, median) wall time of ``fn()`` over ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def load_oracle():
    path = ROOT / "tests" / "pinocchio_oracle.py"
    spec = importlib.util.spec_from_file_location("pinocchio_oracle", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def pinocchio_loop(prepared, gains: np.ndarray, steps: int) -> np.ndarray:
    """The paper scenario in a Python loop around Pinocchio; returns q after ``steps``."""
    import pinocchio as pin

    oracle = load_oracle()
    model, fid = oracle.to_pinocchio(prepared.robot)
    data = model.createData()
    plan = prepared.plan
    task, surface, run = plan.task, plan.surface, plan.run
    assert plan.controller.feedforward == Kn.FF_DESIRED and surface.model == Kn.KELVIN_VOIGT
    assert run.integrator == Kn.SEMI_IMPLICIT_EULER
    assert not np.any(task.vt_force) and np.all(np.isinf(plan.controller.torque_limit))
    Kp, Bd, Ki = gains[0:3], gains[3:6], gains[6:9]
    normal = np.asarray(surface.normal)
    dt = run.dt
    q = run.q0.copy()
    qd = run.qd0.copy()
    integral = np.zeros(3)
    world = pin.LOCAL_WORLD_ALIGNED
    for s in range(steps):
        pin.framesForwardKinematics(model, data, q)
        J = pin.computeFrameJacobian(model, data, q, fid, world)[:3]
        p = data.oMf[fid].translation
        v = J @ qd
        e = task.x_d[s] - p
        F = Kp * e + Bd * (task.xd_d[s] - v) + Ki * integral + task.f_ff[s]
        tau = task.tau_d[s] + J.T @ F  # inverse-dynamics feed-forward + eq. 15
        depth = surface.offset - normal @ p
        fn = 0.0
        if depth > 0.0:
            fn = max(surface.stiffness * depth - surface.damping * (normal @ v), 0.0)
        qdd = pin.aba(model, data, q, qd, tau + J.T @ (fn * normal))
        qd = qd + dt * qdd
        q = q + dt * qd
        integral = integral + dt * e
    return q


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Benchmark the closed-loop kernel.")
    ap.add_argument("--repeats", type=int, default=20, help="repeats of each timing")
    ap.add_argument("--batch", type=int, default=64, help="gain vectors for evaluate")
    ap.add_argument("--pin-steps", type=int, default=3000, help="steps of the Pinocchio loop")
    ap.add_argument("--ref-steps", type=int, default=300, help="steps of the NumPy reference")
    ap.add_argument("--skip-compile", action="store_true", help="skip the subprocess timings")
    args = ap.parse_args(argv)

    sc = imptune.paper_scenario()
    prepared = prepare(sc)
    P = prepared.plan
    S = prepared.n_steps
    g = gains_to_axes(PAPER_INITIAL)[0]
    rows: list[tuple[str, float, float, str]] = []  # label, s per step, seconds, note

    print(f"machine: {cpu_model()}, {os.cpu_count()} logical CPUs, Python "
          f"{platform.python_version()}, numba {__import__('numba').__version__}")  # fmt: skip
    print("load average before the run (other processes on these cores): "
          + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"scenario: paper, {S} steps, dt = {P.run.dt} s, integrator semi-implicit Euler, "
          f"feed-forward 'desired', gains {PAPER_INITIAL}")  # fmt: skip

    # -- 2. compiled kernel, one core -----------------------------------------------------------
    empty = Kn.empty_recording(prepared.robot.n_joints, 0)
    generic_plan = P._replace(dynamics=Kn.GENERIC)
    results = {}
    for label, plan in (("fast", P), ("generic", generic_plan)):
        results[label] = Kn.rollout(plan, g, False, empty)  # compile or load, and warm up
        t_min, t_med = best_of(lambda plan=plan: Kn.rollout(plan, g, False, empty), args.repeats)
        rows.append((f"kernel, {label} path (1 core)", t_min / S, t_min,
                     f"median {t_med * 1e3:.2f} ms per rollout"))  # fmt: skip
    rel = abs(results["fast"][0] - results["generic"][0]) / abs(results["generic"][0])
    t_fast = rows[0][1]

    # -- 3. evaluate, 1 vs 2 workers -------------------------------------------------------------
    rng = np.random.default_rng(0)
    gains = rng.uniform([0.0, 0.0, 0.0], [250.0, 50.0, 20.0], (args.batch, 3))
    imptune.evaluate(sc, gains[:2], workers=2)  # compile or load the batch kernel
    # interleaved, so both see the same load from other processes; best of each
    t1 = t2 = np.inf
    for _ in range(max(3, args.repeats // 2)):
        t1 = min(t1, best_of(lambda: imptune.evaluate(sc, gains, workers=1), 1)[0])
        t2 = min(t2, best_of(lambda: imptune.evaluate(sc, gains, workers=2), 1)[0])
    n_batch = args.batch * S
    rows.append((f"evaluate, {args.batch} gains, workers=1", t1 / n_batch, t1, ""))
    rows.append((f"evaluate, {args.batch} gains, workers=2", t2 / n_batch, t2,
                 f"speed-up {t1 / t2:.2f}x over workers=1"))  # fmt: skip

    # -- 4. Pinocchio in a Python loop ------------------------------------------------------------
    pin_note = "pinocchio not installed"
    try:
        import pinocchio  # noqa: F401

        n_pin = min(args.pin_steps, S)
        pinocchio_loop(prepared, g, 50)  # warm up
        t = time.perf_counter()
        q_pin = pinocchio_loop(prepared, g, n_pin)
        t_pin = time.perf_counter() - t
        rec = Kn.empty_recording(prepared.robot.n_joints, S)
        Kn.rollout(P, g, True, rec)
        q_kernel = rec.q[n_pin] if n_pin < S else None
        dev = np.abs(q_pin - q_kernel).max() if q_kernel is not None else float("nan")
        pin_note = f"{n_pin} steps; |q - q_kernel| = {dev:.1e} rad after them"
        rows.append(("Pinocchio aba + NumPy control, Python loop", t_pin / n_pin, t_pin, pin_note))
    except ImportError:
        rows.append(("Pinocchio loop", float("nan"), float("nan"), pin_note))

    # -- 5. NumPy reference ---------------------------------------------------------------------
    n_ref = min(args.ref_steps, S)
    reference_rollout(prepared, g, n_steps=5)  # warm up
    t = time.perf_counter()
    reference_rollout(prepared, g, n_steps=n_ref)
    t_ref = time.perf_counter() - t
    rows.append(("NumPy reference (Lagrange-Euler traces)", t_ref / n_ref, t_ref,
                 f"{n_ref} steps"))  # fmt: skip

    # -- 1. compile -----------------------------------------------------------------------------
    comp = None if args.skip_compile else compile_times()

    print()
    head = f"{'what':46s} {'per step':>11s} {'steps/s':>11s} {'14 s run':>10s} {'vs fast':>9s}"
    print(head)
    print("-" * len(head))
    for label, per_step, _, note in rows:
        ratio = per_step / t_fast
        print(f"{label:46s} {per_step * 1e9:8.0f} ns {1 / per_step:11.3g} "
              f"{per_step * S * 1e3:7.2f} ms {ratio:8.1f}x  {note}")  # fmt: skip
    print()
    print(f"fast vs generic objective: relative difference {rel:.1e}")
    print("load average after the run: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    if comp is not None:
        for label in ("cold", "warm"):
            c = comp[label]
            what = "empty NUMBA_CACHE_DIR" if label == "cold" else "second process, warm cache"
            print(f"start-up, {label} ({what}): {c['wall']:.1f} s wall "
                  f"(import {c['import']:.1f} s, first simulate {c['simulate']:.1f} s, "
                  f"first evaluate {c['evaluate']:.1f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
