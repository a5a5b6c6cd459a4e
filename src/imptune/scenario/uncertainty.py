"""Sampled worlds of an uncertainty set (``[uncertainty]``), drawn once from a seed.

A *world* is a copy of the scenario whose plant differs: plate stiffness,
damping, friction, position along the normal and tilt, the payload at the
tool, and the sensors' noise and delay (each world with its own noise record,
seeded from the sensor seed, the uncertainty seed and the world's index). The
K worlds are a function of the ``[uncertainty]`` table alone (common random
numbers): every gain vector of a run, and every run with the same table, is
scored in the same K worlds, so two gain vectors are compared on equal terms
and a seeded run is reproducible bit for bit.

Sampling: one uniform number in (0, 1) per world and uncertain quantity, from
``numpy.random.default_rng(seed)``, either a scrambled Latin hypercube (each
quantity's K values fall one in each of K equal-probability strata; the
default, as it covers a range evenly with few worlds) or independent draws;
each uniform is mapped through the inverse CDF of its law. The quantities take
the columns in the fixed order of :attr:`UncertaintySpec.parameters`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtri

from imptune.scenario.schema import (
    UNIFORM_EDGE,
    Distribution,
    Scenario,
    SensorUncertainty,
    UncertaintySpec,
)

__all__ = [
    "corner_table",
    "draw_values",
    "inverse_cdf",
    "unit_samples",
    "world_scenarios",
    "world_table",
]

FloatArray = NDArray[np.float64]
#: uniforms are kept this far from 0 and 1 so a normal law never maps to +-inf
_EDGE = UNIFORM_EDGE


def unit_samples(spec: UncertaintySpec) -> FloatArray:
    """(K, d) uniforms in (0, 1): the common random numbers of the uncertainty set."""
    K, d = spec.samples, len(spec.parameters)
    rng = np.random.default_rng(spec.seed)
    if spec.sampling == "latin-hypercube":
        # stratum j of column i holds world perm_i[j]; a uniform offset inside the stratum
        strata = np.stack([rng.permutation(K) for _ in range(d)], axis=1)
        u = (strata + rng.random((K, d))) / K
    else:
        u = rng.random((K, d))
    return np.clip(u, _EDGE, 1.0 - _EDGE)


def inverse_cdf(law: Distribution, u: FloatArray) -> FloatArray:
    """Values of ``law`` at the probabilities ``u`` (its quantile function)."""
    a, b = law.parameters
    if law.law == "log_uniform":
        return np.exp(math.log(a) + u * (math.log(b) - math.log(a)))
    if law.law == "uniform":
        return a + u * (b - a)
    return a + b * ndtri(u)


def draw_values(spec: UncertaintySpec) -> tuple[list[str], FloatArray]:
    """The names of the uncertain quantities and their (K, d) values, world by world."""
    names = [name for name, _ in spec.parameters]
    u = unit_samples(spec)
    values = np.column_stack(
        [inverse_cdf(law, u[:, j]) for j, (_, law) in enumerate(spec.parameters)]
    )
    return names, values.reshape(spec.samples, len(names))


def _rotation_xy(tilt_x_deg: float, tilt_y_deg: float) -> FloatArray:
    """Rotation about world x by ``tilt_x``, then about world y by ``tilt_y``."""
    ax, ay = math.radians(tilt_x_deg), math.radians(tilt_y_deg)
    cx, sx, cy, sy = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    return Ry @ Rx


def apply_world(scenario: Scenario, values: dict[str, float], index: int = 0) -> Scenario:
    """The scenario with one world's values put in (its ``uncertainty`` removed).

    ``plate.offset`` adds to ``plate.true_offset``: the real surface stands that
    far out along its outward normal from the one the task was planned on (any
    shape). The tilts turn a plane's real normal about world x, then y, around
    ``plate.point``. ``payload_mass`` adds to ``robot.payload_mass``. A
    ``sensor.*`` value replaces the sensor's; a delay is rounded to whole
    time steps.
    """
    plate = scenario.plate
    changes: dict[str, Any] = {}
    for key in ("stiffness", "damping", "friction"):
        if f"plate.{key}" in values:
            changes[key] = float(values[f"plate.{key}"])
    normal = np.array(plate.normal)
    if "plate.offset" in values:
        changes["true_offset"] = plate.true_offset + float(values["plate.offset"])
    if "plate.tilt_x_deg" in values or "plate.tilt_y_deg" in values:
        R = _rotation_xy(values.get("plate.tilt_x_deg", 0.0), values.get("plate.tilt_y_deg", 0.0))
        n = R @ normal
        changes["normal"] = (n / np.linalg.norm(n)).tolist()
    robot = scenario.robot
    if "payload_mass" in values:
        payload = robot.payload_mass + float(values["payload_mass"])
        robot = robot.model_copy(update={"payload_mass": payload})
    dt = scenario.simulation.dt
    sensor_changes: dict[str, Any] = {"seed": world_noise_seed(scenario, index)}
    for key in SensorUncertainty.model_fields:
        if f"sensor.{key}" in values:
            value = max(float(values[f"sensor.{key}"]), 0.0)
            sensor_changes[key] = round(value / dt) * dt if key.endswith("delay") else value
    return scenario.model_copy(
        update={
            "plate": plate.model_copy(update=changes),
            "robot": robot,
            "sensor": scenario.sensor.model_copy(update=sensor_changes),
            "uncertainty": None,
            "name": f"{scenario.name} [world {index}]",
        }
    )


def world_noise_seed(scenario: Scenario, index: int) -> int:
    """The seed of world ``index``'s sensor-noise record (a function of the seeds only)."""
    u = scenario.uncertainty
    entropy = [scenario.sensor.seed, u.seed if u is not None else 0, index]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint32)[0])


def world_table(scenario: Scenario) -> list[dict[str, float]]:
    """One dict per world: each uncertain quantity's drawn value."""
    if scenario.uncertainty is None:
        return []
    names, values = draw_values(scenario.uncertainty)
    return [dict(zip(names, map(float, row), strict=True)) for row in values]


def corner_table(scenario: Scenario) -> list[dict[str, float]]:
    """With ``uncertainty.corners``: one dict per corner of the box of the laws' bounds.

    Corner ``j`` takes the upper bound of quantity ``i`` where bit ``i`` of ``j`` is
    set, else its lower bound (2^d corners for d quantities).
    """
    spec = scenario.uncertainty
    if spec is None or not spec.corners:
        return []
    laws = spec.parameters
    return [
        {name: law.parameters[(j >> i) & 1] for i, (name, law) in enumerate(laws)}
        for j in range(2 ** len(laws))
    ]


def world_scenarios(scenario: Scenario) -> list[Scenario]:
    """The K sampled worlds of ``scenario.uncertainty``, then its corners (if asked for).

    Empty when the scenario has no uncertainty.
    """
    rows = world_table(scenario) + corner_table(scenario)
    return [apply_world(scenario, row, k) for k, row in enumerate(rows)]
