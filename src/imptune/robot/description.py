"""Robots from description files (URDF, MJCF), read by Pinocchio's parsers.

Pinocchio (``pin`` on PyPI, in the ``robots`` extra) builds its model from
the file; this module takes the serial chain between a base link and a tip
link out of it as a :class:`~imptune.robot.model.RobotModel`:

- the joints on the path from ``base`` to ``tip``, in that order, become the
  chain (revolute or prismatic, any axis); joints off the path are locked at
  the model's neutral configuration, and the bodies they carry are merged
  into the chain link they hang from (parallel-axis theorem,
  :func:`~imptune.robot.chain.merge_bodies`); links joined by fixed joints
  are already merged by Pinocchio's parser;
- the base link's frame is the world frame (a scenario may move the base);
  gravity is the file's (Pinocchio's default, -9.81 m/s^2 along the root's
  z) expressed in the base frame;
- the tip link's frame is the last frame, the tool offset is in it;
- joint limits (position, velocity, effort), armature and viscous damping
  come from the file where it has them (``inf``, 0 otherwise).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import sys
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.robot.chain import PRISMATIC, REVOLUTE, JointChain, merge_bodies, move_body
from imptune.robot.model import RobotModel

FloatArray = NDArray[np.float64]

_INSTALL_HINT = 'install the robots extra: pip install "imptune[robots]"'

#: Pinocchio joint types the chain takes (the axis is read from the joint's motion subspace).
_JOINT_TYPES = {
    **dict.fromkeys(
        ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRUBX", "JointModelRUBY",
         "JointModelRUBZ", "JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"),
        REVOLUTE,
    ),
    **dict.fromkeys(
        ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"), PRISMATIC
    ),
}  # fmt: skip

#: Limits Pinocchio reports when a file gives none (its numeric maximum).
_NO_LIMIT = 1e300


def import_pinocchio() -> Any:
    """The ``pinocchio`` module, or an ImportError saying how to install it."""
    try:
        import pinocchio
    except ImportError:
        raise ImportError(
            f"robot description files are read by Pinocchio, which is not installed; "
            f"{_INSTALL_HINT}"
        ) from None
    return pinocchio


def build_pinocchio_model(path: str | Path, field: str = "file") -> Any:
    """Pinocchio's model of a URDF (``.urdf``) or MJCF (``.xml``, ``.mjcf``) file."""
    pin = import_pinocchio()
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{field}: no such file: {path}")
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        build = pin.buildModelFromUrdf
    elif suffix in (".xml", ".mjcf"):
        build = pin.buildModelFromMJCF
    else:
        raise ValueError(
            f"{field}: {path.name}: unknown format {suffix!r}; use .urdf (URDF) or "
            ".xml/.mjcf (MJCF)"
        )
    with _parser_messages() as said:
        try:
            model = build(str(path))
        except (RuntimeError, ValueError) as err:
            failed = err
        else:
            failed = None
    if failed is not None:
        # the parser's own reasons (urdfdom prints them to stderr, not into the exception)
        causes = [
            line.split(":", 1)[1].strip()
            for line in said[0].splitlines()
            if line.strip().startswith("Error:") and ":" in line
        ]
        cause = "; ".join(dict.fromkeys(c for c in causes if c)) or str(failed)
        raise ValueError(f"{field}: {path.name} could not be read: {cause}") from None
    if said[0].strip():  # a model that was read: the parser's warnings pass through
        sys.stderr.write(said[0])
    return model


def mimic_joints(path: str | Path) -> dict[str, str]:
    """A URDF's mimic joints: each mimicking joint's name and the joint it copies.

    Pinocchio's model-only parser reads a mimic joint as an independent one, and
    its mimic support refuses couplings of unequal coordinates (a continuous joint
    mimicking a revolute one), so the ``<mimic>`` elements are read from the XML
    here. MJCF files: none (their couplings are equality constraints).
    """
    path = Path(path)
    if path.suffix.lower() != ".urdf":
        return {}
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError):
        return {}  # Pinocchio's parser read it; its error is the one to show
    out = {}
    for joint in root.iter("joint"):
        mimic = joint.find("mimic")
        if mimic is not None and joint.get("name"):
            out[joint.get("name")] = mimic.get("joint", "another joint")
    return out


@contextlib.contextmanager
def _parser_messages() -> Iterator[list[str]]:
    """What the C++ parsers print to the process's stderr meanwhile, caught (``said[0]``)."""
    said = [""]
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to catch
        yield said
        return
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            said[0] = caught.read().decode("utf-8", errors="replace")


def _body_frames(pin: Any, model: Any) -> dict[str, int]:
    return {f.name: i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}


def _frame_id(frames: dict[str, int], name: str, field: str, source: str) -> int:
    if name not in frames:
        raise ValueError(
            f"{field}: unknown link {name!r} in {source}; its links are: {', '.join(frames)}"
        )
    return frames[name]


def _se3(M: Any) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = M.rotation
    T[:3, 3] = M.translation
    return T


def _limit(value: float) -> float:
    """A file's limit, ``inf`` where it gives none (Pinocchio's maximum or 0)."""
    value = float(value)
    return np.inf if (abs(value) >= _NO_LIMIT or value <= 0.0) else value


#: what a description file has that the chain models differently, accepted only when asked
ALLOW = ("mimic", "base-off-path")


def chain_from_pinocchio(
    model: Any,
    base: str | None = None,
    tip: str | None = None,
    tool: ArrayLike = (0.0, 0.0, 0.0),
    name: str | None = None,
    source: str = "the model",
    mimic: dict[str, str] | None = None,
    allow: tuple[str, ...] = (),
) -> RobotModel:
    """The serial chain of Pinocchio ``model`` from link ``base`` to link ``tip``.

    ``base`` defaults to the root link, ``tip`` to the last link in the
    file. Raises ValueError naming ``base`` or ``tip`` for links that are
    not in the model or not on one path, and ``tip`` for joints the chain
    cannot hold. What the chain would model differently from the file is
    refused unless ``allow`` names it (:data:`ALLOW`), and then warned about:
    ``"mimic"``, a joint of ``mimic`` (mimicking joint -> the joint it copies)
    on the chain moving on its own; ``"base-off-path"``, a ``base`` off the path
    from the root to ``tip`` (fixed to a link of it), the chain then starting at
    that link.
    """
    pin = import_pinocchio()
    frames = _body_frames(pin, model)
    if not frames:
        raise ValueError(f"file: {source} has no links")
    names = list(frames)
    base = names[0] if base is None else base
    tip = names[-1] if tip is None else tip
    fb = _frame_id(frames, base, "base", source)
    ft = _frame_id(frames, tip, "tip", source)
    jb = model.frames[fb].parentJoint
    ancestors = {ft}
    f = ft
    while f != 0:
        f = model.frames[f].parentFrame
        ancestors.add(f)
    off_path = fb not in ancestors
    if off_path:
        # the link of the path that base is fixed to, if any (through fixed joints only)
        f = fb
        while f not in ancestors:
            f = model.frames[f].parentFrame
        fixed_to = model.frames[f].name if model.frames[f].parentJoint == jb else None
        said = f"base: link {base!r} is not on the path from the root to tip {tip!r}"
        if fixed_to is None:
            raise ValueError(said)
        said += f" (it is fixed to {fixed_to!r}, which is)"
        if "base-off-path" not in allow:
            raise ValueError(
                f"{said}; give a link on that path, or allow 'base-off-path' to start the "
                f"chain at {fixed_to!r} with the frame of {base!r} as the base frame"
            )
    path = []
    j = model.frames[ft].parentJoint
    while j != jb and j != 0:
        path.append(j)
        j = model.parents[j]
    if j != jb:
        raise ValueError(f"base: link {base!r} is not on the path from the root to tip {tip!r}")
    chain_joints = path[::-1]
    if not chain_joints:
        raise ValueError(f"tip: no moving joint between base {base!r} and tip {tip!r}")
    if off_path:
        warnings.warn(
            f"{said}: the chain starts at {fixed_to!r}, with joint "
            f"{model.names[chain_joints[0]]!r} (allowed: base-off-path)",
            stacklevel=2,
        )
    copies = [model.names[j] for j in chain_joints if model.names[j] in (mimic or {})]
    if copies:
        which = ", ".join(f"{n!r} mimics {mimic[n]!r}" for n in copies)
        if "mimic" not in allow:
            raise ValueError(
                f"tip: the chain from {base!r} to {tip!r} has mimic joints ({which}), which "
                "it cannot couple; allow 'mimic' to move each on its own, or end the chain "
                "before them"
            )
        warnings.warn(
            f"robot: mimic joints on the chain move on their own ({which}; allowed: mimic)",
            stacklevel=2,
        )

    # poses at the neutral configuration: what is locked stays there
    data = model.createData()
    q_ref = pin.neutral(model)
    pin.forwardKinematics(model, data, q_ref)
    pin.updateFramePlacements(model, data)

    kinds, axes, limits, vel, eff, arm, damp = [], [], [], [], [], [], []
    for j in chain_joints:
        joint = model.joints[j]
        kind = _JOINT_TYPES.get(joint.shortname())
        if kind is None:
            raise ValueError(
                f"tip: joint {model.names[j]!r} between {base!r} and {tip!r} is a "
                f"{joint.shortname()}; the chain takes revolute and prismatic joints only"
            )
        # motion subspace [linear; angular] in the joint frame: the axis, for either kind
        S = np.asarray(data.joints[j].S, dtype=float).ravel()
        axis = S[3:] if kind == REVOLUTE else S[:3]
        kinds.append(kind)
        axes.append(axis / np.linalg.norm(axis))
        iq, iv = joint.idx_q, joint.idx_v
        if joint.nq == 1:
            lo = float(model.lowerPositionLimit[iq])
            hi = float(model.upperPositionLimit[iq])
            limits.append([-np.inf if lo <= -_NO_LIMIT else lo, np.inf if hi >= _NO_LIMIT else hi])
        else:  # an unbounded revolute joint (cos, sin): no position limit
            limits.append([-np.inf, np.inf])
        vel.append(_limit(model.velocityLimit[iv]))
        eff.append(_limit(model.effortLimit[iv]))
        arm.append(float(model.armature[iv]))
        damp.append(float(model.damping[iv]))

    world_base = _se3(data.oMf[fb])
    base_inv = np.linalg.inv(world_base)
    first_joint_frame = (
        base_inv @ _se3(data.oMi[jb]) @ _se3(model.jointPlacements[chain_joints[0]])
    )
    placements = [_se3(model.jointPlacements[j]) for j in chain_joints[1:]]
    placements.append(_se3(model.frames[ft].placement))

    on_chain = set(chain_joints)
    carried: dict[int, list[int]] = {j: [j] for j in chain_joints}
    for k in range(1, model.njoints):
        if k in on_chain:
            continue
        a = model.parents[k]
        while a != 0 and a not in on_chain:
            a = model.parents[a]
        if a in on_chain:  # k hangs off chain joint a, locked: its bodies ride on link a
            carried[a].append(k)

    mass, com, inertia = [], [], []
    for i, j in enumerate(chain_joints):
        joint_inv = np.linalg.inv(_se3(data.oMi[j]))
        ms, cs, Is = [], [], []
        for k in carried[j]:
            Y = model.inertias[k]
            rel = joint_inv @ _se3(data.oMi[k])  # body k's frame in joint j's frame
            c, I = move_body(Y.lever, Y.inertia, rel[:3, :3], rel[:3, 3])
            ms.append(Y.mass)
            cs.append(c)
            Is.append(I)
        m, c, I = merge_bodies(ms, cs, Is)
        # into frame i+1 (the link's far end), as the chain convention keeps link data
        P = placements[i]
        c, I = move_body(c, I, P[:3, :3].T, -P[:3, :3].T @ P[:3, 3])
        mass.append(m)
        com.append(c)
        inertia.append(0.5 * (I + I.T))

    chain = JointChain(
        kind=np.array(kinds),
        axis=np.array(axes),
        offset=np.zeros(len(kinds)),
        placement_R=np.array([P[:3, :3] for P in placements]),
        placement_p=np.array([P[:3, 3] for P in placements]),
    )
    gravity = world_base[:3, :3].T @ np.asarray(model.gravity.linear, dtype=float)
    return RobotModel(
        name=name or model.name or "robot",
        chain=chain,
        mass=np.array(mass),
        com=np.array(com),
        inertia=np.array(inertia),
        gravity_vector=gravity,
        armature=np.array(arm),
        damping=np.array(damp),
        position_limits=np.array(limits),
        velocity_limit=np.array(vel),
        effort_limit=np.array(eff),
        base=first_joint_frame,
        tool=np.asarray(tool, dtype=float),
        joint_names=tuple(model.names[j] for j in chain_joints),
        base_frame=base,
        tip_frame=tip,
    )


def load_robot(
    file: str | Path,
    base: str | None = None,
    tip: str | None = None,
    tool: ArrayLike = (0.0, 0.0, 0.0),
    name: str | None = None,
    allow: tuple[str, ...] | list[str] = (),
) -> RobotModel:
    """A robot from a URDF or MJCF file: the chain from link ``base`` to link ``tip``.

    Parameters
    ----------
    file : path to a ``.urdf`` (URDF) or ``.xml``/``.mjcf`` (MJCF) file
    base : link whose frame is the world frame (default: the root link)
    tip : link whose frame is the last frame (default: the file's last link)
    tool : (3,) end point in the tip frame [m]
    name : model name (default: the file's)
    allow : what the chain may model differently from the file (:data:`ALLOW`):
        ``"mimic"`` (mimic joints on the chain move on their own),
        ``"base-off-path"`` (a base fixed to a link of the path, not on it);
        refused otherwise, warned about when allowed

    Returns
    -------
    RobotModel
        Joints in the file's chain order from base to tip.
    """
    unknown = [a for a in allow if a not in ALLOW]
    if unknown:
        raise ValueError(f"allow: unknown {unknown}; allowed: {', '.join(ALLOW)}")
    model = build_pinocchio_model(file)
    return chain_from_pinocchio(
        model, base, tip, tool, name, source=Path(file).name, mimic=mimic_joints(file),
        allow=tuple(allow),
    )  # fmt: skip


#: Robot-description presets: file inside example-robot-data, base and tip links.
DESCRIPTION_PRESETS = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
}


def example_robot_data_path(relative: str) -> Path:
    """A file shipped by the ``example-robot-data`` package (installed offline by cmeel)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ImportError(
            f"robot presets come from the example-robot-data package, which is not "
            f"installed; {_INSTALL_HINT}"
        ) from None
    path = Path(str(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{relative}")))
    if not path.is_file():
        raise ImportError(
            f"example-robot-data is installed but has no {relative}; {_INSTALL_HINT}"
        )
    return path


def description_preset(name: str, tool: ArrayLike = (0.0, 0.0, 0.0)) -> RobotModel:
    """A robot of :data:`DESCRIPTION_PRESETS` loaded from example-robot-data."""
    relative, base, tip = DESCRIPTION_PRESETS[name]
    return load_robot(example_robot_data_path(relative), base=base, tip=tip, tool=tool, name=name)
