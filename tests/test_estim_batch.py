"""Batch smoothing on GTSAM: estimates within their standard deviations, covariance, NIS, convergence."""


import numpy as np
import pytest
from scipy import stats

from etasl.context import Context
from etasl.estimators import Estimator, Meas
from etasl.estimators.batch import model_of, smooth
from etasl.estimators.data import from_arrays
from etasl.estimators.simulate import simulate_measurements
from estimator_examples import example


TABLE = example("table")
CALIBRATION = example("calibration")


def table_run(seed, n=30):
    spec = TABLE.table_model(Context(), meas_acc=1e-6)
    time, robot = TABLE.robot_poses(n, seed=1000 + seed)
    simulation = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=seed)
    return spec, smooth(spec, simulation.data)


def test_the_table_estimate_is_close_to_the_truth_of_the_seeds_example():
    spec, result = table_run(seed=0, n=20)
    assert result.converged and result.iterations <= 10
    for name, truth in TABLE.TRUTH.items():
        assert abs(result.estimates[name] - truth) < 3 * result.stds[name]
        assert abs(result.estimates[name] - truth) < 0.005  # the seed: 0.2006, 0.2033, -0.2013
    assert result.observability.observable


def test_three_sigma_intervals_cover_the_truth_and_the_nis_is_consistent_over_many_seeds():
    hits, consistent, z_scores = 0, 0, []
    seeds = range(150)
    for seed in seeds:
        spec, result = table_run(seed)
        z = (result.estimate - np.array([TABLE.TRUTH[n] for n in result.names])) / result.std
        z_scores.extend(z)
        hits += int(np.sum(np.abs(z) <= 3))
        consistent += result.consistent
    coverage = hits / (3 * len(seeds))
    assert coverage >= 0.985  # 99.7 % expected; 450 intervals
    assert consistent / len(seeds) >= 0.95  # the verdict uses a 99 % interval
    # the normalized errors are standard normal (the covariance is neither too small nor too large)
    assert 0.85 < np.std(z_scores) < 1.15 and abs(np.mean(z_scores)) < 0.15


def test_the_covariance_is_the_inverse_of_the_information_at_the_solution():
    spec, result = table_run(seed=3, n=15)
    model = model_of(spec)
    # dense Gauss-Newton information of (u, w_1..w_N) from the same CasADi Jacobians
    time, robot = TABLE.robot_poses(15, seed=1003)
    q = np.column_stack([robot[n] for n in spec.robot])
    _, ju, jw = model.evaluate(result.estimate, result.features, q, time)
    n, m = time.size, model.m
    a = np.zeros((n * m + 3, 3 + n))
    for k in range(n):
        a[k * m:(k + 1) * m, :3] = model.whitening @ ju[k]
        a[k * m:(k + 1) * m, 3 + k] = (model.whitening @ jw[k])[:, 0]
    a[n * m:, :3] = np.linalg.inv(np.linalg.cholesky(spec.initial_cov))
    dense = np.linalg.inv(a.T @ a)[:3, :3]
    np.testing.assert_allclose(result.covariance, dense, rtol=1e-4)


def test_jacobians_come_from_the_expression_graphs():
    spec = CALIBRATION.calibration_model(Context())["e"]
    model = model_of(spec)
    rng = np.random.default_rng(0)
    u, w, q, t = spec.initial_value + 0.01, rng.normal(size=(1, 7)), rng.normal(size=(1, 6)), np.zeros(1)
    h, ju, jw = model.evaluate(u, w, q, t)
    eps = 1e-7
    for k in range(u.size):  # finite differences only as the test's oracle
        du = np.zeros(u.size)
        du[k] = eps
        (hp,) = model.evaluate(u + du, w, q, t, jacobians=False)
        (hm,) = model.evaluate(u - du, w, q, t, jacobians=False)
        np.testing.assert_allclose(ju[0][:, k], (hp - hm)[0] / (2 * eps), atol=1e-6)


def test_the_laser_calibration_with_nine_uncertainty_variables():
    spec = CALIBRATION.calibration_model(Context())["e"]
    time, robot = CALIBRATION.robot_poses(1000, seed=5)
    simulation = simulate_measurements(spec, time, robot, CALIBRATION.TRUTH, seed=6)
    result = smooth(spec, simulation.data)
    assert result.converged and result.consistent
    z = {n: (result.estimates[n] - CALIBRATION.TRUTH[n]) / result.stds[n] for n in result.names}
    assert all(abs(v) < 3 for v in z.values()), z
    # the rotation c of the sensor about its beam changes no distance: reported, its estimate is the prior's
    assert result.observability.variables == ("c",)
    assert result.estimates["c"] == pytest.approx(0.0) and result.stds["c"] == pytest.approx(0.5)
    assert result.stds["plane_a"] < 3e-4 and result.stds["x"] < 2e-3


def test_per_measurement_residuals_and_nis_degrees_of_freedom():
    spec, result = table_run(seed=4, n=25)
    distance = result.residuals["distance"]
    assert distance.count == 25 and distance.residuals.shape == (25, 1)
    assert np.all(np.abs(distance.residuals) < 5e-3)  # 1 mm noise
    assert np.max(np.abs(result.residuals["c1"].residuals)) < 1e-8  # the constraint holds
    assert result.dof == pytest.approx(25 - 3, abs=1e-3)  # one row per measurement, 3 parameters, vague prior
    low, high = result.nis_interval
    assert low == pytest.approx(stats.chi2.ppf(0.005, result.dof))
    assert result.nis == pytest.approx(sum(r.nis for r in result.residuals.values()), rel=1e-6)


def test_not_every_measurement_at_every_row():
    spec = TABLE.table_model(Context())
    time, robot = TABLE.robot_poses(40, seed=9)
    measured = {"distance": np.arange(40) % 2 == 0}
    simulation = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=1, measured=measured)
    result = smooth(spec, simulation.data)
    assert result.n_measurements == 20 and result.residuals["distance"].count == 20
    assert all(abs(result.estimates[n] - TABLE.TRUTH[n]) < 3 * result.stds[n] for n in result.names)


def random_walk_spec():
    """A drifting offset p with speed v: dp/dt = v, dv/dt = noise; p measured directly."""
    ctx = Context()
    p = ctx.variable("p", vartype="uncertainty", initial=0.0, weight=1.0)
    v = ctx.variable("v", vartype="uncertainty", initial=0.0, weight=1.0)
    m = Meas(name="z", typeName="measurement", model=p, cov=1e-4)
    return Estimator(context=ctx, name="walk", uncertaintyVar=["p", "v"], measurements=[m],
                     processEquations=[v, 0.0], processCov=[1e-6, 0, 0, 1e-3])


def test_a_process_model_between_time_steps():
    spec = random_walk_spec()
    covered, consistent, runs = 0, 0, 40
    for seed in range(runs):
        time = np.linspace(0.0, 10.0, 101)
        simulation = simulate_measurements(spec, time, {}, {"p": 0.1, "v": 0.2}, seed=seed)
        result = smooth(spec, simulation.data)
        assert result.converged and result.trajectory.shape == (101, 2)
        truth = simulation.truth[-1]
        covered += int(np.all(np.abs(result.estimate - truth) <= 3 * result.std))
        consistent += result.consistent
        # the smoothed trajectory follows the truth within its standard deviations
        errors = np.abs(result.trajectory - simulation.truth) / result.trajectory_std
        assert np.mean(errors < 3) > 0.95
    assert covered >= runs - 2 and consistent >= runs - 3


def test_run_time_measurement_covariance_changes_the_weights():
    spec, result = table_run(seed=2, n=20)
    time, robot = TABLE.robot_poses(20, seed=1002)
    simulation = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=2)
    loose = smooth(spec.at_run_time(meas_cov={"distance": 1e-4}), simulation.data)
    np.testing.assert_allclose(loose.std, 10 * result.std, rtol=1e-3)  # std scales with the measurement std
    np.testing.assert_allclose(loose.estimate, result.estimate, atol=1e-6)


def test_data_from_arrays_matches_the_simulation_format():
    spec = TABLE.table_model(Context())
    time, robot = TABLE.robot_poses(10, seed=1)
    simulation = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=0)
    data = from_arrays(spec, time, robot, {"distance": simulation.data.values["distance"]})
    np.testing.assert_allclose(smooth(spec, data).estimate, smooth(spec, simulation.data).estimate)


def test_the_calibration_estimates_cover_the_truth_over_many_seeds():
    spec = CALIBRATION.calibration_model(Context())["e"]
    truth = np.array([CALIBRATION.TRUTH[n] for n in spec.uncertainty])
    misses, consistent, runs = 0, 0, 25
    for seed in range(runs):
        time, robot = CALIBRATION.robot_poses(200, seed=100 + seed)
        result = smooth(spec, simulate_measurements(spec, time, robot, CALIBRATION.TRUTH, seed=seed).data)
        assert result.converged
        misses += int(np.sum(np.abs(result.estimate - truth) > 3 * result.std))
        consistent += result.consistent
    assert misses <= 3  # 225 intervals, 0.7 misses expected
    assert consistent >= runs - 2


def test_the_optimum_is_the_one_scipy_finds_on_the_same_residuals():
    from scipy.optimize import least_squares

    spec, result = table_run(seed=6, n=15)
    model = model_of(spec)
    time, robot = TABLE.robot_poses(15, seed=1006)
    data = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=6).data
    q = np.column_stack([robot[n] for n in spec.robot])
    z = data.values["distance"][:, 0]
    prior = np.linalg.inv(np.linalg.cholesky(spec.initial_cov))

    def residuals(x):
        u, w = x[:3], x[3:].reshape(-1, 1)
        (h,) = model.evaluate(u, w, q, time, jacobians=False)
        return np.concatenate([h[:, 0] / model.sigma_hard, (h[:, 1] - z) / 1e-3, prior @ (u - spec.initial_value)])

    x0 = np.concatenate([spec.initial_value, result.features[:, 0]])
    solution = least_squares(residuals, x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    np.testing.assert_allclose(solution.x[:3], result.estimate, atol=1e-3 * result.std.min())


@pytest.mark.parametrize("rows", [10, 100, 2048])
def test_native_code_evaluates_as_the_virtual_machine(rows):
    from etasl.estimators.model import compile_model

    spec = CALIBRATION.calibration_model(Context())["e"]
    vm, native = compile_model(spec), compile_model(spec)
    assert native.use_native_code()
    rng = np.random.default_rng(rows)
    args = (rng.normal(size=(rows, vm.n_u)), rng.normal(size=(rows, vm.n_w)), rng.normal(size=(rows, vm.n_q)),
            rng.normal(size=rows))
    z = rng.normal(size=(rows, vm.m))
    for jacobians in (True, False):
        expected, got = vm.evaluate(*args, jacobians=jacobians, Z=z), native.evaluate(*args, jacobians=jacobians, Z=z)
        assert len(got) == len(expected)
        for e, g in zip(expected, got):
            np.testing.assert_allclose(g, e, rtol=1e-12, atol=1e-12)


def test_the_constant_u_step_is_the_one_gtsam_finds_by_eliminating_the_factor_graph():
    from etasl.estimators import batch

    spec = TABLE.table_model(Context(), meas_acc=1e-6)
    time, robot = TABLE.robot_poses(3000, seed=5)
    data = simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=5).data
    problem = batch._Problem(model_of(spec), data)
    U = np.tile(spec.initial_value, (1, 1))
    lin = problem.linearize(U, batch._initial_features(problem, U))
    ours, gtsam_step = batch._eliminate_constant(problem, lin), batch._eliminate_chain(problem, lin)
    np.testing.assert_allclose(ours.dU, gtsam_step.dU, rtol=1e-7)
    np.testing.assert_allclose(ours.dW, gtsam_step.dW, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ours.covariances, gtsam_step.covariances, rtol=1e-6)
    np.testing.assert_allclose(ours.information, gtsam_step.information, rtol=1e-7)


def test_a_large_calibration_runs_on_native_code_and_covers_the_truth():
    from etasl.estimators.batch import NATIVE_ROWS

    spec = TABLE.table_model(Context(), meas_acc=1e-6)
    time, robot = TABLE.robot_poses(NATIVE_ROWS, seed=3)
    result = smooth(spec, simulate_measurements(spec, time, robot, TABLE.TRUTH, seed=3).data)
    assert model_of(spec)._native is not None
    assert result.converged and result.consistent
    for name, truth in TABLE.TRUTH.items():
        assert abs(result.estimates[name] - truth) < 4 * result.stds[name]


def test_without_a_compiler_the_model_stays_on_the_virtual_machine_and_tries_once(monkeypatch):
    from etasl.estimators import model as model_module
    from etasl.estimators.model import compile_model

    builds = []

    def no_compiler(function, with_step=True):
        builds.append(function)
        raise model_module.ControllerError("no C compiler found for native code")

    monkeypatch.setattr(model_module, "build_native", no_compiler)
    model = compile_model(TABLE.table_model(Context()))
    assert not model.use_native_code() and not model.use_native_code()
    assert len(builds) == 1 and model._native is None
    rows = 100  # a call that native code would take: the virtual machine gives it
    h, ju, jw = model.evaluate(np.zeros((rows, model.n_u)), np.ones((rows, model.n_w)), np.zeros((rows, model.n_q)),
                               np.zeros(rows))
    assert h.shape == (rows, model.m) and np.all(np.isfinite(ju)) and np.all(np.isfinite(jw))
