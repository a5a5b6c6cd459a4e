"""Robot models: serial chains (D-H or description files), dynamics kernels, presets, IK."""

from imptune.robot.chain import JointChain
from imptune.robot.description import load_robot
from imptune.robot.inverse_kinematics import (
    inverse_kinematics,
    project_to_workspace,
    reachability,
)
from imptune.robot.model import RobotModel
from imptune.robot.presets import PRESETS, paper_robot, planar_2r, puma560, robot_preset

__all__ = [
    "PRESETS",
    "JointChain",
    "RobotModel",
    "inverse_kinematics",
    "load_robot",
    "paper_robot",
    "planar_2r",
    "project_to_workspace",
    "puma560",
    "reachability",
    "robot_preset",
]
