"""The seed's second example in Python: calibrating the pose of a laser distance sensor on a robot.

A laser distance sensor is mounted at an unknown pose (x, y, z, a, b, c) on the robot's end effector
and measures the distance to a calibration plane of unknown pose (plane_a, plane_b, plane_d) while
the robot moves in six degrees of freedom. The robot's nominal pose (pos_x ... pos_c) is uncertain
too: the uncertainty feature variables upos_x ... upos_c are the real pose, tied to the nominal one by
measurement constraints with covariance meas_acc_rob. Nine uncertainty variables in all.

The rotation c of the sensor about its own beam does not change any distance: the data cannot
determine it, and the estimator reports it as unobservable (its estimate stays the prior's).
"""

import math

import numpy as np

from etasl.expr import constant, coord_z, inv, vector
from etasl.geometric import rotate_x, rotate_y, rotate_z, translate_x, translate_y, translate_z
from etasl.estimators import Estimator, Meas

UNCERTAINTY = ("x", "y", "z", "a", "b", "c", "plane_a", "plane_b", "plane_d")
TRUTH = {"x": 0.02, "y": -0.015, "z": 0.12, "a": math.pi - 0.05, "b": 0.04, "c": 0.1,
         "plane_a": 0.03, "plane_b": -0.02, "plane_d": -0.05}
ROBOT = ("pos_x", "pos_y", "pos_z", "pos_a", "pos_b", "pos_c")


def calibration_model(ctx, initial_value=None, meas_acc=1e-6, meas_acc_rob=1e-8):
    """The seed's ``calibration_model(initial_value, meas_acc, meas_acc_rob)`` (variances)."""
    r = {}
    pos_x = ctx.variable("pos_x", vartype="robot", initial=0.0)
    pos_y = ctx.variable("pos_y", vartype="robot", initial=0.0)
    pos_z = ctx.variable("pos_z", vartype="robot", initial=0.0)
    pos_a = ctx.variable("pos_a", vartype="robot", initial=0.0)
    pos_b = ctx.variable("pos_b", vartype="robot", initial=0.0)
    pos_c = ctx.variable("pos_c", vartype="robot", initial=0.0)
    u_pos_x = ctx.variable("upos_x", vartype="uncertaintyfeature", initial=0.0)
    u_pos_y = ctx.variable("upos_y", vartype="uncertaintyfeature", initial=0.0)
    u_pos_z = ctx.variable("upos_z", vartype="uncertaintyfeature", initial=0.0)
    u_pos_a = ctx.variable("upos_a", vartype="uncertaintyfeature", initial=0.0)
    u_pos_b = ctx.variable("upos_b", vartype="uncertaintyfeature", initial=0.0)
    u_pos_c = ctx.variable("upos_c", vartype="uncertaintyfeature", initial=0.0)
    robot = (translate_x(u_pos_x) * translate_y(u_pos_y) * translate_z(u_pos_z)
             * rotate_x(u_pos_a) * rotate_y(u_pos_b) * rotate_z(u_pos_c))
    # we do not know the relative position of the sensor image plane and the markers:
    u_x = ctx.variable("x", vartype="uncertainty", initial=0.0, weight=0.04)
    u_y = ctx.variable("y", vartype="uncertainty", initial=0.0, weight=0.04)
    u_z = ctx.variable("z", vartype="uncertainty", initial=0.1, weight=0.04)
    u_a = ctx.variable("a", vartype="uncertainty", initial=math.pi, weight=0.25)
    u_b = ctx.variable("b", vartype="uncertainty", initial=0.0, weight=0.25)
    u_c = ctx.variable("c", vartype="uncertainty", initial=0.0, weight=0.25)
    sensor_location = robot * translate_x(u_x) * translate_y(u_y) * translate_z(u_z) * rotate_x(u_a) \
        * rotate_y(u_b) * rotate_z(u_c)
    # we do not know the location of the calibration plane:
    u_plane_a = ctx.variable("plane_a", vartype="uncertainty", initial=0.0, weight=0.25)
    u_plane_b = ctx.variable("plane_b", vartype="uncertainty", initial=0.0, weight=0.25)
    u_plane_d = ctx.variable("plane_d", vartype="uncertainty", initial=0.0, weight=0.04)
    calib_plane = rotate_x(u_plane_a) * rotate_y(u_plane_b) * translate_z(u_plane_d)
    u_distance = ctx.variable("distance", vartype="uncertaintyfeature", initial=0.0, weight=1e8)
    p1 = sensor_location * vector(constant(0), constant(0), u_distance)
    c = Meas(name="c", typeName="constraint", model=[coord_z(inv(calib_plane) * p1)])
    m = Meas(name="distance_meas", typeName="measurement", model=[u_distance], cov=meas_acc)
    # handling uncertain robot position measurements: pos_x is the nominal, noisy, position of the
    # robot; u_pos_x is the underlying real position of the robot
    m_pos = [Meas(name=f"pos_{k}_meas", typeName="constraint", model=[u - p], cov=[meas_acc_rob])
             for k, u, p in zip("xyzabc", (u_pos_x, u_pos_y, u_pos_z, u_pos_a, u_pos_b, u_pos_c),
                                (pos_x, pos_y, pos_z, pos_a, pos_b, pos_c))]
    r["e"] = Estimator(context=ctx, name="estimator", measurements=[c, m, *m_pos], uncertaintyVar=list(UNCERTAINTY),
                       uncertaintyFeatureVar=["distance", "upos_x", "upos_y", "upos_z", "upos_a", "upos_b", "upos_c"],
                       initialValue=initial_value)
    return r


def robot_poses(n, seed=0, dt=0.01):
    """n nominal robot poses above the plane, in all six degrees of freedom (time, {name: values})."""
    rng = np.random.default_rng(seed)
    robot = {"pos_x": rng.uniform(-0.3, 0.3, n), "pos_y": rng.uniform(-0.3, 0.3, n),
             "pos_z": rng.uniform(0.3, 0.6, n), "pos_a": rng.uniform(-0.35, 0.35, n),
             "pos_b": rng.uniform(-0.35, 0.35, n), "pos_c": rng.uniform(-math.pi, math.pi, n)}
    return np.arange(n) * dt, robot


def spec(ctx, params):
    calibration_model(ctx, params.get("initial_value"), float(params.get("meas_acc", 1e-6)),
                      float(params.get("meas_acc_rob", 1e-8)))
