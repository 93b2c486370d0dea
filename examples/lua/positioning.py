"""Section 3 of the seed in Python: the same context as positioning.lua."""

from etasl.expr import Vector, constant, norm, origin
from etasl.robot_definitions import Robot_bimanual


def define_positioning_task(ctx, name, robot, pos):
    with ctx.group(name):
        d_neutral = origin(robot.leftarm) - constant(pos)
        ctx.constraint(name="left_to_neutral", expr=d_neutral, priority=2, K=1)
        ctx.monitor(name="reached", expr=norm(d_neutral), lower=0.001, upper=1e20, actionname="event",
                    argument="e_arrived")


def spec(ctx):
    rob = Robot_bimanual(context=ctx, velscale=0.3)
    define_positioning_task(ctx, "going_to_neutral", rob, Vector(0.6, 0.4, 0.7))
    define_positioning_task(ctx, "going_to_pos1", rob, Vector(0.4, 0.4, 0.7))
    define_positioning_task(ctx, "going_to_pos2", rob, Vector(0.8, 0.4, 0.7))
    ctx.monitor(name="absolute_time", expr=ctx.time, lower=-1.0, upper=30.0, actionname="event",
                argument="e_time_elapsed")
    ctx.activate_cmd("+global.going_to_neutral")
