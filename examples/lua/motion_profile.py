"""The trapezoidal motion profile example in Python: the same context as motion_profile.lua."""

from etasl.expr import constant, coord_x, coord_y, origin
from etasl.geometric import rotate_z, translate_x
from etasl.motionprofile import MotionProfileTrapezoidal


def spec(ctx):
    q1 = ctx.variable("q1", vartype="robot", initial=-1.0)
    q2 = ctx.variable("q2", vartype="robot", initial=-2.0)
    mp = MotionProfileTrapezoidal()
    mp.setProgress(ctx.time)
    maxvel, maxacc = constant(1.5), constant(0.5)
    mp.addOutput(constant(-1.0), constant(2.0), maxvel, maxacc)
    mp.addOutput(constant(-2.0), constant(2.0), maxvel, maxacc)
    ctx.constraint(name="follow_q1", expr=q1 - mp.get_output_profile(0), K=4)
    ctx.constraint(name="follow_q2", expr=q2 - mp.get_output_profile(1), K=4)
    ctx.monitor(name="done", expr=ctx.time - mp.get_duration(), upper=0.0, actionname="exit", argument="e_done")
    tip = rotate_z(q1) * translate_x(0.5) * rotate_z(q2) * translate_x(0.4)
    ctx.set_output_expression("tip_x", coord_x(origin(tip)))
    ctx.set_output_expression("tip_y", coord_y(origin(tip)))
