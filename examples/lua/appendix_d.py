"""Appendix D of the seed in Python: the same context as appendix_d.lua."""

from etasl.expr import Frame, Rotation, Vector, cached, constant, coord_x, coord_y, coord_z, inv
from etasl.geometric import rotate_y, rotate_z


def camera_model(cu, cv, alpha, f, CF, p):
    p_rel = cached(inv(CF) * p)
    u = constant(cu) + constant(f * alpha) * coord_x(p_rel) / coord_z(p_rel)
    v = constant(cv) + constant(f) * coord_y(p_rel) / coord_z(p_rel)
    return u, v


def spec(ctx):
    alpha, f, cu, cv = 1, 1920 / 0.036 * 0.050, 960, 640
    pan = ctx.variable("pan", vartype="robot")
    tilt = ctx.variable("tilt", vartype="robot")
    mount = Frame(Rotation(0, 0, 1, -1, 0, 0, 0, -1, 0))
    camera = rotate_z(pan) * rotate_y(tilt) * mount
    point = Vector(2.0, 0.3, 0.4)
    px, py = camera_model(cu, cv, alpha, f, camera, point)
    ctx.constraint(name="image_u", expr=px, target=cu, K=2)
    ctx.constraint(name="image_v", expr=py, target=cv, K=2)
    ctx.set_output_expression("u", px)
    ctx.set_output_expression("v", py)
