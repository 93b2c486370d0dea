"""Appendix C of the seed in Python: the same context as appendix_c.lua."""

from etasl.expr import Frame, Vector, cached, constant, coord_z, norm, origin
from etasl.geometric import rotate_x, rotate_z, translate_z


def define_robot_serial(ctx, base):
    L1, L2, L3, L4 = constant(0.310), constant(0.4), constant(0.390), constant(0.078)
    q1, q2, q3, q4, q5, q6, q7 = (ctx.variable(f"q{i}", vartype="robot") for i in range(1, 8))
    robot = {}
    robot["elbow"] = cached(base * rotate_z(q1) * translate_z(L1) * rotate_x(q2) * rotate_z(q3) * translate_z(L2)
                            * rotate_x(q4))
    robot["wrist"] = cached(robot["elbow"] * rotate_z(q5) * translate_z(L3))
    robot["ee"] = cached(robot["wrist"] * rotate_x(q6) * rotate_z(q7) * translate_z(L4))
    return robot


def spec(ctx):
    r = define_robot_serial(ctx, Frame.Identity())
    ctx.set_initial_scalar_values({"q2": 0.3, "q4": 0.6, "q6": 0.3})
    ctx.constraint(name="ee_at_goal", expr=origin(r["ee"]) - Vector(0.3, 0.2, 0.6), K=2)
    ctx.constraint(name="elbow_height", expr=coord_z(origin(r["elbow"])), target_lower=0.5, priority=1)
    ctx.set_output_expression("ee_error", norm(origin(r["ee"]) - Vector(0.3, 0.2, 0.6)))
