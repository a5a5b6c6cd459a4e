"""Build a Pinocchio model from an imptune RobotModel (the independent oracle).

A D-H robot is rebuilt from its table; any other chain from its joint
placements and axes. Pinocchio joint i turns about the z-axis of D-H frame i-1. Its joint frame is
frame i-1 rotated by q_i about z, so the fixed placement from joint i to
joint i+1 is ``Rz(offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, and link i's
inertia (given in D-H frame i) is moved into joint i's frame by that same
placement.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from imptune.robot.model import RobotModel


def _dh_fixed(a: float, alpha: float, d: float, offset: float) -> pin.SE3:
    Rz = pin.utils.rotate("z", offset)
    Rx = pin.utils.rotate("x", alpha)
    R = Rz @ Rx
    p = Rz @ np.array([a, 0.0, d])
    return pin.SE3(R, p)


def _chain_to_pinocchio(robot: RobotModel) -> tuple[pin.Model, int]:
    """A general chain: joint i at frame i (revolute or prismatic about its axis), then P_i.

    The offset is a fixed motion about the axis folded into the joint's
    placement; link i's inertia (given in frame i+1) is moved into joint i's
    frame by ``P_i``.
    """
    ch = robot.chain
    model = pin.Model()
    model.gravity = pin.Motion(np.asarray(robot.gravity_vector), np.zeros(3))
    parent = 0
    placement = pin.SE3(robot.base[:3, :3].copy(), robot.base[:3, 3].copy())
    for i in range(robot.n_joints):
        axis = np.asarray(ch.axis[i], dtype=float)
        if ch.kind[i] == 0:
            joint = pin.JointModelRevoluteUnaligned(axis)
            offset = pin.SE3(pin.AngleAxis(float(ch.offset[i]), axis).matrix(), np.zeros(3))
        else:
            joint = pin.JointModelPrismaticUnaligned(axis)
            offset = pin.SE3(np.eye(3), axis * float(ch.offset[i]))
        jid = model.addJoint(parent, joint, placement * offset, robot.joint_names[i])
        P = pin.SE3(np.asarray(ch.placement_R[i]).copy(), np.asarray(ch.placement_p[i]).copy())
        inertia = pin.Inertia(
            float(robot.mass[i]), np.asarray(robot.com[i]), np.asarray(robot.inertia[i])
        )
        model.appendBodyToJoint(jid, P.act(inertia), pin.SE3.Identity())
        parent = jid
        placement = P
    tool = pin.SE3(np.eye(3), np.asarray(robot.tool))
    fid = model.addFrame(
        pin.Frame("end_point", parent, 0, placement * tool, pin.FrameType.OP_FRAME)
    )
    model.armature = np.asarray(robot.armature).copy()
    return model, fid


def to_pinocchio(robot: RobotModel) -> tuple[pin.Model, int]:
    """Return the Pinocchio model and the id of the end-point frame."""
    if robot.dh is None:
        return _chain_to_pinocchio(robot)
    model = pin.Model()
    model.gravity = pin.Motion(np.asarray(robot.gravity_vector), np.zeros(3))
    parent = 0
    placement = pin.SE3(robot.base[:3, :3].copy(), robot.base[:3, 3].copy())
    for i in range(robot.n_joints):
        a, alpha, d, off = robot.dh[i]
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        B = _dh_fixed(a, alpha, d, off)
        inertia_dh = pin.Inertia(
            float(robot.mass[i]), np.asarray(robot.com[i]), np.asarray(robot.inertia[i])
        )
        model.appendBodyToJoint(jid, B.act(inertia_dh), pin.SE3.Identity())
        parent = jid
        placement = B
    tool = pin.SE3(np.eye(3), np.asarray(robot.tool))
    fid = model.addFrame(
        pin.Frame("end_point", parent, 0, placement * tool, pin.FrameType.OP_FRAME)
    )
    model.armature = np.asarray(robot.armature).copy()
    return model, fid
