"""Robot definitions for task specifications: ``Robot_bimanual`` is the seed's demonstrator robot.

The demonstrator's robot is the PR2 of example-robot-data (two 7-dof arms, a torso lift, a pan-tilt
head with a camera): 17 robot joints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .context import Context
from .errors import SpecError
from .expr.types import Frame
from .robot import UrdfExpr
from .tasklib import Capsule, LinkPair

# A start posture away from the circles, inside every joint limit.
PR2_START = {
    "torso_lift_joint": 0.1,
    "l_shoulder_pan_joint": 0.4, "r_shoulder_pan_joint": -0.4,
    "l_shoulder_lift_joint": 0.3, "r_shoulder_lift_joint": 0.3,
    "l_upper_arm_roll_joint": 0.3, "r_upper_arm_roll_joint": -0.3,
    "l_elbow_flex_joint": -1.2, "r_elbow_flex_joint": -1.2,
    "l_forearm_roll_joint": 0.0, "r_forearm_roll_joint": 0.0,
    "l_wrist_flex_joint": -0.6, "r_wrist_flex_joint": -0.6,
    "l_wrist_roll_joint": 0.0, "r_wrist_roll_joint": 0.0,
    "head_pan_joint": 0.0, "head_tilt_joint": 0.5,
}

OUTPUTS = (None, "matlab", "csv", "trace")

_LINKS = {
    "leftarm": "l_gripper_tool_frame", "rightarm": "r_gripper_tool_frame",
    "head": "wide_stereo_optical_frame",
    "shoulder_left": "l_upper_arm_roll_link", "shoulder_right": "r_upper_arm_roll_link",
    "elbow_left": "l_elbow_flex_link", "elbow_right": "r_elbow_flex_link",
    "wrist_left": "l_wrist_flex_link", "wrist_right": "r_wrist_flex_link",
}


@dataclass
class BimanualRobot:
    """The frames a bimanual task uses (with respect to the robot base) and its link capsules."""

    frames: dict[str, Frame]
    linklist: list[LinkPair] = field(default_factory=list)

    def __getattr__(self, name: str) -> Frame:
        try:
            return self.frames[name]
        except KeyError:
            raise AttributeError(name) from None


def _capsules(f: dict[str, Frame], side: str) -> list[tuple[str, Capsule]]:
    return [
        (f"upperarm_{side}", Capsule(f[f"shoulder_{side}"], f[f"elbow_{side}"], 0.06)),
        (f"forearm_{side}", Capsule(f[f"elbow_{side}"], f[f"wrist_{side}"], 0.05)),
        (f"hand_{side}", Capsule(f[f"wrist_{side}"], f[f"{side}arm"], 0.04)),
    ]


def Robot_bimanual(context: Context, velscale: float = 1.0, output: str | None = None) -> BimanualRobot:
    """The PR2 with its joint variables, position limits (hard) and velocity limits (scaled by velscale).

    ``output`` asks for the joints in the run's log (the seed's "matlab"): every run's trace has a
    column per robot joint, so "matlab", "csv" and "trace" all mean that; other values are refused.
    """
    if output not in OUTPUTS:
        raise SpecError(f"Robot_bimanual: output = {output!r}; valid: {', '.join(repr(o) for o in OUTPUTS)}")
    urdf = UrdfExpr(K_limits=4.0, velocity_scale=velscale)
    urdf.readFromFile("pr2")
    for key, link in _LINKS.items():
        urdf.addTransform(key, link, "base_footprint")
    frames = urdf.getExpressions(context)
    context.set_initial_scalar_values({j: v for j, v in PR2_START.items() if context.has_variable(j)})
    left, right = _capsules(frames, "left"), _capsules(frames, "right")
    pairs = [LinkPair(f"{na}-{nb}", a, b) for na, a in left for nb, b in right]
    return BimanualRobot(frames, pairs)
