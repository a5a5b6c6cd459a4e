"""From a scenario to the arrays the kernel reads (done once per scenario)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from imptune import controllers
from imptune.controllers.gains import to_axes
from imptune.robot import closed_form_rrr as CF
from imptune.robot.model import RobotModel
from imptune.scenario import surfaces
from imptune.scenario.build import _rpy, build_robot, reachable_waypoints
from imptune.scenario.loader import ScenarioError
from imptune.scenario.plausibility import check_task, torque_limits
from imptune.scenario.schema import PlateSpec, Scenario, delay_steps
from imptune.sim import kernel as Kn
from imptune.sim import laws
from imptune.sim.joint_path import joint_path, path_torques
from imptune.sim.orientation import align_z
from imptune.sim.pose_path import pose_joint_path
from imptune.sim.trajectory import SampledPath, sample_path

FloatArray = NDArray[np.float64]

_FF = {
    "desired": Kn.FF_DESIRED,
    "measured": Kn.FF_MEASURED,
    "gravity": Kn.FF_GRAVITY,
    "none": Kn.FF_NONE,
}
_CONTACT = {"kelvin-voigt": Kn.KELVIN_VOIGT, "hunt-crossley": Kn.HUNT_CROSSLEY}
_SHAPE = {
    "plane": Kn.PLANE,
    "sphere": Kn.SPHERE,
    "cylinder": Kn.CYLINDER,
    "heightmap": Kn.HEIGHTMAP,
}
_INTEGRATOR = {"semi-implicit-euler": Kn.SEMI_IMPLICIT_EULER, "rk4": Kn.RK4}


@dataclass(frozen=True, eq=False)
class Prepared:
    """A scenario made ready to run: its robot, sampled path and kernel plan."""

    scenario: Scenario
    robot: RobotModel
    waypoints: FloatArray  # (W, 3) after any projection
    path: SampledPath
    q_d: FloatArray  # (S, n) desired joint path
    plan: Kn.KernelPlan
    notes: list[str] = field(default_factory=list)
    contact_steps: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    #: desired tool rotation (1 or S, 3, 3); with orientation control off, the start's
    #: (what the orientation metrics measure against)
    orientation_target: FloatArray = field(default_factory=lambda: np.eye(3)[None])

    @property
    def n_steps(self) -> int:
        return int(self.path.t.shape[0])


def gains_to_axes(gains: object, field_name: str = "gains") -> FloatArray:
    """(N, 3) scalar ``k, b, i`` or (N, 9) per-axis gains -> (N, 9), validated."""
    return to_axes(gains, field_name)


def gain_rows(scenario: Scenario, gains: object, field_name: str = "gains") -> FloatArray:
    """Gains of the scenario's control law -> the (N, count) rows the kernel reads, validated.

    The impedance law takes (N, 3) ``k, b, i`` or (N, 9) per-axis gains and
    runs (N, 9); every other law its own layout (:mod:`imptune.controllers`).
    """
    return controllers.kernel_rows(
        scenario.controller.law, gains, len(scenario.task.segments), field_name
    )


def _controller_law(scenario: Scenario, path: SampledPath, contact: np.ndarray) -> dict:
    """The control law's id and the per-step arrays it reads (ControllerData fields)."""
    law = controllers.law(scenario.controller.law)
    return dict(law=law.id, **law.plan(scenario, path, contact))


def contact_stiffness_notes(scenario: Scenario, robot: RobotModel, q0: FloatArray) -> list[str]:
    """A warning when the plate is too stiff or too damped for the explicit step.

    Estimated at the start pose with the end-point mass along the normal,
    ``m = 1 / (n^T J M^-1 J^T n)``; semi-implicit Euler needs ``w dt < 2`` and
    ``c dt / m < 2``, and the note fires at half of either limit.
    """
    plate, dt = scenario.plate, scenario.simulation.dt
    n = _desired_normals(plate, robot.fk(q0)[None, :])[0]  # at the start pose
    J = robot.jacobian(q0)
    try:
        m = 1.0 / float(n @ J @ np.linalg.solve(robot.mass_matrix(q0), J.T @ n))
    except (np.linalg.LinAlgError, ZeroDivisionError):
        return []
    force = max([s.force for s in scenario.task.segments] + [1.0])
    if plate.model == "kelvin-voigt":
        k, c = plate.stiffness, plate.damping_value
    else:  # linearised at the largest desired force
        p = plate.exponent
        depth = (force / plate.stiffness) ** (1.0 / p)
        k, c = p * force / depth, force * plate.damping_value
    # smoothed friction acts like a damper of mu f / v_eps below the slip speed
    c += plate.friction * force / plate.friction_velocity
    wdt, cdt = np.sqrt(k / m) * dt, c * dt / m
    if wdt < 1.0 and cdt < 1.0:
        return []
    return [
        f"plate contact is stiff for simulation.dt = {dt:g} s (omega dt = {wdt:.2f}, "
        f"c dt / m = {cdt:.2f}, limit 2 for both, end-point mass {m:.2f} kg): forces may "
        "ring or diverge; reduce simulation.dt or the plate stiffness/damping"
    ]


def plate_deflections(plate: object, force: FloatArray) -> FloatArray:
    """The plate's deflection at each step's virtual-trajectory force [m] (kernel law)."""
    model, k, p = _CONTACT[plate.model], float(plate.stiffness), float(plate.exponent)
    values = {f: laws.plate_deflection.py_func(model, k, p, f) for f in np.unique(force)}
    return np.array([values[f] for f in force], dtype=float)


def true_surface(spec: PlateSpec) -> Kn.SurfaceData:
    """The kernel's surface: the planned one moved ``true_offset`` along its normal.

    A height map moves up (world +z) by ``true_offset``.
    """
    f64 = np.ascontiguousarray
    d = float(spec.true_offset)
    normal = np.asarray(spec.normal, dtype=float)
    curved = spec.shape in ("sphere", "cylinder")
    mapped = spec.shape == "heightmap"
    return Kn.SurfaceData(
        shape=_SHAPE[spec.shape],
        normal=f64(normal),
        offset=float(normal @ np.asarray(spec.point)) + (d if spec.shape == "plane" else 0.0),
        center=f64(spec.center if curved else np.zeros(3), dtype=float),
        axis=f64(spec.axis, dtype=float),
        radius=float(spec.radius) + d if curved else 0.0,
        # 1-D without a map: its kernel then compiles no map code (sim.laws.map_contact)
        heights=f64(surfaces.padded_heights(spec) if mapped else np.zeros(0)),
        grid=f64(surfaces.heightmap_grid(spec, d) if mapped else np.zeros(5)),
        model=_CONTACT[spec.model],
        stiffness=float(spec.stiffness),
        damping=float(spec.damping_value),
        exponent=float(spec.exponent),
        friction=float(spec.friction),
        friction_speed=float(spec.friction_velocity),
    )


def sensor_data(scenario: Scenario, steps: int) -> Kn.SensorData:
    """The kernel's sensor: delays in steps and the noise record drawn from ``sensor.seed``.

    Noise is ``numpy.random.default_rng(seed).standard_normal((steps, 9))``
    scaled per column (end point, velocity, force; x, y, z each), so a seed
    gives the same record on every machine.
    """
    sensor, dt = scenario.sensor, scenario.simulation.dt
    pose = delay_steps(sensor.pose_delay, dt, "sensor.pose_delay")
    force = delay_steps(sensor.force_delay, dt, "sensor.force_delay")
    # every law but impedance shares one kernel, which reads the force sensor
    # (variable impedance ignores the reading)
    reads = scenario.controller.law != "impedance"
    if not sensor.noisy:
        return Kn.SensorData(pose, force, False, np.zeros((0, 9)), reads)
    scale = np.repeat([sensor.position_noise, sensor.velocity_noise, sensor.force_noise], 3)
    noise = np.random.default_rng(sensor.seed).standard_normal((steps, 9)) * scale
    return Kn.SensorData(pose, force, True, np.ascontiguousarray(noise), reads)


def closed_form_constants(robot: Kn.RobotData) -> FloatArray | None:
    """The robot's RRR closed-form coefficients, or None if it has no closed form."""
    # the closed form is written for D-H chains (an empty table otherwise) without
    # joint damping
    if not CF.applies.py_func(robot.dh) or np.any(robot.damping):
        return None
    K = np.zeros(CF.N_CONSTANTS)
    # run once per plan: plain Python is a millisecond, compiling it seconds
    r = robot
    CF.constants.py_func(
        r.dh, r.base_R, r.base_p, r.mass, r.com, r.inertia, r.armature, r.gravity, r.tool, K
    )
    return K


def _robot_data(robot: RobotModel) -> Kn.RobotData:
    f64 = np.ascontiguousarray
    return Kn.RobotData(
        dh=robot.packed_dh, joints=robot.packed_joints, base_R=f64(robot.base_R),
        base_p=f64(robot.base_p), mass=f64(robot.mass), com=f64(robot.com),
        inertia=f64(robot.inertia), armature=f64(robot.armature),
        gravity=f64(robot.gravity_vector), tool=f64(robot.tool), damping=f64(robot.damping),
    )  # fmt: skip


def _per_joint(value: float | list[float], n: int, field_name: str) -> FloatArray:
    """One value for every joint, or one per joint, as an (n,) array."""
    if isinstance(value, list):
        if len(value) != n:
            raise ScenarioError(f"{field_name}: needs one value per joint ({n}) or a single value")
        return np.array(value, dtype=float)
    return np.full(n, float(value))


def _three(value: float | list[float]) -> FloatArray:
    return np.array(value if isinstance(value, list) else [value] * 3, dtype=float)


def orientation_target(
    scenario: Scenario, robot: RobotModel, q0: FloatArray, n_d: FloatArray
) -> FloatArray:
    """Desired tool rotation (1 or S, 3, 3) of ``controller.orientation`` (world frame).

    "off" and "fixed": the tool frame at the start pose ``q0``; "rpy": the world
    rotation ``Rz(yaw) Ry(pitch) Rx(roll)``; "surface-normal": the start's tool
    frame turned by the smallest rotation that takes its z axis onto the surface's
    inward normal ``-n_d`` (one row for a plane, one per step on a curved surface).
    """
    c = scenario.controller
    R0 = robot.tip_pose(q0)[:3, :3]
    if c.orientation == "rpy":
        return _rpy(*np.radians(c.orientation_rpy_deg))[None]
    if c.orientation == "surface-normal":
        rows = n_d[:1] if scenario.plate.shape == "plane" else n_d
        return np.array([align_z(R0, -normal) for normal in rows])
    return R0[None]


def orientation_data(scenario: Scenario, target: FloatArray) -> dict[str, object]:
    """The kernel's orientation fields (:class:`imptune.sim.kernel.ControllerData`).

    Damping: ``controller.orientation_damping`` if given, else
    ``D = 2 zeta sqrt(K)`` per axis with ``zeta = controller.orientation_damping_ratio``
    (franka_ros' convention: a unit rotational inertia).
    """
    c = scenario.controller
    on = c.orientation != "off"
    K = _three(c.orientation_stiffness) if on else np.zeros(3)
    if c.orientation_damping is not None:
        D = _three(c.orientation_damping) if on else np.zeros(3)
    else:
        D = 2.0 * c.orientation_damping_ratio * np.sqrt(K)
    target = target if on else np.eye(3)[None]
    return {
        "orientation": on,
        "orientation_target": np.ascontiguousarray(target),
        "orientation_stiffness": K,
        "orientation_damping": D,
    }


def limit_data(c: object, robot: RobotModel) -> dict[str, object]:
    """The kernel's joint-limit fields from ``controller.joint_limit_*`` and the robot's limits."""
    f64 = np.ascontiguousarray
    on = c.joint_limit_stiffness > 0 or c.joint_limit_damping > 0 or c.velocity_limit_damping > 0
    return {
        "joint_limits": bool(on),
        "limit_lo": f64(robot.position_limits[:, 0], dtype=float),
        "limit_hi": f64(robot.position_limits[:, 1], dtype=float),
        "limit_margin": float(c.joint_limit_margin),
        "limit_stiffness": float(c.joint_limit_stiffness),
        "limit_damping": float(c.joint_limit_damping),
        "velocity_limit": f64(robot.velocity_limit, dtype=float),
        "velocity_damping": float(c.velocity_limit_damping),
    }


def _prepare(scenario: Scenario) -> Prepared:
    robot = build_robot(scenario.robot)
    n = robot.n_joints
    try:  # a description file's arm: its joints are known only now
        scenario.joint_checks(n)
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    c = scenario.controller
    if c.torque_limits is not None and len(c.torque_limits) != n:
        raise ScenarioError(f"controller.torque_limits: needs one value per joint ({n})")
    # before anything is planned or compiled: a task the arm cannot do is refused here
    check_task(scenario, robot)
    waypoints, notes = reachable_waypoints(scenario, robot)
    sim = scenario.simulation
    segs = scenario.task.segments
    durations = np.array([s.duration for s in segs])
    task = scenario.task
    path = sample_path(waypoints, durations, task.profile, sim.dt, task.final_hold)
    seg = np.minimum(path.segment, len(segs) - 1)
    moving = path.segment < len(segs)
    contact = np.array([s.contact for s in segs])[seg] & moving
    path = _onto_surface(scenario.plate, path, contact, sim.dt)
    try:
        q_d, qd_d, qdd_d = joint_path(robot, path.x, path.xd, path.xdd, sim.dt, task.elbow)
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    n_d = _desired_normals(scenario.plate, path.x)
    R_target = orientation_target(scenario, robot, q_d[0], n_d)
    if c.orientation != "off":  # the joint path takes the desired rotation too
        try:
            q_d, qd_d, qdd_d = pose_joint_path(
                robot, path.x, R_target, q_d[0], sim.dt, path.segment
            )
        except ValueError as err:
            raise ScenarioError(str(err)) from None
    tau_d = path_torques(robot, q_d, qd_d, qdd_d)

    force = np.array([s.force for s in segs])[seg] * contact
    counts = np.array([s.counts_force for s in segs])[seg] & moving
    use_ff = c.force_feedforward and scenario.task.force_method == "feedforward"
    f_ff = -(force * use_ff)[:, None] * n_d
    vt_force = force * (scenario.task.force_method == "virtual-trajectory")

    o = scenario.objective
    t_end = np.inf if o.t_end is None else o.t_end
    window = (path.t >= o.t_start - 1e-12) & (path.t < t_end - 1e-12)
    # 'sum' of samples every T_s: each step stands for dt / T_s of a sample
    if o.reduction == "integral":
        scale = sim.dt
    else:
        scale = 1.0 if o.sample_period is None else sim.dt / o.sample_period
    unit2 = 1.0 if o.position_unit == "m" else 1.0e6
    w_pos = window * (o.position_weight * unit2 * scale)
    w_force = (window & counts) * (o.force_weight * scale)

    # the description file's effort limits unless the scenario gives its own (D-H: none)
    limits = torque_limits(scenario, robot)
    null_k = _per_joint(c.null_space_stiffness, n, "controller.null_space_stiffness")
    null_d = _per_joint(c.null_space_damping, n, "controller.null_space_damping")
    f64 = np.ascontiguousarray
    plate = scenario.plate
    robot_data = _robot_data(robot)
    table = closed_form_constants(robot_data)
    if c.orientation != "off":
        table = None  # the closed form has no tool rotation: the generic path runs
    plan = Kn.KernelPlan(
        robot=robot_data,
        task=Kn.TaskData(
            x_d=f64(path.x), q_d=f64(q_d), xd_d=f64(path.xd), qdd_d=f64(qdd_d), tau_d=f64(tau_d),
            f_ff=f64(f_ff), f_des=f64(force.astype(float)),
            vt_force=f64(vt_force.astype(float)),
            vt_deflection=f64(plate_deflections(plate, vt_force)), n_d=f64(n_d),
        ),
        surface=true_surface(plate),
        controller=Kn.ControllerData(
            feedforward=_FF[c.feedforward], torque_limit=f64(limits),
            null_space=bool(np.any(null_k) or np.any(null_d)), null_stiffness=null_k,
            null_damping=null_d, **_controller_law(scenario, path, contact),
            **orientation_data(scenario, R_target), **limit_data(c, robot),
        ),
        objective=Kn.ObjectiveData(
            w_pos=f64(w_pos.astype(float)), w_force=f64(w_force.astype(float))
        ),
        run=Kn.RunData(
            dt=float(sim.dt), integrator=_INTEGRATOR[sim.integrator],
            max_speed=float(sim.max_joint_speed), penalty=float(sim.divergence_penalty),
            q0=f64(q_d[0]), qd0=np.zeros(n),
        ),
        sensor=sensor_data(scenario, path.t.shape[0]),
        closed_form=table if table is not None else np.zeros(0),
        dynamics=Kn.CLOSED_FORM if table is not None else Kn.GENERIC,
    )  # fmt: skip
    notes = notes + contact_stiffness_notes(scenario, robot, q_d[0])
    return Prepared(scenario, robot, waypoints, path, q_d, plan, notes, contact, R_target)


def _onto_surface(
    plate: PlateSpec, path: SampledPath, contact: np.ndarray, dt: float
) -> SampledPath:
    """The path with its contact steps laid onto a curved surface (planes: unchanged).

    Between waypoints the path is a straight chord, which would cut into a
    sphere or cylinder; in contact the task is to follow the surface.
    """
    if plate.shape == "plane" or not contact.any():
        return path
    if plate.shape == "heightmap":
        _on_the_grid(plate, path.x[contact])
    # a leg: consecutive contact steps of one task segment (no difference across a waypoint
    # or a gap between contact stretches)
    idx = np.flatnonzero(contact)
    breaks = (np.diff(idx) != 1) | (np.diff(path.segment[idx]) != 0)
    legs = np.r_[0, np.cumsum(breaks)]
    try:
        xs, vs, acc = surfaces.project(
            plate, path.x[contact], path.xd[contact], path.xdd[contact], dt, legs
        )
    except ValueError as err:
        raise ScenarioError(f"task.waypoints: {err}") from None
    x, xd, xdd = path.x.copy(), path.xd.copy(), path.xdd.copy()
    x[contact], xd[contact], xdd[contact] = xs, vs, acc
    return dataclasses.replace(path, x=x, xd=xd, xdd=xdd)


def _on_the_grid(plate: PlateSpec, x: np.ndarray) -> None:
    """A contact path must stay over the height map's nodes (beyond them it is level)."""
    x0, y0, _ = plate.point
    rows, cols = len(plate.heights), len(plate.heights[0])
    hi = (x0 + (cols - 1) * plate.spacing[0], y0 + (rows - 1) * plate.spacing[1])
    tol = 1e-9
    outside = (x[:, 0] < x0 - tol) | (x[:, 0] > hi[0] + tol)
    outside |= (x[:, 1] < y0 - tol) | (x[:, 1] > hi[1] + tol)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise ScenarioError(
            f"task.waypoints: the contact path leaves the height map's grid at "
            f"{np.round(x[k], 4).tolist()} (x in [{x0:g}, {hi[0]:g}], y in [{y0:g}, {hi[1]:g}] m)"
        )


def _desired_normals(plate: PlateSpec, x: np.ndarray) -> np.ndarray:
    """Outward normal of the planned surface at each desired point (S, 3)."""
    if plate.shape == "plane":
        return np.tile(np.asarray(plate.normal, dtype=float), (len(x), 1))
    try:
        return surfaces.depth_normal(plate, x)[1]
    except ValueError as err:
        raise ScenarioError(f"task.waypoints: {err}") from None


@lru_cache(maxsize=16)
def _prepare_cached(key: str) -> Prepared:
    return _prepare(Scenario.model_validate_json(key))


def prepare(scenario: Scenario) -> Prepared:
    """Prepared form of a scenario (cached: optimisers call this every batch)."""
    return _prepare_cached(scenario.model_dump_json())


#: sections a world may change: the plant (plate, payload); the rest is the controller's
_PLANT = {"plate", "sensor", "uncertainty", "name", "description"}


def prepare_world(nominal: Scenario, world: Scenario) -> Prepared:
    """The nominal scenario's controller and task acting on the plant of ``world``.

    The controller plans with what it knows, the nominal scenario: the path, the
    inverse-dynamics feed-forward, the eq. 16 force direction and the virtual
    trajectory's deflection all come from ``nominal``. The plant simulated is
    ``world``'s: its surface (stiffness, damping, ``true_offset``, normal,
    friction), its robot's masses (``robot.payload_mass``) and its sensors. Everything else
    must be equal.

    Raises
    ------
    ValueError
        when ``world`` differs from ``nominal`` outside the plant.
    """
    return _prepare_world_cached(nominal.model_dump_json(), world.model_dump_json())


def _controller_part(scenario: Scenario) -> dict:
    data = scenario.model_dump(mode="json", exclude=_PLANT)
    data["robot"].pop("payload_mass")
    return data


@lru_cache(maxsize=64)
def _prepare_world_cached(nominal_json: str, world_json: str) -> Prepared:
    nominal = Scenario.model_validate_json(nominal_json)
    world = Scenario.model_validate_json(world_json)
    ours, theirs = _controller_part(nominal), _controller_part(world)
    differ = sorted(k for k in ours if ours[k] != theirs[k])
    if differ:
        raise ValueError(
            f"world: differs from the nominal scenario in {', '.join(differ)}; a world may "
            "change only the plant (plate and robot.payload_mass)"
        )
    base = prepare(nominal)
    robot = build_robot(world.robot)
    robot_data = _robot_data(robot)
    table = closed_form_constants(robot_data)
    if world.controller.orientation != "off":
        table = None  # as in _prepare
    plan = base.plan._replace(
        robot=robot_data,
        sensor=sensor_data(world, base.n_steps),
        surface=true_surface(world.plate),
        closed_form=table if table is not None else np.zeros(0),
        dynamics=Kn.CLOSED_FORM if table is not None else Kn.GENERIC,
    )
    notes = [n for n in base.notes if not n.startswith("plate contact is stiff")]
    notes += contact_stiffness_notes(world, robot, base.q_d[0])
    return Prepared(world, robot, base.waypoints, base.path, base.q_d, plan, notes,
                    base.contact_steps, base.orientation_target)  # fmt: skip
