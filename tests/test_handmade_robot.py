"""Appendix C: a robot defined by hand, without a URDF, is just expressions of robot variables."""

import numpy as np
from scipy.spatial.transform import Rotation as R

from etasl.context import Context
from etasl.expr import Frame, constant, origin
from etasl.geometric import rotate_x, rotate_z, translate_z
from etasl.sim import simulate

LENGTHS = (0.310, 0.4, 0.390, 0.078)


def define_robot_serial(ctx, base):
    """The seed's 7-dof serial robot."""
    L1, L2, L3, L4 = (constant(v) for v in LENGTHS)
    q = [ctx.variable(f"q{i}", vartype="robot", initial=0.3) for i in range(1, 8)]
    elbow = base * rotate_z(q[0]) * translate_z(L1) * rotate_x(q[1]) * rotate_z(q[2]) * translate_z(L2) * rotate_x(q[3])
    wrist = elbow * rotate_z(q[4]) * translate_z(L3)
    ee = wrist * rotate_x(q[5]) * rotate_z(q[6]) * translate_z(L4)
    return {"elbow": elbow, "wrist": wrist, "ee": ee}


def numpy_chain(q):
    def rz(a):
        return _homogeneous(R.from_euler("z", a).as_matrix(), np.zeros(3))

    def rx(a):
        return _homogeneous(R.from_euler("x", a).as_matrix(), np.zeros(3))

    def tz(d):
        return _homogeneous(np.eye(3), np.array([0, 0, d]))

    L1, L2, L3, L4 = LENGTHS
    return rz(q[0]) @ tz(L1) @ rx(q[1]) @ rz(q[2]) @ tz(L2) @ rx(q[3]) @ rz(q[4]) @ tz(L3) @ rx(q[5]) @ rz(q[6]) @ tz(L4)


def _homogeneous(rotation, position):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, position
    return m


def test_handmade_chain_matches_the_product_of_elementary_transforms():
    ctx = Context()
    robot = define_robot_serial(ctx, Frame.Identity())
    q = np.random.default_rng(3).uniform(-2, 2, 7)
    values = {f"q{i + 1}": v for i, v in enumerate(q)}
    assert np.allclose(robot["ee"].value(values), numpy_chain(q), atol=1e-12)


def test_handmade_robot_reaches_a_point_with_its_end_effector():
    ctx = Context()
    robot = define_robot_serial(ctx, Frame.Identity())
    goal = constant([0.3, 0.2, 0.6])
    ctx.constraint(name="reach", expr=origin(robot["ee"]) - goal, K=4)
    trace = simulate(ctx, duration=3.0, dt=0.01)
    q = [trace.column(f"q{i}")[-1] for i in range(1, 8)]
    assert np.linalg.norm(numpy_chain(q)[:3, 3] - [0.3, 0.2, 0.6]) < 1e-4
