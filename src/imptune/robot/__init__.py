"""Robot models: D-H kinematics, dynamics kernels, presets and inverse kinematics."""

from imptune.robot.inverse_kinematics import (
    inverse_kinematics,
    project_to_workspace,
    reachability,
)
from imptune.robot.model import RobotModel
from imptune.robot.presets import PRESETS, paper_robot, planar_2r, puma560, robot_preset

__all__ = [
    "PRESETS",
    "RobotModel",
    "inverse_kinematics",
    "paper_robot",
    "planar_2r",
    "project_to_workspace",
    "puma560",
    "reachability",
    "robot_preset",
]
