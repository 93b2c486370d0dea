"""`etasl simulate ... --rerun FILE.rrd` and `etasl calibrate ... --rerun FILE.rrd`: the recording is
read back (rerun.chunk.RrdReader) and compared with the trace and the calibration result. The web
target in a browser: tests/test_rerun_web.py."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun

from etasl.cli import main

EXAMPLES = Path(__file__).parents[1] / "examples"

ARM_URDF = """<?xml version="1.0"?>
<robot name="planar_arm">
  <link name="base"/>
  <link name="upper"><visual><geometry><box size="1 0.05 0.05"/></geometry></visual></link>
  <link name="fore"><visual><geometry><box size="1 0.05 0.05"/></geometry></visual></link>
  <link name="tip"/>
  <joint name="q1" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="2"/></joint>
  <joint name="q2" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="2"/></joint>
  <joint name="to_tip" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="1 0 0"/></joint>
</robot>
"""

# The arm of arm.urdf (beside this file) moves its tip from (2, 0) to (1.2, 0.9) and finishes there.
REACH_SPEC = '''from pathlib import Path

from etasl.expr import coord_x, coord_y, origin
from etasl.robot import UrdfExpr


def spec(ctx):
    arm = UrdfExpr()
    arm.readFromFile(Path(__file__).with_name("arm.urdf"))
    arm.addTransform("tip", "tip", "base")
    tip = origin(arm.getExpressions(ctx)["tip"])
    ctx.constraint(name="x", expr=coord_x(tip), target=1.2, K=4)
    ctx.constraint(name="y", expr=coord_y(tip), target=0.9, K=4)
    dx, dy = coord_x(tip) - 1.2, coord_y(tip) - 0.9
    ctx.monitor(name="arrived", expr=dx * dx + dy * dy, lower=1e-6, actionname="exit")
    ctx.set_output_expression("tip", tip)
    ctx.set_output_expression("tip_x", coord_x(tip))
'''


def read_recording(path):
    """{entity: [(sim_time or None, {column: value})]} of every row, static rows with time None."""
    rows = {}
    for chunk in rerun.chunk.RrdReader(str(path)).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if ":" in n]
        times = (batch.column("sim_time").cast("int64").to_pylist() if "sim_time" in batch.schema.names
                 else [None] * batch.num_rows)
        values = {n: batch.column(n).to_pylist() for n in names}
        for k, t in enumerate(times):
            rows.setdefault(chunk.entity_path, []).append((None if t is None else t / 1e9,
                                                           {n: values[n][k] for n in names}))
    for entity in rows:
        rows[entity].sort(key=lambda row: -1.0 if row[0] is None else row[0])
    return rows


def series(rows, entity):
    """(times, values rows x lines) of a time series entity."""
    samples = [(t, r["Scalars:scalars"]) for t, r in rows[entity] if t is not None and "Scalars:scalars" in r]
    return np.array([t for t, _ in samples]), np.array([v for _, v in samples])


def texts(rows, entity):
    return [(t, text) for t, r in rows.get(entity, []) for text in r.get("TextLog:text") or []]


def read_trace(path):
    with open(path) as handle:
        return list(csv.DictReader(handle))


@pytest.fixture
def reach(tmp_path):
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    (tmp_path / "reach.py").write_text(REACH_SPEC)
    return tmp_path


def test_simulate_streams_the_run_on_the_simulated_clock_to_an_rrd_file(reach, capsys):
    recording, trace_file = reach / "reach.rrd", reach / "trace.csv"
    code = main(["simulate", str(reach / "reach.py"), "--duration", "5", "--out", str(trace_file),
                 "--robot", str(reach / "arm.urdf"), "--rerun", str(recording)])
    assert code == 0
    assert f"Rerun: {recording}" in capsys.readouterr().out
    trace, rows = read_trace(trace_file), read_recording(recording)
    time = np.array([float(r["time"]) for r in trace])
    # the robot, from its URDF, and the transform of each joint at every tick
    assert "/reach/planar_arm" in rows and "/reach/planar_arm/visual_geometries/fore/visual_0" in rows
    q1_transforms = [t for t, r in rows["/reach/robot/joints/q1"] if t is not None]
    assert np.allclose(q1_transforms, time)
    # the joints on the simulated clock: the trace's rows, tick by tick
    t, q = series(rows, "/reach/joints")
    assert np.allclose(t, time)
    assert np.allclose(q, [[float(r["q1"]), float(r["q2"])] for r in trace])
    # constraint errors: the tip starts at (2, 0), the targets are x = 1.2 and y = 0.9
    t, errors = series(rows, "/reach/constraints")
    assert np.allclose(errors[0], [0.8, -0.9])
    assert np.all(np.abs(errors[-1]) < 2e-3)
    # the monitor's value is the squared distance to the target; the scalar output is in the trace
    _, monitor = series(rows, "/reach/monitors")
    assert np.allclose(monitor[:, 0], errors[:, 0] ** 2 + errors[:, 1] ** 2)
    _, tip_x = series(rows, "/reach/outputs")
    assert np.allclose(tip_x[:, 0], [float(r["tip_x"]) for r in trace])
    assert len([s for s, _ in rows["/reach/outputs/tip"] if s is not None]) == len(trace)  # the tip as a point
    # velocities: what moved the robot to the next row
    _, qdot = series(rows, "/reach/velocities")
    q = np.array([[float(r["q1"]), float(r["q2"])] for r in trace])
    assert np.allclose(q[1:], q[:-1] + 0.01 * qdot[:-1])
    # events, groups and status as text, at their times
    finished = [float(r["time"]) for r in trace if r["events"] == "e_finished"]
    assert texts(rows, "/reach/events") == [(pytest.approx(finished[0]), "e_finished")]
    assert texts(rows, "/reach/groups") == [(0.0, "global")]
    assert [text for _, text in texts(rows, "/reach/status")] == ["running", "finished"]


def test_a_statechart_s_states_are_logged_as_text_when_they_change(tmp_path):
    recording, trace_file = tmp_path / "fsm.rrd", tmp_path / "trace.csv"
    statechart = next((EXAMPLES / "fsm").glob("positioning?fsm.lua"))  # the statechart of positioning.lua
    code = main(["simulate", str(EXAMPLES / "fsm" / "positioning.lua"), "--fsm", str(statechart), "--duration", "20",
                 "--out", str(trace_file), "--rerun", str(recording)])
    assert code == 0
    trace, rows = read_trace(trace_file), read_recording(recording)
    ticked = trace[:-1]  # the last row is the state after the last tick: no sample of a tick
    changes = [(float(r["time"]), r["fsm_state"]) for k, r in enumerate(ticked)
               if k == 0 or r["fsm_state"] != ticked[k - 1]["fsm_state"]]
    assert len(changes) >= 3
    logged = texts(rows, "/positioning/statechart")
    assert [text for _, text in logged] == [state for _, state in changes]
    assert np.allclose([t for t, _ in logged], [t for t, _ in changes])
    groups = [text for _, text in texts(rows, "/positioning/groups")]
    assert {"global global.going_to_pos1", "global global.going_to_pos2"} <= set(groups)


@pytest.mark.parametrize("options, message", [
    (["--robot", "no_such_robot", "--rerun", "x.rrd"], "unknown robot 'no_such_robot'"),
    (["--robot", "panda"], "--robot is an option of --rerun: give --rerun too"),
    (["--rerun-linger", "3"], "--rerun-linger is an option of --rerun: give --rerun too"),
    (["--rerun", "web", "0"], "--rerun web 0: web viewer port (PORT) '0' is not an integer 1..65535"),
    (["--rerun", "a.rrd", "b.rrd"], "--rerun a.rrd b.rrd: use spawn, web [PORT [GRPC_PORT]], grpc [URL] or FILE.rrd"),
])
def test_bad_rerun_options_are_refused_before_the_run(reach, capsys, options, message):
    code = main(["simulate", str(reach / "reach.py"), "--duration", "1", *options])
    captured = capsys.readouterr()
    assert code == 2 and message in captured.err
    assert "simulated" not in captured.out
    assert not list(reach.glob("*.rrd"))


def test_calibrate_shows_each_measurement_against_the_model_at_the_estimate(tmp_path, capsys):
    from test_estim_cli import TRUTH, trajectory

    spec, data, recording = EXAMPLES / "estimators" / "table.py", tmp_path / "data.csv", tmp_path / "cal.rrd"
    assert main(["simulate-measurements", str(spec), "--trajectory", str(trajectory(tmp_path / "t.csv")), *TRUTH,
                 "--seed", "3", "--out", str(data)]) == 0
    code = main(["calibrate", str(spec), "--data", str(data), "--out", str(tmp_path / "result.json"),
                 "--rerun", str(recording)])
    assert code == 0 and f"Rerun: {recording}" in capsys.readouterr().out
    result = json.loads((tmp_path / "result.json").read_text())
    rows = {}
    for chunk in rerun.chunk.RrdReader(str(recording)).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            rows.setdefault(chunk.entity_path, {}).setdefault(name, []).extend(batch.column(name).to_pylist())
    base = "/table_estimator/distance"
    assert f"{base}/measured" in rows and f"{base}/predicted" in rows
    assert not any("/c1/" in entity for entity in rows)  # a constraint (c1 = 0) has no measured values
    in_file = [float(r["distance"]) for r in read_trace(data)]
    measured, predicted = (rows[f"{base}/{kind}"] for kind in ("measured", "predicted"))
    assert measured["row"] == predicted["row"] == list(range(len(in_file)))
    assert np.allclose([v[0] for v in measured["Scalars:scalars"]], in_file)
    difference = np.array(measured["Scalars:scalars"]) - np.array(predicted["Scalars:scalars"])
    assert np.allclose(np.sqrt(np.mean(difference ** 2, axis=0)), result["residuals"]["distance"]["rms"])
    assert 0 < np.abs(difference).max() < 0.01  # the fitted model: within the noise of the data, not the data
    texts = [t for entity, r in rows.items() if entity.startswith("/table_estimator/estimates/")
             for t in r["TextLog:text"]]
    for name, value in result["estimates"].items():
        assert [f"{name} = {value:.6g} (std {result['std'][name]:.3g})"] in texts, texts


def test_only_a_web_target_goes_on_serving_after_the_run():
    from types import SimpleNamespace

    from etasl.dashboard import keep_serving

    said = []
    assert not keep_serving(SimpleNamespace(target="run.rrd", address="run.rrd"), None, said.append)  # at once
    assert not keep_serving(SimpleNamespace(target="grpc", address="rerun+http://127.0.0.1:9876/proxy"), None, said.append)
    assert said == []
    assert not keep_serving(SimpleNamespace(target="web 19090 19876", address="the web viewer at URL"), 0.1, said.append)
    assert said == ["serving the web viewer at URL for 0.1 s"]


def test_a_web_run_ends_even_when_its_server_holds_the_exit():
    # after Ctrl-C, a --rerun web run leaves within SHUTDOWN_S with its own exit code, whatever holds it
    held = "import time, etasl.ending as e; e.end_after(0.2, 3); time.sleep(60)"
    done = subprocess.run([sys.executable, "-c", held], capture_output=True, timeout=30)
    assert done.returncode == 3
