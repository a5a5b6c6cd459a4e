"""Tuned gains in the conventions of the controllers people run on robots.

Our controller renders, along each axis ``a`` of the task frame (world x, y, z),

    F_a = K_a e_a + B_a e_dot_a + I_a int(e_a) dt   (+ feed-forward)

with stiffness ``K`` [N/m], damping ``B`` [N s/m] and integral gain ``I``
[N/(m s)], and no inertia shaping: the closed loop along ``a`` is
``m_a x'' + B_a x' + K_a x = F`` where ``m_a`` is the arm's apparent (effective)
mass at the end point along ``a``, ``m_a = 1 / (e_a^T J M^-1 J^T e_a)``
(Khatib's operational-space inertia seen by a force along ``e_a``). Its damping
ratio is ``zeta_a = B_a / (2 sqrt(K_a m_a))``.

Each target states its damping differently; the conversions (each one inverted
by :func:`read_gains`, which the tests use for the round trip):

``franka``
    franka_ros ``CartesianImpedanceExampleController`` (dynamic_reconfigure
    ``compliance_param``): ``translational_stiffness`` is ``K`` [N/m] (one scalar
    for x, y and z, range 0..400 in its cfg); the damping is fixed by the
    controller at ``2 sqrt(K)`` [N s/m] (its "damping ratio = 1", for a unit
    mass). Our ``B`` cannot be set and is reported against ``2 sqrt(K)``.
``ros2-admittance``
    ros2_controllers ``admittance_controller`` parameters ``admittance.mass``,
    ``admittance.stiffness``, ``admittance.damping_ratio`` (6 values: x, y, z,
    rx, ry, rz) with its definition ``zeta = D / (2 sqrt(M S))``. We write
    ``M = m_a`` (so the admittance renders the same second-order loop as our
    impedance), ``S = K``, ``zeta = B / (2 sqrt(K m_a))``.
``robosuite``
    robosuite ``OSC_POSITION`` controller config: ``kp`` and ``damping_ratio``
    with ``kd = 2 sqrt(kp) damping_ratio``, and the command force is
    ``Lambda (kp e + kd e_dot)`` (operational-space decoupling). Hence
    ``kp = K / m_a`` [1/s^2] and ``damping_ratio = B / (2 sqrt(K m_a))``.
``isaaclab``
    Isaac Lab ``OperationalSpaceControllerCfg`` with
    ``inertial_dynamics_decoupling=False``, where the command wrench is
    ``p e + d e_dot`` directly and ``d = 2 sqrt(p) motion_damping_ratio_task``:
    ``motion_stiffness_task = K`` [N/m], ``motion_damping_ratio_task = B / (2 sqrt(K))``.
``yaml`` / ``json``
    Our own gains with units, the apparent mass and the damping ratio.

None of these controllers has an integral term: ``I`` is dropped with a warning
in the file (and in :attr:`Export.warnings`) whenever it is not zero.
"""

from __future__ import annotations

import ast
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.errors import InputError, real_array
from imptune.scenario.schema import Scenario

__all__ = [
    "FORMATS",
    "Export",
    "Gains",
    "apparent_mass",
    "export_gains",
    "read_gains",
]

FloatArray = NDArray[np.float64]
AXES = "xyz"
FRANKA_STIFFNESS_RANGE = (0.0, 400.0)  # franka_ros compliance_param.cfg
ROBOSUITE_KP_LIMITS = (0.0, 300.0)  # robosuite's default kp_limits


@dataclass(frozen=True)
class Gains:
    """Our gains per task axis x, y, z: stiffness [N/m], damping [N s/m], integral [N/(m s)]."""

    stiffness: tuple[float, float, float]
    damping: tuple[float, float, float]
    integral: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_vector(cls, gains: ArrayLike) -> Gains:
        """From ``k, b, i`` (3 values) or the 9 per-axis ``kx ky kz bx by bz ix iy iz``."""
        g = np.asarray(gains, dtype=float).reshape(-1)
        if g.size == 3:
            g = np.repeat(g, 3)
        if g.size != 9:
            raise ValueError(f"gains: expected 3 values (k, b, i) or 9 per-axis, got {g.size}")
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"gains: must be finite and >= 0, got {g.tolist()}")
        return cls(tuple(g[0:3]), tuple(g[3:6]), tuple(g[6:9]))  # type: ignore[arg-type]

    @property
    def K(self) -> FloatArray:
        return np.array(self.stiffness)

    @property
    def B(self) -> FloatArray:
        return np.array(self.damping)

    @property
    def I(self) -> FloatArray:  # noqa: E743 - the integral gain's name in the paper
        return np.array(self.integral)

    @property
    def isotropic(self) -> bool:
        return bool(np.ptp(self.K) == 0 and np.ptp(self.B) == 0 and np.ptp(self.I) == 0)


@dataclass
class Export:
    """A written export: the file text, the parameters in the target's names, warnings."""

    format: str
    text: str
    parameters: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    mass: FloatArray | None = None


# ------------------------------------------------------------------ apparent mass
def apparent_mass(scenario: Scenario, waypoint: int | None = None) -> FloatArray:
    """Apparent end-point mass along world x, y, z [kg] at a waypoint of the task.

    ``m_a = 1 / (e_a^T J M^-1 J^T e_a)`` at the joint angles placing the end point at
    the waypoint (default: the first one in contact with the plate, else the first).

    Raises
    ------
    ValueError
        If the waypoint index is out of range or the arm is singular there.
    """
    from imptune.robot.inverse_kinematics import inverse_kinematics
    from imptune.scenario.build import build_robot, reachable_waypoints

    robot = build_robot(scenario.robot)
    points, _ = reachable_waypoints(scenario, robot)
    if waypoint is None:
        contact = [k for k, s in enumerate(scenario.task.segments) if s.contact]
        waypoint = contact[0] if contact else 0
    if not 0 <= waypoint < len(points):
        raise ValueError(f"waypoint: must be in 0..{len(points) - 1}, got {waypoint}")
    q = inverse_kinematics(robot, points[waypoint], scenario.task.elbow)
    J = robot.jacobian(q)
    mobility = J @ np.linalg.solve(robot.mass_matrix(q), J.T)  # inverse of Lambda
    diagonal = np.diag(mobility)
    if np.any(diagonal <= 1e-12):
        raise ValueError(
            f"the arm is singular at waypoint {waypoint}: no apparent mass along some axis"
        )
    return 1.0 / diagonal


def _check_mass(mass: ArrayLike) -> FloatArray:
    m = real_array(mass, "mass").reshape(-1)  # text or complex values are refused
    if m.size == 1:
        m = np.repeat(m, 3)
    if m.size != 3 or not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise InputError("mass", f"expected 1 or 3 positive masses [kg], got {m.tolist()}")
    return m


def _zeta(B: FloatArray, K: FloatArray, m: FloatArray) -> FloatArray:
    """Damping ratio ``B / (2 sqrt(K m))``; ``inf`` for ``K = 0`` with ``B > 0``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = B / (2.0 * np.sqrt(K * m))
    return np.where((K == 0) & (B == 0), 0.0, z)


def _no_integral(g: Gains, target: str) -> list[str]:
    if np.any(g.I != 0):
        return [
            f"{target} has no integral term: the integral gain i = "
            f"{', '.join(f'{v:g}' for v in g.I)} N/(m s) is dropped; the steady force error it "
            "removed in our simulation will remain"
        ]
    return []


def _one_scalar(values: FloatArray, what: str, target: str) -> float:
    if np.ptp(values) != 0:
        raise ValueError(
            f"{target}: {what} is one scalar for x, y and z; the gains differ per axis "
            f"({values.tolist()}); export per-axis gains to ros2-admittance, robosuite, "
            "isaaclab, yaml or json"
        )
    return float(values[0])


def _finite_list(values: FloatArray) -> list[float]:
    return [float(v) for v in values]


# ------------------------------------------------------------------ formats
def _franka(g: Gains, m: FloatArray | None) -> tuple[dict[str, Any], list[str], list[str]]:
    target = "franka_ros CartesianImpedanceExampleController"
    K = _one_scalar(g.K, "translational_stiffness", target)
    B = _one_scalar(g.B, "the damping", target)
    params = {
        "translational_stiffness": K,
        "rotational_stiffness": 20.0,  # franka_ros' default; we do not tune orientation
        "nullspace_stiffness": 0.0,  # franka_ros' default
    }
    implied = 2.0 * math.sqrt(K)
    warnings = _no_integral(g, target)
    if not math.isclose(implied, B, rel_tol=0.01):
        warnings.append(
            f"franka_ros fixes the damping at 2 sqrt(K) = {implied:.4g} N s/m; our tuned damping "
            f"b = {B:.4g} N s/m cannot be set there (the loop will be "
            f"{'more' if implied > B else 'less'} damped than tuned)"
        )
    lo, hi = FRANKA_STIFFNESS_RANGE
    if not lo <= K <= hi:
        warnings.append(
            f"translational_stiffness = {K:g} N/m is outside franka_ros' dynamic_reconfigure "
            f"range {lo:g}..{hi:g} N/m; widen the range in compliance_param.cfg or it is clipped"
        )
    notes = [
        "franka_ros cartesian_impedance_example_controller, dynamic_reconfigure compliance_param",
        "load with: rosrun dynamic_reconfigure dynparam load "
        "/cartesian_impedance_example_controller/dynamic_reconfigure_compliance_param_node FILE",
        "translational_stiffness = our k [N/m]; franka_ros damping = 2 sqrt(k) [N s/m]",
        f"our tuned damping b = {B:.6g} N s/m; 2 sqrt(k) = {implied:.6g} N s/m",
        "rotational/nullspace stiffness: franka_ros defaults (our 3-DOF task has no orientation)",
    ]
    return params, warnings, notes


def _franka_read(p: Mapping[str, Any], m: FloatArray | None) -> Gains:
    K = float(p["translational_stiffness"])
    return Gains.from_vector([K, 2.0 * math.sqrt(K), 0.0])


def _ros2(g: Gains, m: FloatArray | None) -> tuple[dict[str, Any], list[str], list[str]]:
    assert m is not None
    zeta = _zeta(g.B, g.K, m)
    params = {
        "admittance_controller": {
            "ros__parameters": {
                "admittance": {
                    "selected_axes": [True, True, True, False, False, False],
                    "mass": [*_finite_list(m), 1.0, 1.0, 1.0],
                    "stiffness": [*_finite_list(g.K), 0.0, 0.0, 0.0],
                    "damping_ratio": [*_finite_list(zeta), 1.0, 1.0, 1.0],
                }
            }
        }
    }
    warnings = _no_integral(g, "ros2_controllers admittance_controller")
    if np.any(~np.isfinite(zeta)):
        raise ValueError(
            "ros2-admittance: a zero stiffness with non-zero damping has no damping ratio "
            "(zeta = D / (2 sqrt(M S)) is infinite); the admittance controller cannot express it"
        )
    notes = [
        "ros2_controllers admittance_controller: the 'admittance' block of its parameters",
        "merge into your controller YAML (joints, kinematics, ft_sensor, ... are yours)",
        "zeta = D / (2 sqrt(M S)) (admittance_controller_parameters.yaml)",
        "mass = our arm's apparent end-point mass along x, y, z [kg], stiffness = our k [N/m],",
        "damping_ratio = our b / (2 sqrt(k m)): the admittance renders our closed loop",
        "rx, ry, rz: not selected (our 3-DOF task has no orientation)",
    ]
    return params, warnings, notes


def _ros2_read(p: Mapping[str, Any], m: FloatArray | None) -> Gains:
    a = p["admittance_controller"]["ros__parameters"]["admittance"]
    M = np.array(a["mass"][:3], dtype=float)
    S = np.array(a["stiffness"][:3], dtype=float)
    zeta = np.array(a["damping_ratio"][:3], dtype=float)
    D = 2.0 * zeta * np.sqrt(M * S)
    return Gains.from_vector(np.concatenate((S, D, np.zeros(3))))


def _robosuite(g: Gains, m: FloatArray | None) -> tuple[dict[str, Any], list[str], list[str]]:
    assert m is not None
    kp = g.K / m
    zeta = _zeta(g.B, g.K, m)
    if np.any(~np.isfinite(zeta)):
        raise ValueError(
            "robosuite: a zero stiffness with non-zero damping has no damping ratio "
            "(kd = 2 sqrt(kp) damping_ratio); robosuite's OSC cannot express it"
        )
    lo, hi = ROBOSUITE_KP_LIMITS
    notes = [
        "robosuite OSC_POSITION controller config (controllers/config/.../osc_position.json)",
        "kd = 2 sqrt(kp) damping_ratio; force = Lambda (kp e + kd e_dot)",
        "kp = our k / m, damping_ratio = our b / (2 sqrt(k m)), m = apparent end-point mass",
        "Lambda varies with the pose: the match is exact where m was taken",
    ]
    params = {
        "type": "OSC_POSITION",
        "input_max": 1,
        "input_min": -1,
        "output_max": [0.05, 0.05, 0.05],
        "output_min": [-0.05, -0.05, -0.05],
        "kp": _finite_list(kp),
        "damping_ratio": _finite_list(zeta),
        "impedance_mode": "fixed",
        "kp_limits": [lo, hi],
        "damping_ratio_limits": [0, 10],
        "position_limits": None,
        "orientation_limits": None,
        "uncouple_pos_ori": True,
        "input_type": "delta",
        "input_ref_frame": "base",
        "interpolation": None,
        "ramp_ratio": 0.2,
    }
    warnings = _no_integral(g, "robosuite OSC")
    if np.any(kp > hi):
        warnings.append(
            f"kp = {np.round(kp, 4).tolist()} exceeds robosuite's default kp_limits "
            f"{lo:g}..{hi:g} (used only by its variable impedance modes)"
        )
    return params, warnings, notes


def _robosuite_read(p: Mapping[str, Any], m: FloatArray | None) -> Gains:
    assert m is not None
    kp = np.array(p["kp"][:3], dtype=float)
    zeta = np.array(p["damping_ratio"][:3], dtype=float)
    kd = 2.0 * np.sqrt(kp) * zeta
    return Gains.from_vector(np.concatenate((kp * m, kd * m, np.zeros(3))))


def _isaaclab(g: Gains, m: FloatArray | None) -> tuple[dict[str, Any], list[str], list[str]]:
    zeta = _zeta(g.B, g.K, np.ones(3))
    if np.any(~np.isfinite(zeta)):
        raise ValueError(
            "isaaclab: a zero stiffness with non-zero damping has no damping ratio "
            "(d = 2 sqrt(p) motion_damping_ratio_task)"
        )
    params = {
        "target_types": ["pose_abs"],
        "impedance_mode": "fixed",
        "inertial_dynamics_decoupling": False,
        "partial_inertial_dynamics_decoupling": False,
        "gravity_compensation": True,
        "motion_control_axes_task": [1, 1, 1, 0, 0, 0],
        "motion_stiffness_task": [*_finite_list(g.K), 0.0, 0.0, 0.0],
        "motion_damping_ratio_task": [*_finite_list(zeta), 1.0, 1.0, 1.0],
        "nullspace_control": "none",
    }
    notes = [
        "Isaac Lab OperationalSpaceControllerCfg",
        "inertial_dynamics_decoupling=False: wrench = p e + d e_dot, d = 2 sqrt(p) zeta",
        "motion_stiffness_task = our k [N/m], motion_damping_ratio_task = our b / (2 sqrt(k))",
        "gravity_compensation=True stands for our inverse-dynamics feed-forward",
        "rotation axes: not controlled (our 3-DOF task has no orientation)",
    ]
    return params, _no_integral(g, "Isaac Lab OSC"), notes


def _isaaclab_read(p: Mapping[str, Any], m: FloatArray | None) -> Gains:
    K = np.array(p["motion_stiffness_task"][:3], dtype=float)
    zeta = np.array(p["motion_damping_ratio_task"][:3], dtype=float)
    return Gains.from_vector(np.concatenate((K, 2.0 * np.sqrt(K) * zeta, np.zeros(3))))


def _plain(g: Gains, m: FloatArray | None) -> tuple[dict[str, Any], list[str], list[str]]:
    params: dict[str, Any] = {
        "controller": (
            "imptune impedance: F = k (x_r - p) + b (xd_d - v) + i int(x_d - p) dt + F_ff"
        ),
        "units": {"stiffness": "N/m", "damping": "N s/m", "integral": "N/(m s)", "mass": "kg"},
        "stiffness": dict(zip(AXES, _finite_list(g.K), strict=True)),
        "damping": dict(zip(AXES, _finite_list(g.B), strict=True)),
        "integral": dict(zip(AXES, _finite_list(g.I), strict=True)),
    }
    if m is not None:
        params["apparent_mass"] = dict(zip(AXES, _finite_list(m), strict=True))
        params["damping_ratio"] = dict(zip(AXES, _finite_list(_zeta(g.B, g.K, m)), strict=True))
    notes = ["imptune gains per task axis (world x, y, z), SI units"]
    return params, [], notes


def _plain_read(p: Mapping[str, Any], m: FloatArray | None) -> Gains:
    vec = [p[key][a] for key in ("stiffness", "damping", "integral") for a in AXES]
    return Gains.from_vector(vec)


def _dump_yaml(params: Mapping[str, Any]) -> str:
    import yaml

    class Dumper(yaml.SafeDumper):
        """Block mappings, lists on one line (``mass: [3.3, 2.6, ...]``) as ROS files have."""

    def flow_list(dumper: yaml.SafeDumper, data: list[Any]) -> Any:
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True)

    Dumper.add_representer(list, flow_list)
    return yaml.dump(dict(params), Dumper=Dumper, sort_keys=False, width=1000)


def _load_yaml(text: str) -> Any:
    import yaml

    return yaml.safe_load(text)


def _dump_python(params: Mapping[str, Any]) -> str:
    args = "".join(f"    {key}={value!r},\n" for key, value in params.items())
    return (
        "from isaaclab.controllers import OperationalSpaceControllerCfg\n\n"
        f"osc_cfg = OperationalSpaceControllerCfg(\n{args})\n"
    )


def _load_python(text: str) -> dict[str, Any]:
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") == (
            "OperationalSpaceControllerCfg"
        ):
            return {kw.arg: ast.literal_eval(kw.value) for kw in node.keywords if kw.arg}
    raise ValueError("no OperationalSpaceControllerCfg(...) call in the file")


@dataclass(frozen=True)
class _Format:
    build: Callable[[Gains, FloatArray | None], tuple[dict[str, Any], list[str], list[str]]]
    read: Callable[[Mapping[str, Any], FloatArray | None], Gains]
    dump: Callable[[Mapping[str, Any]], str]
    load: Callable[[str], Any]
    comment: str
    needs_mass: bool
    suffix: str


def _dump_json(params: Mapping[str, Any]) -> str:
    return json.dumps(params, indent=2) + "\n"


#: Export formats: name -> how to build, write and read back the target's parameters.
FORMATS: dict[str, _Format] = {
    "franka": _Format(_franka, _franka_read, _dump_yaml, _load_yaml, "#", False, ".yaml"),
    "ros2-admittance": _Format(_ros2, _ros2_read, _dump_yaml, _load_yaml, "#", True, ".yaml"),
    "robosuite": _Format(_robosuite, _robosuite_read, _dump_json, json.loads, "", True, ".json"),
    "isaaclab": _Format(_isaaclab, _isaaclab_read, _dump_python, _load_python, "#", False, ".py"),
    "yaml": _Format(_plain, _plain_read, _dump_yaml, _load_yaml, "#", False, ".yaml"),
    "json": _Format(_plain, _plain_read, _dump_json, json.loads, "", False, ".json"),
}


def _format(name: str) -> _Format:
    try:
        return FORMATS[name]
    except KeyError:
        raise InputError("format", f"unknown {name!r}; allowed: {', '.join(FORMATS)}") from None


def export_gains(
    gains: Gains | ArrayLike,
    format: str,
    *,
    scenario: Scenario | None = None,
    mass: ArrayLike | None = None,
    source: Mapping[str, Any] | None = None,
) -> Export:
    """Write gains in a target controller's parameters and damping convention.

    Parameters
    ----------
    gains : Gains or (3,) k, b, i or (9,) per-axis gains
    format : one of :data:`FORMATS`
    scenario : where the apparent end-point mass comes from (see :func:`apparent_mass`)
    mass : (1,) or (3,) apparent mass [kg] to use instead (``--mass``)
    source : facts about where the gains come from, written into the file's header

    Returns
    -------
    Export
        ``text`` to write, ``parameters`` in the target's names, ``warnings`` (also
        in the file: what the target cannot represent).

    Raises
    ------
    ValueError
        On an unknown format, bad gains, or a target that cannot express them.
    """
    fmt = _format(format)
    if scenario is not None and scenario.controller.law != "impedance":
        raise InputError(
            "controller.law",
            "export writes impedance gains (k, b, i) in a target's convention; the "
            f"scenario's law is {scenario.controller.law!r} (docs/controllers.md)",
        )
    g = gains if isinstance(gains, Gains) else Gains.from_vector(gains)
    m = None
    if mass is not None:
        m = _check_mass(mass)
    elif scenario is not None:
        m = apparent_mass(scenario)
    if fmt.needs_mass and m is None:
        raise InputError(
            "format", f"{format} needs the arm's apparent mass; give `scenario` or `mass`"
        )
    params, warnings, notes = fmt.build(g, m)
    header = [f"imptune export --format {format}", *notes]
    if m is not None:
        where = "given by --mass" if mass is not None else f"scenario {scenario.name!r}"
        header.append(
            f"apparent end-point mass x, y, z = {', '.join(f'{v:.4g}' for v in m)} kg ({where})"
        )
    header.append(
        "our gains: k = "
        + ", ".join(f"{v:.6g}" for v in g.K)
        + " N/m; b = "
        + ", ".join(f"{v:.6g}" for v in g.B)
        + " N s/m; i = "
        + ", ".join(f"{v:.6g}" for v in g.I)
        + " N/(m s)"
    )
    for key, value in (source or {}).items():
        header.append(f"{key}: {value}")
    header += [f"WARNING: {w}" for w in warnings]
    if fmt.comment:
        text = "".join(f"{fmt.comment} {line}\n" for line in header) + fmt.dump(params)
    else:  # JSON has no comments: the notes go under a key the readers ignore
        params = {**params, "imptune": {"notes": header}}
        text = fmt.dump(params)
    return Export(format, text, params, warnings, m)


def read_gains(text: str, format: str, *, mass: ArrayLike | None = None) -> Gains:
    """Read gains back from an exported file, converting its convention to our K, B.

    The inverse of :func:`export_gains` (``mass`` must be the one used there for
    ``ros2-admittance`` it is in the file; for ``robosuite`` pass it). Targets
    without an integral gain read back ``i = 0``; franka_ros reads back its own
    damping ``2 sqrt(k)``.
    """
    fmt = _format(format)
    params = fmt.load(text)
    m = None if mass is None else _check_mass(mass)
    if format == "robosuite" and m is None:
        raise ValueError("robosuite: reading kp back into N/m needs the apparent mass")
    return fmt.read(params, m)


def gains_from_results(data: Mapping[str, Any]) -> tuple[FloatArray, Sequence[Any]]:
    """Best gains and scenario dict of an ``imptune optimize`` ``results.json``."""
    try:
        return np.asarray(data["best_gains"], dtype=float), data["scenario"]
    except (KeyError, TypeError, ValueError):
        raise InputError(
            "results",
            "not an imptune optimize results.json (needs 'best_gains' and 'scenario')",
        ) from None
