"""Appendix B of the seed in Python: the same context as appendix_b.lua, statement by statement."""

from etasl.expr import Frame, Rotation, Vector, constant, coord_z, origin, vector
from etasl.geometric import trajectory_circular
from etasl.robot_definitions import Robot_bimanual
from etasl.tasklib import collision_constraint


def spec(ctx):
    r = Robot_bimanual(context=ctx, velscale=1, output="matlab")
    collision_constraint(ctx, "robot", r.linklist, K=4)
    for name, link in (("left_elbow", r.elbow_left), ("right_elbow", r.elbow_right)):
        ctx.constraint(name=f"{name}_above_plane", expr=coord_z(origin(link)), target_lower=0.50, priority=1)
    for name, link in (("left_wrist", r.wrist_left), ("right_wrist", r.wrist_right)):
        ctx.constraint(name=f"{name}_above_plane", expr=coord_z(origin(link)), target_lower=0.5, priority=1)
    nominal_velocity = constant(0.2) * ctx.time
    pvL = ctx.variable("progress_left", vartype="feature", initial=0.0)
    ctx.constraint(name="constant_vel_left", expr=pvL - nominal_velocity, K=0, weight=0.1, priority=2)
    lefttraj = trajectory_circular(pvL, Frame(Rotation.Identity(), Vector(0.55, 0.08, 0.4)), 0.15)
    ctx.constraint(name="leftpos", expr=origin(r.leftarm) - lefttraj, K=4, weight=4, priority=2)
    pvR = -constant(0.12) * ctx.time
    righttraj = trajectory_circular(pvR, Frame(Rotation.Identity(), Vector(0.55, -0.08, 0.4)), 0.15)
    ctx.constraint(name="rightpos", expr=origin(r.rightarm) - righttraj, K=4, weight=4, priority=2)
    point_of_interest = origin(r.rightarm)
    distance = ctx.variable("cam_distance", vartype="feature", initial=0.1)
    ctx.constraint(name="camera", expr=point_of_interest - r.head * vector(constant(0), constant(0), distance),
                   K=2, weight=0.1, priority=2)
