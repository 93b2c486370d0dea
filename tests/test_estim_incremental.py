"""Online estimation on iSAM2 (estimators/incremental.py) against the batch smoother; `etasl calibrate
--online`; timed measurement samples in the service; what the check of the estimators found."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from etasl.cli import main
from etasl.context import Context
from etasl.errors import SpecError
from etasl.estimators import Estimator, Meas, UpdateRejected
from etasl.estimators.batch import smooth
from etasl.estimators.data import from_arrays
from etasl.estimators.incremental import IncrementalEstimator
from etasl.estimators.online import RecursiveEstimator, make_estimator, run_online
from etasl.estimators.simulate import simulate_measurements
from estimator_examples import EXAMPLES, example

TABLE = example("table")
CONVEYOR = example("conveyor")


def table_data(seed, n=20, truth=None):
    spec = TABLE.table_model(Context())
    time, robot = TABLE.robot_poses(n, seed=seed)
    return spec, simulate_measurements(spec, time, robot, truth or TABLE.TRUTH, seed=seed).data


def conveyor_data(n, seed=0, dt=0.01):
    spec = CONVEYOR.conveyor_model(Context())
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    x = 0.05 * np.sin(t)  # the robot moves on its own: the camera sees object_pos - x
    camera = np.array([CONVEYOR.true_position(s) for s in t]) - x + CONVEYOR.CAMERA_STD * rng.standard_normal(n)
    return spec, from_arrays(spec, t, {"x": x}, {"camera": camera.reshape(-1, 1)})


# --- 1. the incremental smoother ---------------------------------------------------------------------
def test_the_online_smoother_ends_at_the_batch_estimate_on_every_seed():
    """The seed's table, prior variance 1e8, 1 mm noise, 20 poses: after the last sample the online
    estimate is the batch smoother's within 0.1 sigma (the iterated Kalman filter is not), and the NIS
    per update averages its degrees of freedom."""
    nis, dof, kalman_off = [], [], []
    for seed in range(20):
        spec, data = table_data(seed)
        batch = smooth(spec, data)
        run = run_online(spec, data, "isam2")
        assert not run.refused
        off = np.abs(run.estimator.mean - batch.estimate) / batch.std
        assert np.all(off < 0.1), (seed, off)
        np.testing.assert_allclose(run.estimator.std, batch.std, rtol=0.02)
        nis += [u.nis for u in run.updates]
        dof += [u.dof for u in run.updates]
        kalman = run_online(spec, data, "kalman").estimator
        kalman_off.append(np.max(np.abs(kalman.mean - batch.estimate) / batch.std))
    # the vague prior: the first three samples each determine a direction and count no degree of freedom
    assert dof[:3] == [0, 0, 0] and sum(dof) == 20 * 17
    assert 0.75 < np.sum(nis) / np.sum(dof) < 1.3  # 340 chi-square(1) draws: 1 +- 0.08 (1 sigma)
    assert max(kalman_off) > 0.3  # the filter linearizes each sample once; the smoother relinearizes


def test_a_full_window_folds_old_samples_into_one_linear_factor_and_the_graph_stays_bounded():
    spec, data = table_data(3, n=150)
    batch = smooth(spec, data)
    estimator = IncrementalEstimator(spec, window=20)
    Q = data.robot_matrix(spec.robot)
    sizes = []
    for k in range(data.n):
        estimator.update(Q[k], data.time[k], {"distance": data.values["distance"][k]})
        sizes.append(estimator._isam.getLinearizationPoint().size())
    assert max(sizes) == 1 + 20  # u and the window's feature variables, however many samples came
    # the folded samples keep their linearization at the estimate when they left: close to the batch
    assert np.all(np.abs(estimator.mean - batch.estimate) < 0.3 * batch.std)
    np.testing.assert_allclose(estimator.std, batch.std, rtol=0.05)


def test_a_process_model_keeps_a_state_per_sample_time_within_the_window():
    spec, data = conveyor_data(300)
    batch = smooth(spec, data)
    run = run_online(spec, data, "isam2")
    estimator = run.estimator
    assert estimator._isam.getLinearizationPoint().size() <= 50  # the window of 50 sample times
    assert np.all(np.abs(estimator.mean - batch.estimate) < 0.3 * batch.std)
    np.testing.assert_allclose(estimator.std, batch.std, rtol=0.1)
    assert 0.8 < run.nis / run.dof < 1.25  # 300 updates of one degree of freedom
    kalman = run_online(spec, data, "kalman").estimator  # linear model: both filters agree
    assert np.all(np.abs(kalman.mean - batch.estimate) < 0.3 * batch.std)


@pytest.mark.parametrize("filter", ["isam2", "kalman"])
def test_a_sample_older_than_the_last_update_of_a_process_model_is_refused(filter):
    spec, data = conveyor_data(3)
    estimator = make_estimator(spec, filter)
    estimator.update([0.0], 0.02, {"camera": 0.05})
    estimator.predict(0.05, [0.0])
    estimator.update([0.0], 0.03, {"camera": 0.05})  # late but after the last update: applied at its time
    with pytest.raises(UpdateRejected, match=r"older than the last update \(t = 0.0300 s\)"):
        estimator.update([0.0], 0.01, {"camera": 0.05})


def test_the_gate_refuses_an_outlier_before_it_reaches_the_graph():
    spec, data = table_data(1)
    estimator = IncrementalEstimator(spec, gate=100.0)
    Q = data.robot_matrix(spec.robot)
    for k in range(10):
        estimator.update(Q[k], data.time[k], {"distance": data.values["distance"][k]})
    before, size = estimator.mean.copy(), estimator._isam.getFactorsUnsafe().size()
    with pytest.raises(UpdateRejected, match="refused as an outlier"):
        estimator.update(Q[10], data.time[10], {"distance": 5.0})
    assert np.array_equal(estimator.mean, before) and estimator._isam.getFactorsUnsafe().size() == size


def test_the_filter_is_a_setting():
    from etasl.network.errors import ProtocolError
    from etasl.service.settings import ContextSettings

    assert ContextSettings.from_json({"estimator": "conveyor"}).estimator.filter == "isam2"
    assert ContextSettings.from_json({"estimator": {"name": "c", "filter": "kalman"}}).estimator.filter == "kalman"
    with pytest.raises(ProtocolError, match=r"settings.estimator.filter = 'ukf'; valid: isam2, kalman"):
        ContextSettings.from_json({"estimator": {"name": "c", "filter": "ukf"}})
    spec, _ = table_data(0)
    assert isinstance(make_estimator(spec, "kalman"), RecursiveEstimator)
    assert isinstance(make_estimator(spec), IncrementalEstimator)


# --- etasl calibrate --online -------------------------------------------------------------------------
def table_csv(tmp_path, seed=3, n=25):
    from etasl.estimators.data import write_data

    spec, data = table_data(seed, n)
    path = tmp_path / "data.csv"
    write_data(path, spec, data)
    return path


def test_calibrate_online_writes_the_result_keys_after_the_last_sample(tmp_path, capsys):
    data = table_csv(tmp_path)
    batch, online = tmp_path / "batch.json", tmp_path / "online.json"
    spec = str(EXAMPLES / "table.lua")
    assert main(["calibrate", spec, "--data", str(data), "--out", str(batch)]) == 0
    assert main(["calibrate", spec, "--data", str(data), "--out", str(online), "--online"]) == 0
    assert "online (isam2): 25 updates, 0 refused" in capsys.readouterr().out
    b, o = json.loads(batch.read_text()), json.loads(online.read_text())
    for key in ("estimates", "std", "covariance", "nis", "consistent", "names", "nis_dof"):
        assert key in o
    assert o["online"] and o["filter"] == "isam2" and o["updates"] == 25 and o["consistent"] is True
    for name in b["names"]:
        assert abs(o["estimates"][name] - b["estimates"][name]) < 0.1 * b["std"][name]
        assert o["std"][name] == pytest.approx(b["std"][name], rel=0.02)
    # the innovations of an exact smoother add up to the batch cost, their degrees of freedom to its
    assert o["nis"] == pytest.approx(b["nis"], rel=1e-3) and o["nis_dof"] == pytest.approx(b["nis_dof"])
    assert o["last_update"]["dof"] == 1
    assert main(["calibrate", spec, "--data", str(data), "--out", str(online), "--online", "--filter", "kalman"]) == 0
    assert json.loads(online.read_text())["filter"] == "kalman"


def test_calibrate_takes_run_time_initial_covariances(tmp_path, capsys):
    data = table_csv(tmp_path)
    spec = str(EXAMPLES / "table.py")
    out = tmp_path / "r.json"
    # a height known to 1 um: the data can hardly move it
    assert main(["calibrate", spec, "--data", str(data), "--out", str(out), "--initial", "table_height=0.25",
                 "--initial-cov", "table_height=1e-12"]) == 0
    result = json.loads(out.read_text())
    assert result["estimates"]["table_height"] == pytest.approx(0.25, abs=1e-5)
    assert result["std"]["table_height"] <= 1.001e-6
    # --start: an earlier result's estimates and covariance, in its own variable order
    earlier = {"names": ["table_angle2", "table_height", "table_angle1"],
               "estimates": {"table_angle2": -0.2, "table_height": 0.2, "table_angle1": 0.2},
               "covariance": [[4e-6, 0, 0], [0, 1e-6, 0], [0, 0, 9e-6]]}
    start = tmp_path / "start.json"
    start.write_text(json.dumps(earlier))
    short = tmp_path / "short.csv"
    short.write_text("\n".join(data.read_text().splitlines()[:2]) + "\n")  # one sample
    assert main(["calibrate", spec, "--data", str(short), "--out", str(out), "--start", str(start)]) == 0
    result = json.loads(out.read_text())
    # the oracle: the Python API's run-time level, the covariance in uncertaintyVar order
    table = TABLE.table_model(Context()).at_run_time(initial_value=earlier["estimates"],
                                                     initial_cov=np.diag([1e-6, 9e-6, 4e-6]))
    from etasl.estimators.data import load_data

    expected = smooth(table, load_data(table, short))
    for name in table.uncertainty:
        assert result["estimates"][name] == pytest.approx(expected.estimates[name], abs=1e-12)
        assert result["std"][name] == pytest.approx(expected.stds[name], rel=1e-9)
    assert result["std"]["table_angle1"] < 3e-3 and result["std"]["table_angle2"] < 2e-3
    assert result["nis_dof"] == pytest.approx(1.0, abs=0.05)  # the informative prior counts: 1 row, no free variable
    assert main(["calibrate", spec, "--data", str(data), "--out", str(out), "--initial-cov", "nope=1"]) == 2
    assert "--initial-cov nope: not an uncertainty variable" in capsys.readouterr().err


# --- 7. details of the check ----------------------------------------------------------------------------
def test_a_variable_whose_posterior_stays_vague_is_unobservable_though_its_share_is_small():
    """All samples from one point near the origin: the data give the height plus small multiples of
    the angles; the height's share of the unobservable directions is below 1 %, but its posterior
    std (hundreds of metres) is the vague prior's, so it is reported."""
    spec = TABLE.table_model(Context())
    n = 10
    robot = {"x": [0.02] * n, "y": [0.03] * n, "z": [0.8] * n, "a": [0.0] * n, "b": [3.1] * n}
    result = smooth(spec, from_arrays(spec, np.arange(n) * 1.0, robot, {"distance": [[0.6]] * n}))
    obs = result.observability
    shares = [abs(d.get("table_height", 0.0)) / max(abs(v) for v in d.values()) for d in obs.directions]
    assert max(shares) < 0.1 and result.stds["table_height"] > 100.0
    assert "table_height" in obs.variables and not obs.observable


def test_a_variable_the_data_hardly_inform_is_unobservable():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty", initial=0.0, weight=1.0)
    v = ctx.variable("v", vartype="uncertainty", initial=0.0, weight=1.0)
    spec = Estimator(context=ctx, name="e", uncertaintyVar=["u", "v"],
                     measurements=[Meas(name="m", model=u, cov=1e-4), Meas(name="n", model=v, cov=100.0)])
    result = smooth(spec, from_arrays(spec, [0.0], {}, {"m": [[0.1]], "n": [[0.1]]}))
    assert not result.observability.directions  # the data inform v, a little: std 0.995 of its prior's
    assert result.std[1] > 0.99 and result.observability.variables == ("v",)
    assert "hardly reduce the uncertainty of v" in result.observability.describe()


def scalar(prior_variance):
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty", initial=0.0, weight=prior_variance)
    return Estimator(context=ctx, name="e", uncertaintyVar=["u"], measurements=[Meas(name="m", model=u, cov=1.0)])


def test_the_nis_degrees_of_freedom_count_an_informative_prior():
    """z_k = u + v_k, v_k ~ N(0, 1), u ~ N(0, p): the minimum cost (prior included) is chi-square with
    N degrees of freedom when the prior is a real one; with a vague prior it has N - 1."""
    n = 5
    informative, vague = scalar(1.0), scalar(1e8)
    data = from_arrays(informative, np.arange(n) * 1.0, {}, {"m": np.zeros((n, 1))})
    assert smooth(informative, data).dof == pytest.approx(n)
    assert smooth(vague, from_arrays(vague, np.arange(n) * 1.0, {}, {"m": np.zeros((n, 1))})).dof == \
        pytest.approx(n - 1, abs=1e-6)
    rng = np.random.default_rng(5)
    nis = []
    for _ in range(300):  # the truth drawn from the prior: the oracle is the chi-square mean, N
        z = rng.standard_normal() + rng.standard_normal((n, 1))
        nis.append(smooth(informative, from_arrays(informative, np.arange(n) * 1.0, {}, {"m": z})).nis)
    assert np.mean(nis) == pytest.approx(n, abs=3 * math.sqrt(2 * n / 300))


# --- 2. timed samples in the service --------------------------------------------------------------------
MOVING = """require("context")
require("estimcontext")
local x = Variable{context=ctx, name="x", vartype="robot", initial=0.0}
local y = Variable{context=ctx, name="y", vartype="robot", initial=0.0}
local p = Variable{context=ctx, name="p", vartype="uncertainty", initial=0.0, weight=1.0}
Constraint{context=ctx, name="move", expr=x - 0.1*time, K=4}
Constraint{context=ctx, name="rest", expr=y, K=4}
local camera = Meas{name="camera", typeName="measurement", model=p - x, cov=1e-8}
Estimator{context=ctx, name="e", uncertaintyVar={"p"}, measurements={camera}}
"""
P_TRUE, DT = 0.3, 0.01


def moving_runtime(filter="isam2"):
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import SpecFile
    from etasl.service.settings import ContextSettings

    settings = ContextSettings.from_json({"estimator": {"name": "e", "filter": filter}})
    runtime = ContextRuntime(BuildRequest("cam", (SpecFile("cam.lua", MOVING),), settings))
    runtime.start({}, True)
    return runtime


def run_with_late_samples(timed, latency=0.055, ticks=150, filter="isam2"):
    """A camera on the robot (moving at 0.1 m/s) sees a fixed object; each sample is sent ``latency``
    after it was taken, with its time or (untimed) without."""
    from etasl.service.protocol import MeasurementSample

    runtime = moving_runtime(filter)
    states = []
    for k in range(ticks):
        states.append((runtime.controller.time, runtime.driver.positions()[0]))
        times = np.array([s[0] for s in states])
        taken = runtime.controller.time - latency
        if k % 10 == 9 and taken > 0:
            x = np.interp(taken, times, [s[1] for s in states])  # the robot moves linearly within a tick
            runtime.measure("camera", MeasurementSample((P_TRUE - x,), taken if timed else None))
        runtime.tick(DT)
    return runtime


@pytest.mark.parametrize("filter", ["isam2", "kalman"])
def test_a_late_sample_with_its_time_is_applied_at_that_time(filter):
    timed = run_with_late_samples(True, filter=filter)
    estimate = timed.estimates["values"]["p"]
    assert timed.estimates["updates"] == 15 and timed.estimates["refused"] == 0
    assert abs(estimate - P_TRUE) < 1e-5  # the robot's position at the sample's time, interpolated
    untimed = run_with_late_samples(False, filter=filter).estimates["values"]["p"]
    assert untimed - P_TRUE == pytest.approx(0.1 * 0.055, rel=0.1)  # applied at the next tick: 5.5 mm off


@pytest.mark.parametrize("filter", ["isam2", "kalman"])
def test_a_sample_stamped_with_a_state_messages_time_is_applied_at_its_positions(filter):
    """A camera that sees the robot through the state messages: each sample is computed from one
    message's positions and stamped with its time, and arrives some ticks later. The message's time
    and positions belong to the same instant, so the estimate is exact while the robot moves."""
    from etasl.service.protocol import MeasurementSample

    runtime, messages = moving_runtime(filter), []
    for k in range(150):
        runtime.tick(DT)
        messages.append(runtime.state_message())
        if k % 10 == 9:  # the image of three ticks ago
            image = messages[-4]
            x = image["positions"]["x"]
            runtime.measure("camera", MeasurementSample((P_TRUE - x,), image["time"]))
    assert runtime.estimates["updates"] == 14 and runtime.estimates["refused"] == 0  # the 15th comes after
    assert abs(runtime.estimates["values"]["p"] - P_TRUE) < 1e-6  # one tick off would be 1 mm
    positions = [m["positions"]["x"] for m in messages]
    assert positions[-1] > 0.1 and messages[1]["time"] - messages[0]["time"] == pytest.approx(DT)


def test_a_sample_older_than_the_history_or_ahead_of_the_clock_is_refused_with_a_reason():
    from etasl.service.context_runner import HISTORY_SECONDS
    from etasl.service.protocol import MeasurementSample

    runtime = moving_runtime()
    for _ in range(int(1.5 / DT)):
        runtime.tick(DT)
    now = runtime.controller.time
    oldest = now - HISTORY_SECONDS
    with pytest.raises(SpecError, match=rf"older than the state history \(oldest state t = {oldest:.2f}"):
        runtime.measure("camera", MeasurementSample((0.1,), now - 1.2))
    with pytest.raises(SpecError, match="ahead of the context's clock"):
        runtime.measure("camera", MeasurementSample((0.1,), now + 0.5))
    with pytest.raises(SpecError, match="q: no robot joint 'z'; the joints: x, y"):
        runtime.measure("camera", MeasurementSample((0.1,), now - 0.1, {"z": 1.0}))
    # the joints a sample gives are used as given (the others from the history)
    runtime.measure("camera", MeasurementSample((P_TRUE - 0.5,), now - 0.1, {"x": 0.5}))
    runtime.tick(DT)
    assert runtime.estimates["values"]["p"] == pytest.approx(P_TRUE, abs=1e-5)


def test_the_measure_payload_may_carry_time_and_joint_positions():
    from etasl.network.errors import ProtocolError
    from etasl.service.config import Limits
    from etasl.service.protocol import MeasurementSample, parse_measurement

    limits = Limits()
    assert parse_measurement(b"[0.1, 0.2]", limits, "m") == MeasurementSample((0.1, 0.2))
    assert parse_measurement(b"0.5", limits, "m") == MeasurementSample((0.5,))
    assert parse_measurement(b'{"value": 0.5, "time": 1.25, "q": {"x": 0.2}}', limits, "m") == \
        MeasurementSample((0.5,), 1.25, {"x": 0.2})
    assert parse_measurement(b'{"value": [1, 2], "time": 3, "q": [0.1, 0.2]}', limits, "m") == \
        MeasurementSample((1.0, 2.0), 3.0, (0.1, 0.2))
    with pytest.raises(ProtocolError, match="an object has the fields value and, optionally, time and q"):
        parse_measurement(b'{"value": 0.5, "stamp": 1}', limits, "m")
    with pytest.raises(ProtocolError, match="expected a number .seconds on the context's clock"):
        parse_measurement(b'{"value": 0.5, "time": "now"}', limits, "m")
    with pytest.raises(ProtocolError, match="joint positions q need the time"):
        parse_measurement(b'{"value": 0.5, "q": [1]}', limits, "m")
