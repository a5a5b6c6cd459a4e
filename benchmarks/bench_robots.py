"""Benchmark: a 7-DOF step of the generic kernel beside Pinocchio's per-call times.

Measures (never asserts) and prints one table for the Panda preset
(``examples/panda-press.toml``, 3500 steps at dt = 1 ms, semi-implicit
Euler, Kelvin-Voigt plate):

1. Kernel step: one block of ``LANES`` rollouts through
   ``imptune.sim.kernel.run_block``, divided by ``LANES * steps``: the cost of
   one closed-loop step (dynamics, controller, contact, solve, integration)
   of one rollout on one core, with and without null-space posture control.
   Also one rollout alone (a block with one live lane: the idle lanes are
   masked, not skipped) and ``imptune.evaluate`` on a batch, ``workers=1``.
2. Our dynamics alone: forward kinematics, end-point Jacobian, RNEA bias
   forces and the mass matrix (what the generic path computes per step) in
   a compiled loop, per call.
3. Pinocchio (``pin``) on its own model of the same file, reduced to the same
   chain: per-call times of ``rnea``, ``crba``, ``aba``, ``nle``,
   ``computeJointJacobians`` and ``framesForwardKinematics`` from a Python
   loop. These include the Python binding's call overhead (measured too, as
   a call of ``pin.neutral``), so they bound Pinocchio's own C++ time from
   above; ``p, J, M, h`` with Pinocchio is the sum of fk + Jacobian + crba + nle.

Compile time is excluded (everything runs once before timing). Times are
the minimum over repeats.

Usage::

    python benchmarks/bench_robots.py [--repeats 7] [--batch 64]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from numba import njit

import imptune
from imptune.robot import kernels as K
from imptune.robot.description import (
    DESCRIPTION_PRESETS,
    build_pinocchio_model,
    example_robot_data_path,
)
from imptune.scenario import with_values
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare

ROOT = Path(__file__).resolve().parents[1]


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


@njit(cache=True, nogil=True)
def _dynamics_loop(joints, base_R, base_p, com, inertia, mass, armature, gravity, tool, q, qd,
                   count):  # fmt: skip
    """``count`` evaluations of p, J, M, h (the generic path's dynamics), state varied."""
    n = q.shape[0]
    R = np.zeros((n + 1, 3, 3))
    o = np.zeros((n + 1, 3))
    z = np.zeros((n, 3))
    c = np.zeros((n, 3))
    Iw = np.zeros((n, 3, 3))
    p = np.zeros(3)
    J = np.zeros((3, n))
    M = np.zeros((n, n))
    h = np.zeros(n)
    zero = np.zeros(n)
    work = np.zeros((n, 12))
    qk = q.copy()
    acc = 0.0
    for k in range(count):
        qk[k % n] += 1e-9
        K.kinematics_for_dynamics(joints, base_R, base_p, com, inertia, qk, R, o, z, c, Iw)
        K.end_point(R, o, tool, p)
        K.point_jacobian(joints, z, o, p, J)
        K.rnea(joints, z, o, c, Iw, mass, armature, gravity, qd, zero, 1.0, h, work)
        K.mass_matrix(joints, z, o, c, Iw, mass, armature, M, work)
        acc += M[0, 0] + h[0] + J[0, 0]
    return acc


@njit(cache=True, nogil=True)
def _part_loop(part, joints, base_R, base_p, com, inertia, mass, armature, gravity, tool, q, qd,
               count):  # fmt: skip
    """``count`` calls of one piece of the dynamics (0 fk, 1 link inertias, 2 Jacobian, 3 RNEA,
    4 mass matrix) on a state varied each call."""
    n = q.shape[0]
    R = np.zeros((n + 1, 3, 3))
    o = np.zeros((n + 1, 3))
    z = np.zeros((n, 3))
    c = np.zeros((n, 3))
    Iw = np.zeros((n, 3, 3))
    p = np.zeros(3)
    J = np.zeros((3, n))
    M = np.zeros((n, n))
    h = np.zeros(n)
    zero = np.zeros(n)
    work = np.zeros((n, 12))
    qk = q.copy()
    K.kinematics_for_dynamics(joints, base_R, base_p, com, inertia, qk, R, o, z, c, Iw)
    acc = 0.0
    for k in range(count):
        qk[k % n] += 1e-12
        if part == 0:
            K.forward_kinematics(joints, base_R, base_p, qk, R, o, z)
        elif part == 1:
            K.link_inertias(R, o, com, inertia, c, Iw)
        elif part == 2:
            K.end_point(R, o, tool, p)
            K.point_jacobian(joints, z, o, p, J)
        elif part == 3:
            K.rnea(joints, z, o, c, Iw, mass, armature, gravity, qd, zero, 1.0, h, work)
        else:
            K.mass_matrix(joints, z, o, c, Iw, mass, armature, M, work)
        acc += R[1, 0, 0] + Iw[0, 0, 0] + J[0, 0] + h[0] + M[0, 0]
    return acc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--batch", type=int, default=64)
    args = ap.parse_args()

    scenario = imptune.load_scenario(ROOT / "examples" / "panda-press.toml")
    off = with_values(
        scenario, {"controller.null_space_stiffness": 0.0, "controller.null_space_damping": 0.0}
    )
    rows = []
    gains = gains_to_axes([scenario.controller.gains])
    for label, sc in (("null-space on", scenario), ("null-space off", off)):
        plan = prepare(sc).plan
        S = plan.task.x_d.shape[0]
        block = np.repeat(gains, Kn.LANES, axis=0)
        Kn.run_block(plan, block)  # compile
        t_block = best(lambda plan=plan, block=block: Kn.run_block(plan, block), args.repeats)
        t_one = best(lambda plan=plan: Kn.run_block(plan, gains), args.repeats)
        rows.append((f"kernel step, full block ({label})", t_block / (Kn.LANES * S)))
        rows.append((f"kernel step, one rollout alone ({label})", t_one / S))
    batch = np.repeat(gains, args.batch, axis=0) * np.linspace(0.8, 1.2, args.batch)[:, None]
    imptune.evaluate(scenario, batch[:2], workers=1)
    S = prepare(scenario).plan.task.x_d.shape[0]
    t_eval = best(lambda: imptune.evaluate(scenario, batch, workers=1), max(2, args.repeats // 3))
    rows.append((f"imptune.evaluate, {args.batch} rollouts, workers=1", t_eval / (args.batch * S)))

    robot = prepare(scenario).robot
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.position_limits.T)
    qd = rng.normal(size=7)
    count = 200_000
    call = (
        robot.packed_joints, robot.base_R, robot.base_p, np.ascontiguousarray(robot.com),
        np.ascontiguousarray(robot.inertia), np.ascontiguousarray(robot.mass),
        np.ascontiguousarray(robot.armature), np.ascontiguousarray(robot.gravity_vector),
        np.ascontiguousarray(robot.tool), q, qd,
    )  # fmt: skip
    _dynamics_loop(*call, 10)
    t_dyn = best(lambda: _dynamics_loop(*call, count), args.repeats)
    rows.append(("our p, J, M, h (compiled loop, per call)", t_dyn / count))
    parts = ["forward kinematics", "link inertias to world", "end point + Jacobian", "RNEA (h)",
             "mass matrix"]  # fmt: skip
    for part, name in enumerate(parts):
        _part_loop(part, *call, 10)
        t = best(lambda part=part: _part_loop(part, *call, count), args.repeats)
        rows.append((f"  of which {name}", t / count))

    import pinocchio as pin

    relative, _, tip = DESCRIPTION_PRESETS["panda"]
    full = build_pinocchio_model(example_robot_data_path(relative))
    lock = [j for j in range(1, full.njoints) if full.names[j] not in robot.joint_names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    data = model.createData()
    fid = model.getFrameId(tip)
    v, a, tau = rng.normal(size=(3, 7))
    calls = {
        "rnea": lambda: pin.rnea(model, data, q, v, a),
        "crba": lambda: pin.crba(model, data, q),
        "aba": lambda: pin.aba(model, data, q, v, tau),
        "nle": lambda: pin.nle(model, data, q, v),
        "framesForwardKinematics": lambda: pin.framesForwardKinematics(model, data, q),
        "computeFrameJacobian": lambda: pin.computeFrameJacobian(
            model, data, q, fid, pin.LOCAL_WORLD_ALIGNED
        ),
        "python call overhead (pin.neutral)": lambda: pin.neutral(model),
    }
    reps = 20_000
    pin_times = {}
    for name, fn in calls.items():
        fn()

        def loop(fn=fn):
            for _ in range(reps):
                fn()

        pin_times[name] = best(loop, args.repeats) / reps
        rows.append((f"pinocchio {name} (from Python, per call)", pin_times[name]))
    pjmh = sum(
        pin_times[k] for k in ("framesForwardKinematics", "computeFrameJacobian", "crba", "nle")
    )
    rows.append(("pinocchio p, J, M, h (fk + Jacobian + crba + nle)", pjmh))
    rows.append(
        ("pinocchio rnea + crba + aba", pin_times["rnea"] + pin_times["crba"] + pin_times["aba"])
    )

    print(f"7-DOF Panda ({robot.n_joints} joints), {S} steps per rollout, LANES = {Kn.LANES}")
    for label, t in rows:
        print(f"  {label:<62s} {t * 1e6:9.3f} us")


if __name__ == "__main__":
    main()
