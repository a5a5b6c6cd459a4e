"""The scenario: everything a simulation needs, validated on load.

A scenario is a frozen pydantic model read from TOML. Lengths are in metres,
angles in degrees *in the file only* (``*_deg`` keys), forces in newtons,
times in seconds. Every quantity the paper leaves open is a field here with
a documented default (see docs/assumptions.md).
"""

from __future__ import annotations

import math
import statistics
from typing import Annotated, Literal

from pydantic import (
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)

from imptune.controllers import LAWS, check_count, law
from imptune.controllers import variable_impedance as variable
from imptune.controllers.gains import layout_for
from imptune.robot.presets import PRESET_JOINTS, PRESETS
from imptune.scenario.metrics import METRIC_NAMES, STABILITY_METRICS, is_metric
from imptune.scenario.shapes import SHAPES

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Vec3Pos = Annotated[list[NonNegFloat], Field(min_length=3, max_length=3)]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class LinkSpec(_Spec):
    """One link and the revolute joint that drives it (standard D-H row)."""

    a: float = 0.0  # [m]
    alpha_deg: float = 0.0
    d: float = 0.0  # [m]
    theta_offset_deg: float = 0.0
    mass: NonNegFloat
    shape: Literal["rod", "custom"] = "rod"
    #: rod only: 0 is a slender rod; > 0 a solid cylinder of that radius [m]
    radius: NonNegFloat = 0.0
    #: custom only: COM in the link's D-H frame [m] and inertia about the COM [kg m^2]
    com: Vec3 | None = None
    inertia: Annotated[list[Vec3], Field(min_length=3, max_length=3)] | None = None
    armature: NonNegFloat = 0.0  # [kg m^2]

    @model_validator(mode="after")
    def _shape_fields(self) -> LinkSpec:
        if self.shape == "custom" and (self.com is None or self.inertia is None):
            raise ValueError("shape = 'custom' needs both 'com' and 'inertia'")
        if self.shape == "rod" and (self.com is not None or self.inertia is not None):
            raise ValueError(
                "shape = 'rod' derives 'com' and 'inertia'; remove them or use 'custom'"
            )
        return self


class RobotSpec(_Spec):
    """A preset by name, the links spelled out, or a description file."""

    preset: Literal[tuple(PRESETS)] | None = None
    name: str = "custom"
    links: list[LinkSpec] | None = None
    #: a URDF (.urdf) or MJCF (.xml, .mjcf) file; relative paths are taken from
    #: the scenario file's folder when loaded from a file
    file: str | None = None
    #: file only: the link whose frame is the robot's frame 0 (default: the root)
    base_link: str | None = None
    #: file only: the link whose frame is the last frame (default: the file's last link)
    tip_link: str | None = None
    #: file only: what the chain may model differently from the file, refused unless
    #: named here: "mimic" (a mimic joint on the chain moves on its own), "base-off-path"
    #: (base_link fixed to a link of the path to the tip, not on it); None: nothing
    allow: list[Literal["mimic", "base-off-path"]] | None = None
    gravity: Vec3 = [0.0, 0.0, -9.81]  # [m/s^2]
    base_position: Vec3 = [0.0, 0.0, 0.0]  # [m]
    base_rpy_deg: Vec3 = [0.0, 0.0, 0.0]
    tool: Vec3 = [0.0, 0.0, 0.0]  # end point in the last frame (D-H frame n, tip link) [m]
    #: a point mass carried at the tool point, part of the last link [kg]; it
    #: moves the last link's mass, centre of mass and inertia (parallel axes)
    payload_mass: NonNegFloat = 0.0

    @model_validator(mode="after")
    def _preset_or_links(self) -> RobotSpec:
        given = [k for k in ("preset", "links", "file") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of 'preset', 'links' or 'file'")
        if self.links is not None and len(self.links) < 1:
            raise ValueError("'links' needs at least one link")
        if self.file is None:
            for key in ("base_link", "tip_link"):
                if getattr(self, key) is not None:
                    raise ValueError(f"'{key}' names a link of a description file: give 'file'")
            if self.allow:
                raise ValueError("allow: is about a description file: give 'file'")
        return self


def _unit(v: list[float]) -> list[float]:
    norm = math.sqrt(sum(c * c for c in v))
    if norm < 1e-12:
        raise ValueError("must be a non-zero vector")
    if abs(norm - 1.0) <= 1e-15:
        # already unit (to rounding): dividing again would change the last
        # bits, and a saved scenario would not load as the same scenario
        return list(v)
    return [c / norm for c in v]


class PlateSpec(_Spec):
    """The surface the end point presses on (a plane by default), with compliant contact.

    In a file the table is ``[surface]`` or ``[plate]`` (the paper scenarios'
    name, a plane being the paper's plate); one of the two, not both.
    """

    #: plane (``point``, ``normal``), sphere (``center``, ``radius``), cylinder
    #: (``center`` on its axis, ``axis``, ``radius``) or height map (``heights`` or
    #: ``heights_file``, ``spacing``, ``point``); spheres and cylinders are pushed on
    #: from outside, a height map from above
    shape: Literal[tuple(SHAPES)] = "plane"
    #: plane: a point on it; height map: where node [0][0] stands at height 0 [m]
    point: Vec3 = [0.0, 0.0, 0.25]
    normal: Vec3 = [0.0, 0.0, 1.0]  # plane: outward normal (normalised on load)
    center: Vec3 | None = None  # sphere: centre; cylinder: a point on its axis [m]
    radius: PositiveFloat | None = None  # sphere, cylinder [m]
    axis: Vec3 = [1.0, 0.0, 0.0]  # cylinder: axis direction (normalised on load)
    #: height map: heights [m] above ``point``, one row per y node, one column per x
    #: node (at least 2 x 2), node [j][i] at point + (i dx, j dy)
    heights: list[list[float]] | None = None
    #: height map: the heights from a .npy or .csv file instead (read on load into
    #: ``heights``; a relative path is taken from the scenario file's folder)
    heights_file: str | None = None
    spacing: Annotated[list[PositiveFloat], Field(min_length=2, max_length=2)] | None = None
    #: where the real surface is, relative to the one the task was planned for:
    #: this far along the outward normal (> 0: it stands out, contact comes early) [m]
    true_offset: float = 0.0
    model: Literal["kelvin-voigt", "hunt-crossley"] = "kelvin-voigt"
    stiffness: PositiveFloat = 1.0e5  # [N/m] (Hunt-Crossley: [N/m^exponent])
    #: Kelvin-Voigt: damping [N s/m]; Hunt-Crossley: damping factor [s/m] in
    #: F = k x^p (1 + damping * xdot). The units differ, so the default does too:
    #: 600 N s/m for Kelvin-Voigt, 1 s/m for Hunt-Crossley.
    damping: NonNegFloat | None = None
    exponent: PositiveFloat = 1.5  # Hunt-Crossley only
    #: Coulomb friction coefficient (0: frictionless, as in the paper) and the
    #: slip speed below which it is smoothed (keeps the explicit step stable)
    friction: NonNegFloat = 0.0
    friction_velocity: PositiveFloat = 0.02  # [m/s]

    @property
    def damping_value(self) -> float:
        if self.damping is not None:
            return self.damping
        return 600.0 if self.model == "kelvin-voigt" else 1.0

    @field_validator("normal", "axis")
    @classmethod
    def _unit_vector(cls, v: list[float]) -> list[float]:
        return _unit(v)

    @model_validator(mode="before")
    @classmethod
    def _read_heights_file(cls, data: object) -> object:
        if not isinstance(data, dict) or not isinstance(data.get("heights_file"), str):
            return data
        if data.get("heights") is not None:
            raise ValueError("heights_file: give heights or heights_file, not both")
        from imptune.scenario.surfaces import read_heights

        # read once: the scenario then holds the heights (a saved copy needs no file)
        return {**data, "heights": read_heights(data["heights_file"]), "heights_file": None}

    @model_validator(mode="after")
    def _shape_fields(self) -> PlateSpec:
        mapped = self.shape == "heightmap"
        for name in ("heights", "spacing"):
            given = getattr(self, name) is not None
            if mapped and not given:
                raise ValueError(f"{name}: needed for shape = 'heightmap'")
            if not mapped and given:
                raise ValueError(f"{name}: only for shape = 'heightmap'")
        if mapped:
            rows = self.heights
            if len(rows) < 2 or any(len(r) != len(rows[0]) for r in rows) or len(rows[0]) < 2:
                raise ValueError(
                    "heights: needs a rectangular grid of at least 2 x 2 nodes (one row per y "
                    f"node), got rows of lengths {[len(r) for r in rows]}"
                )
            if not all(math.isfinite(h) for r in rows for h in r):
                raise ValueError("heights: must be finite")
            if self.normal != [0.0, 0.0, 1.0]:
                raise ValueError("normal: a height map's up is world +z; leave normal out")
        curved = self.shape in ("sphere", "cylinder")
        for name in ("center", "radius"):
            given = getattr(self, name) is not None
            if curved and not given:
                raise ValueError(f"{name}: needed for shape = '{self.shape}'")
            if not curved and given:
                raise ValueError(f"{name}: only for shape = 'sphere' or 'cylinder'")
        if curved and self.radius + self.true_offset <= 0.0:
            raise ValueError("true_offset: the real radius (radius + true_offset) must be > 0")
        return self


class SegmentSpec(_Spec):
    """The motion from one waypoint to the next."""

    duration: PositiveFloat = 2.0  # [s]
    contact: bool = False  # pressing on the plate
    force: NonNegFloat = 0.0  # desired normal force while in contact [N]
    #: counts in the force term of the objective (default: same as contact)
    count_force: bool | None = None

    @model_validator(mode="after")
    def _force_needs_contact(self) -> SegmentSpec:
        if self.force > 0 and not self.contact:
            raise ValueError("a desired 'force' needs contact = true")
        return self

    @property
    def counts_force(self) -> bool:
        return self.contact if self.count_force is None else self.count_force


class TaskSpec(_Spec):
    waypoints: Annotated[list[Vec3], Field(min_length=2)]  # [m]
    segments: list[SegmentSpec]
    profile: Literal["ramp", "cubic", "quintic"] = "ramp"
    #: what to do with a waypoint out of reach: fail, or pull it onto the
    #: workspace boundary (``projection_margin`` inside it)
    unreachable: Literal["error", "project"] = "error"
    projection_margin: PositiveFloat = 0.01  # [m]
    elbow: Literal["up", "down"] = "up"
    final_hold: NonNegFloat = 0.0  # time at the last waypoint [s]
    #: how the desired force is produced: eq. 16 feed-forward, or a virtual
    #: trajectory planned into the plate from the known stiffnesses
    force_method: Literal["feedforward", "virtual-trajectory"] = "feedforward"

    @model_validator(mode="after")
    def _one_segment_per_leg(self) -> TaskSpec:
        if len(self.segments) != len(self.waypoints) - 1:
            raise ValueError(
                f"segments: {len(self.waypoints)} waypoints need "
                f"{len(self.waypoints) - 1} segments, got {len(self.segments)}"
            )
        return self


class ControllerSpec(_Spec):
    #: the control law (docs/controllers.md): the paper's PID impedance, its
    #: per-segment schedule, admittance, hybrid force/motion or impedance with an
    #: outer force loop; each has its own gains and defaults for all of them
    #: (a name of the registry, imptune.controllers: the five above and any registered)
    law: str = "impedance"
    #: the law's gains; impedance: [k, b, i] (or 9 per-axis values kx ky kz bx by bz
    #: ix iy iz); default: the law's defaults (imptune.controllers)
    gains: list[NonNegFloat] = [238.84, 49.62, 10.66]
    #: variable-impedance: length of the smoothstep blend into each segment's gains [s]
    transition: NonNegFloat = 0.1
    #: hybrid: limit of the force integral (anti-windup) [N]
    force_integral_limit: PositiveFloat = 100.0
    #: force-tracking: limit of the integral part of the reference's shift (anti-windup) [m]
    force_shift_limit: PositiveFloat = 0.1
    #: inverse-dynamics torque of Fig. 2: from the desired trajectory through
    #: inverse kinematics, from the measured state (computed torque), gravity only, or none
    feedforward: Literal["desired", "measured", "gravity", "none"] = "desired"
    force_feedforward: bool = True  # eq. 16
    torque_limits: list[PositiveFloat] | None = None  # [N m] per joint
    #: null-space posture control of redundant arms (more than 3 joints): a joint
    #: spring to the desired joint path and a damper, N^T (K (q_d - q) - D qd),
    #: through the dynamically consistent projector N (docs/robots.md); one value
    #: for every joint or one per joint; 0 is off
    null_space_stiffness: NonNegFloat | list[NonNegFloat] = 0.0  # [N m/rad]
    null_space_damping: NonNegFloat | list[NonNegFloat] = 0.0  # [N m s/rad]
    #: orientation impedance of the tool frame (generic path; docs/robots.md):
    #: "off" (position only), "fixed" (hold the start orientation), "surface-normal"
    #: (tool z along the surface's inward normal at the desired point, the start's
    #: turn about z kept), "rpy" (the world rotation orientation_rpy_deg)
    orientation: Literal["off", "fixed", "surface-normal", "rpy"] = "off"
    orientation_rpy_deg: Vec3 | None = None  # roll, pitch, yaw about world x, y, z (Rz Ry Rx)
    #: about the tool frame's x, y, z axes: one value for all three or three
    orientation_stiffness: NonNegFloat | Vec3Pos = 10.0  # [N m/rad]
    #: direct damping [N m s/rad]; None: orientation_damping_ratio
    orientation_damping: NonNegFloat | Vec3Pos | None = None
    #: D = 2 zeta sqrt(K) per axis (franka_ros' convention: a unit inertia)
    orientation_damping_ratio: NonNegFloat = 1.0

    #: joint limits of the description file honoured by the controller (generic path):
    #: within joint_limit_margin of a position limit a spring [N m/rad] and a damper
    #: [N m s/rad] push the joint back; beyond a velocity limit a damper; 0 is off
    joint_limit_stiffness: NonNegFloat = 0.0  # [N m/rad]
    joint_limit_damping: NonNegFloat = 0.0  # [N m s/rad]
    joint_limit_margin: NonNegFloat = 0.05  # [rad] (m for a prismatic joint)
    velocity_limit_damping: NonNegFloat = 0.0  # [N m s/rad]

    @field_validator("law")
    @classmethod
    def _known_law(cls, value: str) -> str:
        if value not in LAWS:
            allowed = ", ".join(repr(n) for n in LAWS)
            raise ValueError(f"unknown law {value!r}; allowed: {allowed}")
        return value

    @model_validator(mode="after")
    def _orientation_target(self) -> ControllerSpec:
        if (self.orientation == "rpy") != (self.orientation_rpy_deg is not None):
            raise ValueError(
                "orientation_rpy_deg: give it with orientation = 'rpy' (and only then)"
            )
        return self

    @model_validator(mode="before")
    @classmethod
    def _law_defaults(cls, data: object) -> object:
        # a file naming only the law gets that law's gains
        if isinstance(data, dict) and "gains" not in data and "law" in data:
            if data["law"] in LAWS:
                data = {**data, "gains": LAWS[data["law"]].default_gains(1)}
        return data

    @model_validator(mode="after")
    def _gain_count(self) -> ControllerSpec:
        if self.law == "impedance":
            layout_for(len(self.gains), "gains")
        elif self.law != "variable-impedance":  # its count depends on the task (Scenario)
            check_count(self.law, len(self.gains), 1, "gains")
            for name, value in zip(law(self.law).tuned(1).names, self.gains, strict=True):
                if name in law(self.law).tuned(1).positive and not value > 0:
                    raise ValueError(f"gains: {name} must be > 0 for law = {self.law!r}")
        return self


class SimulationSpec(_Spec):
    dt: Annotated[float, Field(gt=0, le=0.05)] = 1.0e-3  # [s]
    integrator: Literal["semi-implicit-euler", "rk4"] = "semi-implicit-euler"
    max_joint_speed: PositiveFloat = 50.0  # [rad/s]; beyond it the run is diverged
    divergence_penalty: PositiveFloat = 1.0e9
    #: most time steps a run may take: a tiny dt or a huge duration is refused
    #: up front (with its size) instead of exhausting memory; raise it to run anyway
    max_steps: Annotated[int, Field(ge=1)] = 5_000_000


class SensorSpec(_Spec):
    """What the controller measures: the true values, late and noisy (docs/sensors.md).

    White Gaussian noise of the given standard deviation on each Cartesian
    axis of the measured end point, its velocity and the contact force, and a
    delay in whole time steps. The noise is drawn once from ``seed`` (every
    gain vector of a run sees the same sensor record). Defaults: an ideal
    sensor, the paper's.
    """

    position_noise: NonNegFloat = 0.0  # [m], standard deviation per axis
    velocity_noise: NonNegFloat = 0.0  # [m/s]
    force_noise: NonNegFloat = 0.0  # [N]; read only by laws with force feedback
    #: how late a reading reaches the controller [s]; a whole number of simulation.dt
    pose_delay: NonNegFloat = 0.0
    force_delay: NonNegFloat = 0.0
    seed: Annotated[int, Field(ge=0)] = 0

    @property
    def noisy(self) -> bool:
        return bool(self.position_noise or self.velocity_noise or self.force_noise)


def delay_steps(delay: float, dt: float, field: str) -> int:
    """``delay`` [s] in whole steps of ``dt``; a ValueError naming ``field`` otherwise."""
    steps = round(delay / dt)
    if abs(steps * dt - delay) > 1e-9 * max(delay, dt):
        raise ValueError(
            f"{field}: {delay:g} s is not a whole number of simulation.dt = {dt:g} s steps "
            f"(nearest: {steps * dt:g} s)"
        )
    return steps


class ConstraintSpec(_Spec):
    """A limit on one metric of the run: ``min <= metric <= max`` (either or both).

    The optimizers rank candidates feasibility-first (Deb's rules): a run that
    meets every limit beats one that does not; of two that do not, the one with
    less total normalised violation wins. The violation of one limit is how far
    the metric lies outside it divided by ``scale`` (default: the limit's
    magnitude, or 1 in the metric's unit for a limit of 0).
    """

    metric: str
    min: float | None = None
    max: float | None = None
    scale: PositiveFloat | None = None

    @field_validator("metric")
    @classmethod
    def _known_metric(cls, v: str) -> str:
        if not is_metric(v):
            allowed = ", ".join(METRIC_NAMES + STABILITY_METRICS)
            raise ValueError(
                f"unknown metric {v!r}; allowed: {allowed} (the contact transients also per "
                "contact segment k as <name>_seg<k>, e.g. settling_time_s_seg1)"
            )
        return v

    @model_validator(mode="after")
    def _a_limit(self) -> ConstraintSpec:
        if self.min is None and self.max is None:
            raise ValueError(f"constraint on {self.metric!r}: give 'min', 'max' or both")
        if self.min is not None and self.max is not None and not self.min <= self.max:
            raise ValueError(
                f"constraint on {self.metric!r}: min = {self.min:g} must be <= max = {self.max:g}"
            )
        return self


class ObjectiveSpec(_Spec):
    """Eq. 17: position error over the window plus force error on counted segments."""

    position_unit: Literal["m", "mm"] = "m"
    #: 'integral': sum of samples times dt (eq. 17 as written); 'sum': plain sum
    #: of samples taken every ``sample_period`` (default: every step)
    reduction: Literal["integral", "sum"] = "integral"
    sample_period: PositiveFloat | None = None  # [s], 'sum' only
    position_weight: NonNegFloat = 1.0
    force_weight: NonNegFloat = 1.0
    t_start: NonNegFloat = 0.0  # t1 of eq. 17 [s]
    t_end: PositiveFloat | None = None  # t2 of eq. 17 [s]; None: end of run
    #: limits the tuned gains must meet, ``[[objective.constraints]]`` tables
    constraints: list[ConstraintSpec] = []


class TuningSpec(_Spec):
    """How ``imptune optimize`` / ``reproduce`` tune the gains (paper Table 3)."""

    optimizer: str = "bees"
    p_min: list[NonNegFloat] = [0.0, 0.0, 0.0]  # lower bounds of k, b, i
    p_max: list[PositiveFloat] = [250.0, 50.0, 20.0]  # upper bounds of k, b, i
    iterations: Annotated[int, Field(ge=1)] = 1000
    seed: Annotated[int, Field(ge=0)] = 0
    #: optimizer options; for the Bees Algorithm the paper's Table 3
    options: dict[str, float | int | bool | str] = {
        "n": 10,
        "m": 7,
        "e": 4,
        "nep": 5,
        "nsp": 3,
        "ngh": 0.1,
    }

    @field_validator("optimizer")
    @classmethod
    def _known(cls, v: str) -> str:
        from imptune.optim import available_optimizers

        known = available_optimizers()
        if v not in known:
            raise ValueError(f"unknown optimizer {v!r}; known: {', '.join(known)}")
        return v

    @model_validator(mode="after")
    def _bounds(self) -> TuningSpec:
        if len(self.p_min) != len(self.p_max):
            raise ValueError("p_min and p_max: need equally many values")
        # how many: the control law's count, checked by Scenario (it knows the law)
        for j, (lo, hi) in enumerate(zip(self.p_min, self.p_max, strict=True)):
            if not lo < hi:
                raise ValueError(f"p_min[{j}] = {lo} must be < p_max[{j}] = {hi}")
        return self


#: the sampler's uniforms lie in [UNIFORM_EDGE, 1 - UNIFORM_EDGE] (a normal law never
#: maps to +-inf), so a normal law draws within mean +- NORMAL_REACH sd
UNIFORM_EDGE = 1e-12
NORMAL_REACH = -statistics.NormalDist().inv_cdf(UNIFORM_EDGE)


class Distribution(_Spec):
    """One uncertain quantity: exactly one of ``log_uniform``, ``uniform``, ``normal``.

    ``log_uniform = [lo, hi]`` (``0 < lo < hi``): the logarithm is uniform;
    ``uniform = [lo, hi]`` (``lo < hi``); ``normal = [mean, sd]`` (``sd > 0``).
    Values are drawn by the inverse CDF of a uniform number in (0, 1), so one
    stream of uniforms (see :mod:`imptune.scenario.uncertainty`) serves every law.
    """

    log_uniform: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None
    uniform: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None
    normal: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None

    @model_validator(mode="after")
    def _one_law(self) -> Distribution:
        given = [k for k in ("log_uniform", "uniform", "normal") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of log_uniform = [lo, hi], uniform = [lo, hi] or "
                f"normal = [mean, sd]; got {given or 'none'}"
            )
        a, b = getattr(self, given[0])
        if given[0] == "log_uniform" and not 0 < a < b:
            raise ValueError(f"log_uniform = [{a:g}, {b:g}]: needs 0 < lo < hi")
        if given[0] == "uniform" and not a < b:
            raise ValueError(f"uniform = [{a:g}, {b:g}]: needs lo < hi")
        if given[0] == "normal" and not b > 0:
            raise ValueError(f"normal = [{a:g}, {b:g}]: needs sd > 0")
        return self

    @property
    def law(self) -> str:
        return next(
            k for k in ("log_uniform", "uniform", "normal") if getattr(self, k) is not None
        )

    @property
    def parameters(self) -> tuple[float, float]:
        a, b = getattr(self, self.law)
        return float(a), float(b)

    @property
    def lowest(self) -> float:
        """The smallest value the law can draw (-inf for a normal)."""
        return -math.inf if self.law == "normal" else self.parameters[0]


class PlateUncertainty(_Spec):
    """What is not known about the plate; each field a :class:`Distribution` or absent."""

    stiffness: Distribution | None = None  # [N/m] (Hunt-Crossley: [N/m^exponent])
    damping: Distribution | None = None  # [N s/m] (Hunt-Crossley: [s/m])
    #: where the real surface is along its outward normal, added to plate.true_offset
    #: [m] (positive: it stands out, towards the robot; any shape)
    offset: Distribution | None = None
    #: tilts of a plane's real normal about the world x and y axes through plate.point [deg]
    tilt_x_deg: Distribution | None = None
    tilt_y_deg: Distribution | None = None
    friction: Distribution | None = None  # Coulomb coefficient [-]


class SensorUncertainty(_Spec):
    """What is not known about the sensors (:class:`SensorSpec`); each a law or absent.

    A drawn delay is rounded to the nearest whole time step.
    """

    position_noise: Distribution | None = None  # [m]
    velocity_noise: Distribution | None = None  # [m/s]
    force_noise: Distribution | None = None  # [N]
    pose_delay: Distribution | None = None  # [s]
    force_delay: Distribution | None = None  # [s]


#: names users reach for, with where the quantity lives
MOVED_UNCERTAINTY = {
    "force_noise": "uncertainty.sensor.force_noise",
    "pose_noise": "uncertainty.sensor.position_noise (and velocity_noise)",
    "delay": "uncertainty.sensor.pose_delay or force_delay",
}


class UncertaintySpec(_Spec):
    """An uncertainty set: K sampled worlds and how their objectives are combined.

    The worlds are drawn once from ``seed`` (common random numbers): every gain
    vector of a run is scored in the same K worlds.
    """

    #: ``uncertainty.plate`` or, like the scenario's own table, ``uncertainty.surface``
    plate: PlateUncertainty = Field(
        default=PlateUncertainty(), validation_alias=AliasChoices("plate", "surface")
    )
    payload_mass: Distribution | None = None  # [kg], added at the tool point
    sensor: SensorUncertainty = SensorUncertainty()
    samples: Annotated[int, Field(ge=1, le=4096)] = 16
    #: how the K objectives become one: mean, worst (max) or CVaR (mean of the worst
    #: ``cvar_alpha`` fraction of worlds)
    reduce: Literal["mean", "worst", "cvar"] = "mean"
    cvar_alpha: Annotated[float, Field(gt=0, le=1)] = 0.25
    seed: Annotated[int, Field(ge=0)] = 0
    #: how the worlds are spread: a scrambled Latin hypercube or independent draws
    sampling: Literal["latin-hypercube", "random"] = "latin-hypercube"
    #: 'every-world': each limit must hold in every world (the worst violation ranks);
    #: 'reduced': each limit applies to the metric reduced over the worlds like the objective
    constraints: Literal["every-world", "reduced"] = "every-world"
    #: also require every limit at the 2^d corners of the box of the laws' bounds
    #: (extra worlds for the limits only; the objective stays over the sampled worlds)
    corners: bool = False

    @property
    def parameters(self) -> list[tuple[str, Distribution]]:
        """The uncertain quantities as (dotted name, law), in a fixed order."""
        out = [
            (f"plate.{k}", getattr(self.plate, k))
            for k in PlateUncertainty.model_fields
            if getattr(self.plate, k) is not None
        ]
        if self.payload_mass is not None:
            out.append(("payload_mass", self.payload_mass))
        out += [
            (f"sensor.{k}", getattr(self.sensor, k))
            for k in SensorUncertainty.model_fields
            if getattr(self.sensor, k) is not None
        ]
        return out


class SafetySpec(_Spec):
    """The safety screen every gain vector the tool recommends must pass.

    ``[safety]`` in a scenario file; see docs/tuning.md, "The safety screen", for
    each check, its default and why. ``reason`` says why a scenario's limits
    differ from the defaults (the bundled paper scenarios loosen the path limits
    for the paper's own task) and is printed with every verdict.
    """

    enabled: bool = True
    reason: str = ""
    rms_position_error_m: PositiveFloat = 0.02  # [m]
    max_position_error_m: PositiveFloat = 0.05  # [m]
    #: largest plate force anywhere in the run, over the largest target force [-]
    force_ratio: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 1.5
    #: the same as an absolute bound [N]; required to check a task without a force target
    max_force_n: PositiveFloat | None = None
    #: largest |tau| over the torque limit (the controller clips at 1) [-]
    torque_fraction: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 0.9
    #: largest |qd| over the velocity limit [-]
    velocity_fraction: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 1.0
    joint_limit_margin: NonNegFloat = 0.0  # [rad] (m for a prismatic joint) kept from limits
    elbow_flips: Annotated[int, Field(ge=0, le=1000)] = 0
    #: smallest manipulability over the arm's largest [-]
    manipulability_fraction: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.05
    stability: Literal["required", "off"] = "required"
    #: largest factor a disturbance may grow by at an operating point of the certificate,
    #: over the time left on its contact segment [-]
    stability_growth: Annotated[float, Field(ge=1, le=1e6, allow_inf_nan=False)] = 1.1
    #: best distinct points of a search screened to pick the recommendation
    candidates: Annotated[int, Field(ge=1, le=4096)] = 64
    #: evaluations of the screened local refinement when the search's best fails (0: none)
    refine_evals: Annotated[int, Field(ge=0, le=100_000)] = 300


class Scenario(_Spec):
    name: str = "scenario"
    description: str = ""
    robot: RobotSpec
    plate: PlateSpec = Field(
        default=PlateSpec(), validation_alias=AliasChoices("plate", "surface")
    )
    task: TaskSpec
    controller: ControllerSpec = ControllerSpec()
    simulation: SimulationSpec = SimulationSpec()
    objective: ObjectiveSpec = ObjectiveSpec()
    tuning: TuningSpec = TuningSpec()
    sensor: SensorSpec = SensorSpec()
    #: the unknowns of the plant; None: a nominal (certain) scenario
    uncertainty: UncertaintySpec | None = None
    safety: SafetySpec = SafetySpec()

    @model_validator(mode="before")
    @classmethod
    def _unsupported_uncertainty(cls, data: object) -> object:
        table = data.get("uncertainty") if isinstance(data, dict) else None
        if isinstance(table, dict):
            for key, where in MOVED_UNCERTAINTY.items():
                if key in table:
                    raise ValueError(f"uncertainty.{key}: is called {where}")
        return data

    @model_validator(mode="before")
    @classmethod
    def _law_defaults(cls, data: object) -> object:
        """The control law's default bounds, and a variable-impedance schedule per segment.

        Filled in here, so the validated scenario spells them out (and saves and
        reloads as the same scenario).
        """
        if not isinstance(data, dict):
            return data
        ctrl, tuning = data.get("controller"), data.get("tuning")
        get = (lambda t, k: t.get(k)) if isinstance(ctrl, dict) else getattr
        name = get(ctrl, "law") if ctrl is not None else None
        if not isinstance(name, str) or name not in LAWS or name == "impedance":
            return data
        task = data.get("task")
        segments = (
            task.get("segments") if isinstance(task, dict) else getattr(task, "segments", None)
        )
        m = len(segments) if isinstance(segments, list) else 1
        law = LAWS[name]
        data = dict(data)
        if name == variable.NAME:
            gains = get(ctrl, "gains")
            if gains is None:
                gains = law.default_gains(1)
            if isinstance(gains, list) and len(gains) == 3:
                expanded = variable.expand(gains, m)
                if isinstance(ctrl, dict):
                    data["controller"] = {**ctrl, "gains": expanded}
                else:
                    data["controller"] = ctrl.model_copy(update={"gains": expanded})
        lo, hi = law.default_bounds(m)
        if tuning is None:
            data["tuning"] = {"p_min": lo, "p_max": hi}
        elif isinstance(tuning, dict):
            t = dict(tuning)
            for key, value in (("p_min", lo), ("p_max", hi)):
                given = t.get(key)
                if given is None:
                    t[key] = value
                elif name == variable.NAME and isinstance(given, list) and len(given) == 3:
                    t[key] = variable.expand(given, m)
            data["tuning"] = t
        elif "p_min" not in tuning.model_fields_set:
            data["tuning"] = tuning.model_copy(update={"p_min": lo, "p_max": hi})
        return data

    @model_validator(mode="before")
    @classmethod
    def _one_surface_table(cls, data: object) -> object:
        if isinstance(data, dict) and "plate" in data and "surface" in data:
            raise ValueError("surface: [surface] and [plate] are the same table; give one")
        return data

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        o = self.objective
        if o.sample_period is not None and o.reduction != "sum":
            raise ValueError("objective.sample_period: only used with reduction = 'sum'")
        if o.t_end is not None and o.t_end <= o.t_start:
            raise ValueError("objective.t_end: must be > objective.t_start")
        total = self.duration
        if o.t_start >= total:
            raise ValueError(
                f"objective.t_start: must be < the run's duration ({total:g} s), or nothing counts"
            )
        if o.sample_period is not None and o.sample_period > total:
            raise ValueError(
                f"objective.sample_period: must be <= the run's duration ({total:g} s)"
            )
        dt = self.simulation.dt
        steps = total / dt
        if steps > self.simulation.max_steps:
            n = len(self.robot.links) if self.robot.links is not None else 6
            gb = steps * (4 * n + 20) * 8 / 1e9  # recorded series and sampled path
            raise ValueError(
                f"simulation.max_steps: a run of {total:g} s (task.segments and final_hold) at "
                f"simulation.dt = {dt:g} s takes {steps:.3g} steps "
                f"(about {gb:.3g} GB of time series); the limit is simulation.max_steps = "
                f"{self.simulation.max_steps} (raise it to run anyway)"
            )
        for k, seg in enumerate(self.task.segments):
            if seg.duration < dt:
                raise ValueError(
                    f"task.segments[{k}].duration: must be >= simulation.dt ({dt:g} s)"
                )
        if self.robot.links is not None and self.controller.torque_limits is not None:
            if len(self.controller.torque_limits) != len(self.robot.links):
                raise ValueError(
                    "controller.torque_limits: needs one value per joint "
                    f"({len(self.robot.links)})"
                )
        for name in ("pose_delay", "force_delay"):
            delay = getattr(self.sensor, name)
            # checked before the steps: a delay of 1e300 s is no whole number to print
            if delay >= total:
                raise ValueError(
                    f"sensor.{name}: {delay:g} s is not shorter than the run ({total:g} s, "
                    "task.segments and final_hold); a reading that late never arrives"
                )
            delay_steps(delay, dt, f"sensor.{name}")
        self._law_checks()
        self._uncertainty_checks()
        self._constraint_checks()
        n = PRESET_JOINTS.get(self.robot.preset) if self.robot.links is None else None
        n = len(self.robot.links) if self.robot.links is not None else n
        if n is not None:  # a description file's joints are counted when it is read
            self.joint_checks(n)
        return self

    def joint_checks(self, n: int) -> None:
        """What the controller asks of an arm with ``n`` joints; a ValueError naming the field.

        Holding a tool rotation takes six joints (three for the end point, three for
        the rotation), and posture control needs joints left over by the task: with
        ``n`` no more than the task's rows the null space is empty and its gains act
        on nothing.
        """
        c = self.controller
        arm = f"robot ({n} joint{'s' if n != 1 else ''})"
        if c.orientation != "off" and n < 6:
            raise ValueError(
                f"controller.orientation: {c.orientation!r} holds the tool's rotation as well "
                f"as its position, which takes 6 joints; this {arm} cannot hold a pose "
                "(use orientation = 'off')"
            )
        rows = 6 if c.orientation != "off" else 3
        for name in ("null_space_stiffness", "null_space_damping"):
            value = getattr(c, name)
            if n <= rows and any(v != 0 for v in (value if isinstance(value, list) else [value])):
                task = "the tool's pose (6)" if rows == 6 else "the end point's position (3)"
                raise ValueError(
                    f"controller.{name}: posture control acts in the null space of the task, "
                    f"and this {arm} has none: the task controls {task}; set it to 0 (it is "
                    "for redundant arms)"
                )
            if isinstance(value, list) and len(value) != n:
                raise ValueError(
                    f"controller.{name}: needs one value per joint ({n}) or a single value"
                )

    def _constraint_checks(self) -> None:
        """Limits on metrics this scenario's runs can have: refused at load, not per run."""
        segments = self.task.segments
        pressed = [k + 1 for k, s in enumerate(segments) if s.contact and s.force > 0]
        for i, c in enumerate(self.objective.constraints):
            where = f"objective.constraints[{i}].metric"
            _base, sep, index = c.metric.rpartition("_seg")
            if sep and index.isdigit():
                k = int(index)
                which = f"contact segments with a force: {', '.join(map(str, pressed))}"
                if k > len(segments):
                    raise ValueError(
                        f"{where}: {c.metric!r} names segment {k}; the task has "
                        f"{len(segments)} segments ({which if pressed else 'none presses'})"
                    )
                if k not in pressed:
                    raise ValueError(
                        f"{where}: {c.metric!r} names segment {k}, which does not press on the "
                        f"surface (contact = true with a force > 0); the task's "
                        f"{which if pressed else 'segments never press'}"
                    )
            if c.metric in STABILITY_METRICS:
                # the certificate's own refusals, made before any kernel compiles
                if self.controller.law != "impedance":
                    raise ValueError(
                        f"{where}: {c.metric!r} comes from the stability certificate, which "
                        f"handles controller.law = 'impedance' only, not {self.controller.law!r}"
                    )
                if self.plate.shape != "plane":
                    raise ValueError(
                        f"{where}: {c.metric!r} comes from the stability certificate, which "
                        f"handles a plane surface only, not surface.shape = {self.plate.shape!r}"
                    )
                if not any(seg.contact for seg in segments):
                    raise ValueError(
                        f"{where}: {c.metric!r} is certified at the contact operating points, "
                        "and no task segment has contact = true"
                    )

    def _law_checks(self) -> None:
        c, m = self.controller, len(self.task.segments)
        if c.law == "variable-impedance":
            check_count(c.law, len(c.gains), m, "controller.gains")
        if c.law == "impedance":
            layout_for(len(self.tuning.p_min), "tuning.p_min and p_max")
        else:
            check_count(c.law, len(self.tuning.p_min), m, "tuning.p_min and p_max")
        if c.law != "impedance":
            layout = law(c.law).tuned(m)
            for j, name in enumerate(layout.names):
                if name in layout.positive and not self.tuning.p_min[j] > 0:
                    raise ValueError(
                        f"tuning.p_min[{j}]: {name} must be > 0 for controller.law = {c.law!r}"
                    )
            tuned = len(self.controller.gains)
            if len(self.tuning.p_min) != tuned:
                raise ValueError(
                    f"tuning.p_min and p_max: {len(self.tuning.p_min)} values, but "
                    f"controller.law = {c.law!r} tunes {tuned} gains"
                )

    def _uncertainty_checks(self) -> None:
        u = self.uncertainty
        if u is None:
            return
        if not u.parameters:
            raise ValueError(
                "uncertainty: names no uncertain quantity (give e.g. "
                "plate.stiffness = { log_uniform = [1e3, 1e6] })"
            )
        # laws that could draw an impossible value are refused here, not in world 7 of a run
        for name, field, low in (
            ("plate.stiffness", u.plate.stiffness, 0.0),
            ("plate.damping", u.plate.damping, 0.0),
            ("plate.friction", u.plate.friction, 0.0),
            ("payload_mass", u.payload_mass, 0.0),
            *((f"sensor.{k}", getattr(u.sensor, k), 0.0) for k in SensorUncertainty.model_fields),
        ):
            if field is None:
                continue
            strict = name == "plate.stiffness"
            if field.lowest < low or (strict and field.lowest <= low):
                raise ValueError(
                    f"uncertainty.{name}: {field.law} = {list(field.parameters)} can draw "
                    f"values {'<=' if strict else '<'} {low:g}; use log_uniform or a "
                    f"uniform range {'above' if strict else 'from'} {low:g}"
                )
        for name in ("pose_delay", "force_delay"):
            law = getattr(u.sensor, name)
            if law is not None and law.law != "normal" and law.parameters[1] >= self.duration:
                raise ValueError(
                    f"uncertainty.sensor.{name}: {law.law} = {list(law.parameters)} can draw "
                    f"delays of {law.parameters[1]:g} s, not shorter than the run "
                    f"({self.duration:g} s)"
                )
        if u.corners:
            self._corner_checks(u)
        tilted = u.plate.tilt_x_deg is not None or u.plate.tilt_y_deg is not None
        if tilted and self.plate.shape != "plane":
            raise ValueError(
                f"uncertainty.plate.tilt_x_deg: tilts are for a plane; the surface is a "
                f"{self.plate.shape} (use uncertainty.plate.offset)"
            )
        for name, field in (
            ("tilt_x_deg", u.plate.tilt_x_deg),
            ("tilt_y_deg", u.plate.tilt_y_deg),
        ):
            if field is None:
                continue
            if field.law != "normal" and max(map(abs, field.parameters)) >= 89:
                raise ValueError(f"uncertainty.plate.{name}: tilts must stay within +-89 deg")
            mean, sd = field.parameters
            if field.law == "normal" and abs(mean) + NORMAL_REACH * sd >= 89:
                # every draw, not most: the sampler's uniforms stop UNIFORM_EDGE short of
                # 0 and 1, so a normal law draws within mean +- NORMAL_REACH sd
                raise ValueError(
                    f"uncertainty.plate.{name}: normal = [{mean:g}, {sd:g}] can draw tilts of "
                    f"{abs(mean) + NORMAL_REACH * sd:.4g} deg (mean +- {NORMAL_REACH:.3g} sd "
                    f"are drawn); tilts must stay within +-89 deg: for this mean an sd below "
                    f"{math.floor(max(89 - abs(mean), 0) / NORMAL_REACH * 100) / 100:g} deg"
                )

    def _corner_checks(self, u: UncertaintySpec) -> None:
        unbounded = [name for name, law in u.parameters if law.law == "normal"]
        if unbounded:
            raise ValueError(
                f"uncertainty.corners: needs bounded laws (uniform or log_uniform); "
                f"{', '.join(unbounded)} is normal"
            )
        if len(u.parameters) > 6:
            raise ValueError(
                f"uncertainty.corners: {len(u.parameters)} uncertain quantities have "
                f"2^{len(u.parameters)} corners; at most 6 quantities (64 corners)"
            )
        if u.constraints != "every-world":
            raise ValueError("uncertainty.corners: needs uncertainty.constraints = 'every-world'")
        if not self.objective.constraints:
            raise ValueError(
                "uncertainty.corners: the corners only check limits, and the scenario has "
                "no [[objective.constraints]]"
            )

    @property
    def duration(self) -> float:
        """Total simulated time [s]."""
        return sum(s.duration for s in self.task.segments) + self.task.final_hold
