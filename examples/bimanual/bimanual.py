"""The seed's demonstrator (section 2 and Appendix B) on the PR2.

Both hands follow overlapping horizontal circles. The right hand runs at a constant speed; the left
hand's position on its circle is a feature variable (progress_left) that follows 0.2 m/s softly
(K = 0, low weight), so it slows down or backs off when the arms would collide. The head camera
follows the right hand through a feature variable (cam_distance). Elbows and wrists stay above a
plane; joint position and velocity limits hold; background constraints keep the posture.

Run:  etasl simulate examples/bimanual/bimanual.py --duration 12 --out out/bimanual_trace.csv
"""

from functools import reduce

from etasl.expr import Frame, Rotation, Vector, constant, coord_x, coord_y, coord_z, minimum, norm, origin, vector
from etasl.geometric import trajectory_circular
from etasl.robot_definitions import PR2_START, Robot_bimanual
from etasl.tasklib import collision_constraint, desired_joint_positions, link_distance

CIRCLE_RADIUS = 0.15
LEFT_CENTER = Vector(0.55, 0.08, 0.8)
RIGHT_CENTER = Vector(0.55, -0.08, 0.8)
PLANE_HEIGHT = 0.6
COLLISION_MARGIN = 0.02


def spec(ctx):
    # a small regularization, so joint velocity costs do not slow the path variable down
    ctx.set_solver_property("regularization", 1e-6)
    r = Robot_bimanual(context=ctx, velscale=1.0)
    collision_constraint(ctx, "robot", r.linklist, K=4, margin=COLLISION_MARGIN)

    # some postural constraints:
    for name in ("elbow_left", "elbow_right", "wrist_left", "wrist_right"):
        ctx.constraint(name=f"{name}_above_plane", expr=coord_z(origin(getattr(r, name))),
                       target_lower=PLANE_HEIGHT, priority=1)
    desired_joint_positions(ctx, "background", PR2_START, K=1, weight=1e-5)

    # circle left: the path variable follows 0.2 m/s, but may slow down (K = 0: no catching up)
    nominal = constant(0.2) * ctx.time
    pvL = ctx.variable("progress_left", vartype="feature", initial=0.0)
    ctx.constraint(name="constant_vel_left", expr=pvL - nominal, K=0, weight=0.1, priority=2)
    lefttraj = trajectory_circular(pvL, Frame(Rotation.Identity(), LEFT_CENTER), CIRCLE_RADIUS)
    ctx.constraint(name="leftpos", expr=origin(r.leftarm) - lefttraj, K=4, weight=4, priority=2)

    # circle right, at a constant speed:
    pvR = -constant(0.12) * ctx.time
    righttraj = trajectory_circular(pvR, Frame(Rotation.Identity(), RIGHT_CENTER), CIRCLE_RADIUS)
    ctx.constraint(name="rightpos", expr=origin(r.rightarm) - righttraj, K=4, weight=4, priority=2)

    # looking at the right end effector with the head camera:
    distance = ctx.variable("cam_distance", vartype="feature", initial=0.1)
    camera_point = r.head * vector(constant(0), constant(0), distance)
    ctx.constraint(name="camera", expr=origin(r.rightarm) - camera_point, K=2, weight=0.1, priority=2)

    # outputs for the trace and the plots
    for side, frame, traj in (("left", r.leftarm, lefttraj), ("right", r.rightarm, righttraj)):
        position = origin(frame)
        for axis, coordinate in (("x", coord_x), ("y", coord_y), ("z", coord_z)):
            ctx.set_output_expression(f"{side}_{axis}", coordinate(position))
        ctx.set_output_expression(f"{side}_error", norm(position - traj))
    ctx.set_output_expression("min_link_distance", reduce(minimum, (link_distance(p) for p in r.linklist)))
    ctx.set_output_expression("camera_error", norm(origin(r.rightarm) - camera_point))
