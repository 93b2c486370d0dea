"""Simulated measurements: features solved under the constraints, seeded noise from the covariances."""


import numpy as np
import pytest

from etasl.context import Context
from etasl.estimators import Estimator, Meas, SimulationError
from etasl.estimators.batch import model_of
from etasl.estimators.simulate import simulate_measurements
from estimator_examples import example


TABLE = example("table")
CALIBRATION = example("calibration")


def test_the_laser_spot_lies_on_the_true_table_and_the_noise_has_the_given_std():
    spec = TABLE.table_model(Context(), meas_acc=1e-6)
    time, robot = TABLE.robot_poses(4000, seed=3)
    simulation = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=7)
    model = model_of(spec)
    q = np.column_stack([robot[n] for n in spec.robot])
    truth = np.array([TABLE.TRUTH[n] for n in spec.uncertainty])
    (h,) = model.evaluate(truth, simulation.features, q, time, jacobians=False)
    assert np.max(np.abs(h[:, 0])) < 1e-12  # the constraint: the spot is on the table
    noise = simulation.data.values["distance"][:, 0] - simulation.features[:, 0]
    assert np.std(noise) == pytest.approx(1e-3, rel=0.05) and abs(np.mean(noise)) < 1e-4


def test_a_seed_gives_the_same_data_and_another_seed_other_data():
    spec = TABLE.table_model(Context())
    time, robot = TABLE.robot_poses(10, seed=3)
    a = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=1).data.values["distance"]
    b = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=1).data.values["distance"]
    c = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=2).data.values["distance"]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_constraints_with_a_covariance_draw_the_real_robot_pose():
    spec = CALIBRATION.calibration_model(Context(), meas_acc_rob=1e-6)["e"]
    time, robot = CALIBRATION.robot_poses(3000, seed=1)
    simulation = simulate_measurements(spec, time, robot, CALIBRATION.TRUTH, seed=2)
    real_x = simulation.features[:, spec.features.index("upos_x")]
    assert np.std(real_x - robot["pos_x"]) == pytest.approx(1e-3, rel=0.05)  # meas_acc_rob = (1 mm)^2


def test_constraints_that_cannot_hold_are_an_error_naming_the_row():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    q = ctx.variable("q", vartype="robot")
    w = ctx.variable("w", vartype="uncertaintyfeature", initial=1.0)
    # w * w = q - u has no solution where q < u (row 3 here)
    spec = Estimator(context=ctx, name="e", uncertaintyVar=["u"], uncertaintyFeatureVar=["w"],
                     measurements=[Meas(name="c", typeName="constraint", model=w * w - q + u),
                                   Meas(name="m", model=w, cov=1e-4)])
    with pytest.raises(SimulationError, match="row 3: the measurement constraints cannot be satisfied"):
        simulate_measurements(spec, [0, 1, 2, 3], {"q": [2.0, 3.0, -1.0, 2.0]}, {"u": 0.5}, seed=0)


def test_features_without_a_determining_constraint_are_an_error():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    w = ctx.variable("w", vartype="uncertaintyfeature")
    spec = Estimator(context=ctx, name="e", uncertaintyVar=["u"], uncertaintyFeatureVar=["w"],
                     measurements=[Meas(name="m", model=w + u, cov=1e-4)])
    with pytest.raises(SimulationError, match="row 1: the measurement constraints do not determine"):
        simulate_measurements(spec, [0, 1], {}, {"u": 0.5}, seed=0)


def test_missing_true_values_and_robot_values_are_named():
    spec = TABLE.table_model(Context())
    time, robot = TABLE.robot_poses(5, seed=3)
    with pytest.raises(SimulationError, match="no true value for uncertainty variable.*table_angle2"):
        simulate_measurements(spec, time, robot, {"table_height": 0.2, "table_angle1": 0.1})
    del robot["z"]
    with pytest.raises(SimulationError, match="no values for robot variable.*z"):
        simulate_measurements(spec, time, robot, TABLE.TRUTH)
