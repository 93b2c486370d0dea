"""Robot models: URDF -> expression graphs of link frames (UrdfExpr), joint variables and limits."""

from .catalog import ROBOTS, find_robot_urdf, robots_directory
from .kinematics import Kinematics, chain_joints, joint_motion, joint_variables, link_frame, link_frames
from .model import JointInfo, Mimic, RobotModel
from .urdf import UrdfExpr, initial_value

__all__ = [
    "ROBOTS",
    "JointInfo",
    "Kinematics",
    "Mimic",
    "RobotModel",
    "UrdfExpr",
    "chain_joints",
    "find_robot_urdf",
    "initial_value",
    "joint_motion",
    "joint_variables",
    "link_frame",
    "link_frames",
    "robots_directory",
]
