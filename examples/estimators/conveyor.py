"""Online estimation beside a task: a robot follows an object on a conveyor belt of unknown speed.

A one-axis robot (joint ``x``) carries a camera that sees the object's position relative to the
robot: camera = object_pos - x + noise, delivered each tick through the input channel ``camera``.
The object's position and the belt's speed are uncertainty variables with the process model

    d object_pos / dt = belt_speed,    d belt_speed / dt = n,   n white noise (the speed drifts),

and the task keeps x on the object: Constraint{expr = x - object_pos}. The estimator publishes
object_pos and its rate belt_speed into the task, so the controller's feedforward moves with the
belt; without the estimator object_pos stays at its initial value and the robot stays behind.
"""

import math

from etasl.estimators import Estimator, Meas

CAMERA_STD = 1e-3  # m
SPEED_PSD = 1e-4  # (m/s)^2 / s: how fast the belt speed may drift


def true_position(t: float) -> float:
    """The object's real position: 0.05 m at t = 0, speed 0.1 + 0.02 sin(0.5 t) m/s."""
    return 0.05 + 0.1 * t - 0.04 * (math.cos(0.5 * t) - 1.0)


def conveyor_model(ctx, K: float = 4.0):
    x = ctx.variable("x", vartype="robot", initial=0.0)
    object_pos = ctx.variable("object_pos", vartype="uncertainty", initial=0.0, weight=0.1 ** 2)
    belt_speed = ctx.variable("belt_speed", vartype="uncertainty", initial=0.0, weight=0.2 ** 2)
    ctx.create_input_channel_scalar("camera", 0.0)
    ctx.constraint(name="track", expr=x - object_pos, K=K)
    camera = Meas(name="camera", typeName="measurement", model=object_pos - x, cov=CAMERA_STD ** 2)
    return Estimator(context=ctx, name="conveyor", uncertaintyVar=["object_pos", "belt_speed"], measurements=[camera],
                     processEquations=[belt_speed, 0.0], processCov=[0.0, 0.0, 0.0, SPEED_PSD])


def spec(ctx, params):
    conveyor_model(ctx, float(params.get("K", 4.0)))
