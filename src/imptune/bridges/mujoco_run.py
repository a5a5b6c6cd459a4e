"""The scenario's controller and task run in MuJoCo, and compared with our kernel.

MuJoCo does the physics: kinematics, Jacobian, mass matrix and bias forces
(``mj_jacSite``, ``mj_fullM``, ``qfrc_bias``), the contact (its soft
constraint with the parameters of :mod:`imptune.bridges.mujoco_bridge`, forces from
``mj_contactForce``), the torque limits (the motors' ``ctrlrange``) and the
integration (``mj_step1``/``mj_step2``). The plan supplies what is an input
and not physics: the desired path, the feed-forward torques along it, the
force feed-forward and the objective's weights (:mod:`imptune.sim.plan`).
The controller's other terms act on MuJoCo's state too: null-space posture
control on MuJoCo's mass matrix and Jacobian, orientation impedance on the
tool site's rotation (``site_xmat``) and angular Jacobian (``mj_jacSite``'s
``jacr``), the joint-limit springs on MuJoCo's joint angles and speeds.

Each step, as our kernel does it (:mod:`imptune.sim.reference`):
``mj_step1`` evaluates positions, velocities and contacts at the step's
start; the controller reads them (eqs. 12, 15, 16) and sets the motors;
``mj_step2`` solves the contact and takes the step. MuJoCo's ``Euler`` is
semi-implicit like ours but integrates joint damping implicitly, so the model
here has no joint damping and the loop applies ``-damping * qd``
explicitly through ``qfrc_applied``, as our kernel adds it to the bias torques.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune import controllers
from imptune.bridges.mujoco_bridge import MIN_IMPEDANCE, import_mujoco
from imptune.bridges.mujoco_export import SURFACE_GEOM, TOOL_SITE, MujocoScene, export_prepared
from imptune.infra.errors import InputError
from imptune.infra.vecmath import SINCOS_LIMIT
from imptune.robot.redundancy import posture_torque
from imptune.sim import kernel as Kn
from imptune.sim.orientation import limit_torque, orientation_torque
from imptune.sim.plan import gain_rows

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MujocoRun:
    """One closed-loop run in MuJoCo; series have one row per completed step."""

    objective: float
    status: str
    diverged: bool
    steps: int
    x: FloatArray  # (S, 3) tool point at each step's start [m]
    x_desired: FloatArray  # (S, 3)
    normal_force: FloatArray  # (S,) MuJoCo's contact normal force [N]
    tau: FloatArray  # (S, n) actuator torque after MuJoCo's ctrlrange [N m]
    q: FloatArray  # (S, n)
    scene: MujocoScene
    notes: list[str] = field(default_factory=list)


def _full_mass_matrix(mujoco: Any, model: Any, data: Any, out: FloatArray) -> None:
    try:  # MuJoCo 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(model, data, out)
    except TypeError:  # MuJoCo 3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(model, out, data.qM)


def _tool_force(
    mujoco: Any, model: Any, data: Any, surface: int, force6: FloatArray, out: FloatArray
) -> float:
    """The surface's contact force on the tool into ``out`` (world, 3) [N]; its normal part.

    A contact frame's rows are its axes, the normal pointing from geom1 to geom2; the
    force acts on geom2 as ``mj_contactForce`` gives it and on geom1 reversed.
    """
    fn = 0.0
    out[:] = 0.0
    for c in range(data.ncon):
        contact = data.contact[c]
        if surface in (contact.geom1, contact.geom2):
            mujoco.mj_contactForce(model, data, c, force6)
            fn += force6[0]  # the normal part, in the contact frame
            sign = 1.0 if contact.geom1 == surface else -1.0
            out += sign * (contact.frame.reshape(3, 3).T @ force6[:3])
    return fn


def _check_plan(prepared: Any) -> None:
    if prepared.plan.run.integrator != Kn.SEMI_IMPLICIT_EULER:
        raise InputError(
            "simulation.integrator",
            "must be 'semi-implicit-euler' for the MuJoCo run: the controller acts between "
            "MuJoCo's mj_step1 and mj_step2, a split that takes Euler steps only",
        )
    sensor = prepared.plan.sensor
    if sensor.noisy or sensor.pose_delay or sensor.force_delay:
        raise InputError(
            "sensor",
            "the MuJoCo loop reads MuJoCo's true state: remove the [sensor] table's noise and "
            "delay to compare (docs/mujoco.md)",
        )


def run_mujoco(
    prepared: Any, gains: ArrayLike, n_steps: int | None = None, scene: MujocoScene | None = None
) -> MujocoRun:
    """Run the prepared scenario's controller and task in MuJoCo with one row of ``gains``.

    The control law's step is the kernel's own (:meth:`imptune.controllers.Law.step`),
    on MuJoCo's state; a law that reads the force sensor reads MuJoCo's contact force
    at the step's start state (its constraint solved once more before the controller
    acts, as our sensor samples the plate law at that state).

    Parameters
    ----------
    prepared : Prepared (:func:`imptune.sim.plan.prepare`)
    gains : one row of the law's kernel gains (:func:`imptune.sim.plan.gain_rows`;
        impedance: the 9 per-axis ``kx ky kz bx by bz ix iy iz``)
    n_steps : steps to run (default: all)
    scene : the MJCF scene (default: :func:`~imptune.bridges.mujoco_export.export_prepared`
        without joint damping, which this loop applies explicitly)
    """
    mujoco = import_mujoco()
    _check_plan(prepared)
    if scene is None:
        scene = export_prepared(prepared, joint_damping=False)
    elif scene.joint_damping and np.any(prepared.robot.damping):
        raise InputError("scene", "export it with joint_damping=False: the loop applies damping")
    model = scene.compile()
    data = mujoco.MjData(model)
    plan = prepared.plan
    task, ctrl, run, obj = plan.task, plan.controller, plan.run, plan.objective
    robot = prepared.robot
    n = robot.n_joints
    law = controllers.BY_ID[ctrl.law]
    g = np.asarray(gains, dtype=float)
    count = gain_rows(prepared.scenario, prepared.scenario.controller.gains).shape[1]
    if g.shape != (count,):
        raise InputError(
            "gains", f"expected one row of {count} {law.name} kernel gains, got shape {g.shape}"
        )
    S = task.x_d.shape[0] if n_steps is None else int(n_steps)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TOOL_SITE)
    surface = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, SURFACE_GEOM)
    damping = np.asarray(robot.damping, dtype=float)
    gravity_data = mujoco.MjData(model)  # g(q): MuJoCo's bias forces at zero speed

    data.qpos[:] = run.q0
    data.qvel[:] = run.qd0
    integral = np.zeros(3)
    state = np.zeros(controllers.STATE_ROWS)
    f_tool = np.zeros(3)  # the tool's contact force (world) [N]
    J = np.zeros((3, model.nv))
    Jr = np.zeros((3, model.nv))  # the tool site's angular Jacobian (world frame)
    M = np.zeros((n, n))
    force6 = np.zeros(6)
    out_x, out_f = np.zeros((S, 3)), np.zeros(S)
    out_tau, out_q = np.zeros((S, n)), np.zeros((S, n))
    objective, status, steps = 0.0, Kn.OK, 0
    for s in range(S):
        mujoco.mj_step1(model, data)  # kinematics, M, bias forces and contacts at the start
        q, qd = data.qpos.copy(), data.qvel.copy()
        p = data.site_xpos[site].copy()
        mujoco.mj_jacSite(model, data, J, Jr if ctrl.orientation else None, site)
        v = J @ qd
        n_d = task.n_d[s]
        f_m = 0.0
        if law.reads_force:
            # the contact force at this state, as our sensor samples it: MuJoCo's solve
            # of it (with the torque of the step before, which at the contact's floor
            # impedance hardly moves it); mj_step2 solves again with the new torque
            mujoco.mj_fwdActuation(model, data)
            mujoco.mj_fwdAcceleration(model, data)
            mujoco.mj_fwdConstraint(model, data)
            _tool_force(mujoco, model, data, surface, force6, f_tool)
            f_m = float(f_tool[0] * n_d[0] + f_tool[1] * n_d[1] + f_tool[2] * n_d[2])
        e, F, state = law.step(
            g, state, integral, task.x_d[s], task.xd_d[s], task.f_ff[s],
            (float(task.vt_deflection[s]), float(task.vt_force[s])), n_d,
            float(task.f_des[s]), p, v, f_m,
            law.step_inputs(ctrl, s, run.dt),
        )  # fmt: skip
        if ctrl.feedforward == Kn.FF_DESIRED:
            tau_id = task.tau_d[s]
        elif ctrl.feedforward == Kn.FF_MEASURED:
            _full_mass_matrix(mujoco, model, data, M)
            tau_id = M @ task.qdd_d[s] + data.qfrc_bias + damping * qd
        elif ctrl.feedforward == Kn.FF_GRAVITY:
            gravity_data.qpos[:] = q
            gravity_data.qvel[:] = 0.0
            mujoco.mj_forward(model, gravity_data)
            tau_id = gravity_data.qfrc_bias.copy()
        else:
            tau_id = np.zeros(n)
        null = 0.0
        if ctrl.null_space:
            _full_mass_matrix(mujoco, model, data, M)
            # with orientation on, the null space of the tool's whole pose (as sim.reference)
            J_task = np.vstack([J, Jr]) if ctrl.orientation else J
            null = posture_torque(
                M, J_task, q, qd, task.q_d[s], ctrl.null_stiffness, ctrl.null_damping
            )
        if ctrl.orientation:  # as sim.reference adds them, on MuJoCo's frames
            target = ctrl.orientation_target
            R_d = target[s] if target.shape[0] > 1 else target[0]
            null = null + orientation_torque(
                data.site_xmat[site].reshape(3, 3), Jr, qd, R_d, ctrl.orientation_stiffness,
                ctrl.orientation_damping,
            )  # fmt: skip
        if ctrl.joint_limits:
            null = null + limit_torque(
                q, qd, ctrl.limit_lo, ctrl.limit_hi, ctrl.limit_margin, ctrl.limit_stiffness,
                ctrl.limit_damping, ctrl.velocity_limit, ctrl.velocity_damping,
            )  # fmt: skip
        data.ctrl[:] = tau_id + null + J.T @ F  # eq. 15; the motors' ctrlrange clips it
        data.qfrc_applied[:] = -damping * qd  # explicit joint damping, as in our kernel
        mujoco.mj_step2(model, data)  # the contact solve and the Euler step
        fn = _tool_force(mujoco, model, data, surface, force6, f_tool)
        objective += (
            obj.w_pos[s] * np.sum((task.x_d[s] - p) ** 2)
            + obj.w_force[s] * (fn - task.f_des[s]) ** 2
        )
        out_x[s], out_f[s], out_tau[s], out_q[s] = p, fn, data.actuator_force, q
        # the task path's error, or the reference error (force tracking), as the kernel
        integral = integral + run.dt * (e if law.integrates_reference_error else task.x_d[s] - p)
        steps = s + 1
        q1, qd1 = data.qpos, data.qvel
        bad_acc = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        if bad_acc or not (np.all(np.isfinite(q1)) and np.all(np.isfinite(qd1))):
            status = Kn.NON_FINITE
        elif np.abs(q1).max() >= SINCOS_LIMIT:
            status = Kn.NON_FINITE
        elif np.abs(qd1).max() > run.max_speed:
            status = Kn.TOO_FAST
        if status != Kn.OK:
            objective = run.penalty * (2.0 - (s + 1) / task.x_d.shape[0])
            break
    k = steps
    return MujocoRun(
        objective=float(objective),
        status=Kn.STATUS_TEXT[status],
        diverged=status != Kn.OK,
        steps=k,
        x=out_x[:k],
        x_desired=task.x_d[:k].copy(),
        normal_force=out_f[:k],
        tau=out_tau[:k],
        q=out_q[:k],
        scene=scene,
        notes=list(scene.notes),
    )


@dataclass(frozen=True)
class Comparison:
    """Our kernel and MuJoCo on the same scenario and gains."""

    ours: dict[str, float]
    mujoco: dict[str, float]
    steps: int
    notes: list[str]
    ours_diverged: bool = False
    mujoco_diverged: bool = False

    @property
    def diverged(self) -> bool:
        """Either run diverged (the notes say which and why)."""
        return self.ours_diverged or self.mujoco_diverged

    def relative(self, key: str) -> float:
        a, b = self.ours[key], self.mujoco[key]
        return abs(b - a) / abs(a) if a != 0 else abs(b - a)

    def table(self) -> str:
        lines = [f"{'':24s} {'imptune':>14s} {'MuJoCo':>14s} {'rel. diff':>10s}"]
        for key, label in LABELS.items():
            lines.append(
                f"{label:24s} {self.ours[key]:14.8g} {self.mujoco[key]:14.8g} "
                f"{100 * self.relative(key):9.4f}%"
            )
        return "\n".join(lines)


LABELS = {
    "objective": "objective (eq. 17)",
    "force_peak": "force peak [N]",
    "rms_position_error": "RMS position error [m]",
}


def _figures(x: FloatArray, x_desired: FloatArray, fn: FloatArray, objective: float) -> dict:
    err = np.linalg.norm(x_desired - x, axis=1)
    return {
        "objective": float(objective),
        "force_peak": float(fn.max()) if fn.size else 0.0,
        "rms_position_error": float(np.sqrt(np.mean(err**2))) if err.size else 0.0,
    }


def compare(
    scenario: Any,
    gains: ArrayLike | None = None,
    duration: float | None = None,
    impedance: float = MIN_IMPEDANCE,
) -> Comparison:
    """Run ``scenario`` with ``gains`` in our kernel and in MuJoCo; the figures side by side.

    ``duration`` [s] cuts the run short (both sides: the same steps, the same
    objective weights); ``impedance`` is the contact's solimp impedance
    (:func:`imptune.bridges.mujoco_bridge.contact_parameters`; above the floor the
    MuJoCo contact departs from the plate law, which the figures then show).
    """
    from imptune.scenario import as_scenario
    from imptune.sim.plan import gain_rows, prepare
    from imptune.sim.rollout import simulate

    scenario = as_scenario(scenario)
    prepared = prepare(scenario)
    # what MuJoCo cannot match is refused before our kernel runs (or compiles)
    _check_plan(prepared)
    g = gain_rows(scenario, scenario.controller.gains if gains is None else gains)[0]
    scene = export_prepared(prepared, joint_damping=False, impedance=impedance)
    ours = simulate(scenario, g)
    steps = ours.steps
    if duration is not None:
        if not duration > 0:
            raise InputError("duration", f"must be > 0 s, got {duration!r}")
        steps = min(steps, max(1, round(duration / prepared.plan.run.dt)))
    theirs = run_mujoco(prepared, g, n_steps=steps, scene=scene)
    w_pos, w_force = prepared.plan.objective.w_pos, prepared.plan.objective.w_force
    k = min(steps, theirs.steps)
    # our objective over the same steps, from our recorded series (eq. 17 as the kernel sums it)
    fdes = prepared.plan.task.f_des
    ours_obj = float(
        np.sum(w_pos[:k] * np.sum((ours.x_desired[:k] - ours.x[:k]) ** 2, axis=1))
        + np.sum(w_force[:k] * (ours.normal_force[:k] - fdes[:k]) ** 2)
    )
    if ours.diverged or k == ours.planned_steps:
        ours_obj = ours.objective  # the kernel's own sum, or its divergence penalty
    notes = list(theirs.notes)
    if ours.diverged:
        notes.append(f"imptune: {ours.status}")
    if theirs.diverged:
        notes.append(f"MuJoCo: {theirs.status} at step {theirs.steps}")
    if ours.diverged or theirs.diverged:
        notes.append("a diverged run's objective is the divergence penalty")
    return Comparison(
        ours=_figures(ours.x[:k], ours.x_desired[:k], ours.normal_force[:k], ours_obj),
        mujoco=_figures(
            theirs.x[:k], theirs.x_desired[:k], theirs.normal_force[:k], theirs.objective
        ),
        steps=k,
        notes=notes,
        ours_diverged=ours.diverged,
        mujoco_diverged=theirs.diverged,
    )
