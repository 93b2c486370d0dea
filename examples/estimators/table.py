"""The seed's table estimator in Python: a laser distance sensor on a 6-dof Cartesian robot measures
the distance to a table of unknown height and two unknown angles.

The laser spot is ee * (0, 0, d) with d = sensor_distance, an uncertainty feature variable; the
measurement constraint says the spot lies on the table (its z in the table frame is 0) and the
measurement says the sensor reads d. Run as a spec file (``etasl calibrate table.py ...``) or import
``table_model``.
"""

from etasl.expr import constant, coord_z, inv, vector
from etasl.geometric import rotate_x, rotate_y, rotate_z, translate_x, translate_y, translate_z
from etasl.estimators import Estimator, Meas

TRUTH = {"table_height": 0.2, "table_angle1": 0.2, "table_angle2": -0.2}


def table_model(ctx, initial_value=None, meas_acc=1e-6):
    """The seed's ``table_model(initial_value, meas_acc)``: meas_acc is the distance variance."""
    q1 = ctx.variable("x", vartype="robot", initial=0.0, weight=1.0)
    q2 = ctx.variable("y", vartype="robot", initial=0.0, weight=1.0)
    q3 = ctx.variable("z", vartype="robot", initial=0.0, weight=1.0)
    q4 = ctx.variable("a", vartype="robot", initial=0.0, weight=1.0)
    q5 = ctx.variable("b", vartype="robot", initial=0.0, weight=1.0)
    q6 = ctx.variable("c", vartype="robot", initial=0.0, weight=1.0)
    ee = translate_x(q1) * translate_y(q2) * translate_z(q3) * rotate_z(q4) * rotate_y(q5) * rotate_z(q6)
    # table:
    table_height = ctx.variable("table_height", vartype="uncertainty", initial=0.3, weight=1e8)
    table_angle1 = ctx.variable("table_angle1", vartype="uncertainty", initial=0.1, weight=1e8)
    table_angle2 = ctx.variable("table_angle2", vartype="uncertainty", initial=-0.1, weight=1e8)
    table = translate_z(table_height) * rotate_x(table_angle1) * rotate_y(table_angle2)
    # sensor model:
    sensor_distance = ctx.variable("sensor_distance", vartype="uncertaintyfeature", initial=0.3, weight=1e8)
    laser_spot = ee * vector(constant(0.0), constant(0.0), sensor_distance)
    m1 = Meas(name="c1", typeName="constraint", model=coord_z(inv(table) * laser_spot))
    m2 = Meas(name="distance", typeName="measurement", model=sensor_distance, cov=meas_acc)
    return Estimator(context=ctx, name="table_estimator",
                     uncertaintyVar=["table_height", "table_angle1", "table_angle2"],
                     uncertaintyFeatureVar=["sensor_distance"], measurements=[m1, m2], initialValue=initial_value)


def spec(ctx, params):
    table_model(ctx, params.get("initial_value"), float(params.get("meas_acc", 1e-6)))


def robot_poses(n, seed=0, dt=0.1):
    """n robot poses 0.8 m above the origin with the laser pointing down at the table (time, {name: values})."""
    import math

    import numpy as np

    rng = np.random.default_rng(seed)
    robot = {"x": rng.uniform(-0.5, 0.5, n), "y": rng.uniform(-0.5, 0.5, n), "z": np.full(n, 0.8),
             "a": rng.uniform(-math.pi, math.pi, n), "b": math.pi + rng.uniform(-0.2, 0.2, n), "c": np.zeros(n)}
    return np.arange(n) * dt, robot
