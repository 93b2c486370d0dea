"""Recordings as MCAP with ROS 2 messages (etasl.recording): `etasl simulate --out run.mcap` and
`etasl record CTX --out run.mcap`, read back with rosbags, a reader that shares no code with the writer
(mcap + mcap-ros2-support): its own MCAP parser, and the standard ROS 2 message types of its type
store (the types the ROS 2 tools decode with)."""

from __future__ import annotations

import csv
import math
import textwrap
import threading
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from etasl.cli import main
from etasl.clients.client import EtaslClient
from etasl.recording import RecordingError, McapRecording, message_definition, topic_names
from etasl.service.testing import endpoint, running_service, wait_for

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)

TASK = textwrap.dedent('''
    from etasl.expr import constant, coord_x, coord_y, frame, norm, rot_z, vector
    from etasl.service.testing import planar_arm


    def spec(ctx):
        q1, q2, tip = planar_arm(ctx)
        for name, (x, y) in {"going_to_pos1": (1.0, 1.2), "going_to_pos2": (1.4, 0.8)}.items():
            with ctx.group(name):
                d = tip - vector(constant(x), constant(y), constant(0.0))
                ctx.constraint(name="tip_x", expr=coord_x(d), K=4)
                ctx.constraint(name="tip_y", expr=coord_y(d), K=4)
                ctx.monitor(name="reached", expr=norm(d), lower=0.001, actionname="event", argument="e_arrived")
        ctx.variable("slider", vartype="feature", initial=0.25)
        ctx.constraint(name="posture", expr=q2 - constant(0.6), K=1, weight=1e-3)
        ctx.set_output_expression("tool", frame(rot_z(q1 + q2), tip))
        ctx.set_output_expression("tip_x", coord_x(tip))
        ctx.set_output_expression("tip_y", coord_y(tip))
        ctx.set_output_expression("angle", q1 + q2)
''')

CHART = textwrap.dedent('''
    local state, trans = rfsm.state, rfsm.trans
    return state {
       entry = function() ctx:activate_cmd('+global') end,
       trans{ src='initial', tgt='going_to_pos1' },
       going_to_pos1 = state {
          entry = function() ctx:activate_cmd('+global.going_to_pos1') end,
          exit = function() ctx:activate_cmd('-global.going_to_pos1') end
       },
       going_to_pos2 = state {
          entry = function() ctx:activate_cmd('+global.going_to_pos2') end,
          exit = function() ctx:activate_cmd('-global.going_to_pos2') end
       },
       done = state { entry = function() ctx:setFinishStatus() end },
       trans{ src='going_to_pos1', tgt='going_to_pos2', events={'going_to_pos1.e_arrived'} },
       trans{ src='going_to_pos2', tgt='done', events={'going_to_pos2.e_arrived'} },
    }
''')
STATES = ["root.going_to_pos1", "root.going_to_pos2", "root.done"]
EVENTS = ["going_to_pos1.e_arrived", "going_to_pos2.e_arrived"]
TYPES = {"/joint_states": "sensor_msgs/msg/JointState", "/features": "sensor_msgs/msg/JointState",
         "/tf": "tf2_msgs/msg/TFMessage", "/events": "std_msgs/msg/String", "/fsm_state": "std_msgs/msg/String",
         "/outputs/tip_x": "std_msgs/msg/Float64", "/outputs/tip_y": "std_msgs/msg/Float64",
         "/outputs/angle": "std_msgs/msg/Float64"}


@pytest.fixture
def files(tmp_path):
    (tmp_path / "task.py").write_text(TASK)
    (tmp_path / "task.fsm.lua").write_text(CHART)
    return tmp_path


def read_back(path):
    """{topic: [(log time ns, message)]} and {topic: type}, through rosbags and its ROS 2 types."""
    messages, types = {}, {}
    with Reader(path) as reader:
        for c in reader.connections:
            types[c.topic] = c.msgtype
            assert _fields(c.msgdef.data) == _fields(TYPESTORE.generate_msgdef(c.msgtype, ros_version=2)[0]), c.topic
        for c, t, raw in reader.messages():
            messages.setdefault(c.topic, []).append((t, TYPESTORE.deserialize_cdr(raw, c.msgtype)))
    return messages, types


def _fields(definition: str) -> dict[str, list[str]]:
    """A concatenated ROS 2 message definition as {type: field lines}: what a schema-driven reader
    (Foxglove) decodes with; ``None`` is the top-level type."""
    parts = {}
    for block in definition.split("=" * 80):
        lines = [line.strip() for line in block.strip().splitlines() if line.strip() and not line.startswith("#")]
        name = lines.pop(0).removeprefix("MSG: ") if lines and lines[0].startswith("MSG: ") else None
        parts[name] = lines
    return parts


def stamp(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def runs(values):
    return [v for i, v in enumerate(values) if i == 0 or values[i - 1] != v]


def test_simulate_writes_mcap_by_the_suffix_and_the_messages_are_the_trace(files, capsys):
    common = [str(files / "task.py"), "--fsm", str(files / "task.fsm.lua"), "--duration", "8", "--dt", "0.01"]
    assert main(["simulate", *common, "--out", str(files / "run.csv")]) == 0
    assert main(["simulate", *common, "--out", str(files / "run.mcap")]) == 0
    assert "trace in" in capsys.readouterr().out
    assert (files / "run.csv").read_text().startswith("time,q1,q2,slider,")  # CSV stays the default
    with (files / "run.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    messages, types = read_back(files / "run.mcap")

    assert types == TYPES
    joint_states = messages["/joint_states"]
    for topic in ("/joint_states", "/features", "/tf", "/outputs/angle"):
        assert len(messages[topic]) == len(rows), topic  # one message per row
    # the simulated clock: log time and header stamp are each row's time
    k = len(rows) // 2
    t, js = joint_states[k]
    assert t == stamp(js) == round(float(rows[k]["time"]) * 1e9)
    assert list(js.name) == ["q1", "q2"]
    assert js.position[0] == pytest.approx(float(rows[k]["q1"]), abs=1e-12)
    assert js.position[1] == pytest.approx(float(rows[k]["q2"]), abs=1e-12)
    # the velocity is what the tick sent: the next row's position is q + qdot dt
    assert js.velocity[0] == pytest.approx((float(rows[k + 1]["q1"]) - float(rows[k]["q1"])) / 0.01, rel=1e-6)
    assert list(messages["/features"][k][1].name) == ["slider"]
    # the Frame output as a transform world -> tool: the tip and a rotation of angle about z
    (transform,) = messages["/tf"][k][1].transforms
    assert (transform.header.frame_id, transform.child_frame_id) == ("world", "tool")
    assert transform.transform.translation.x == pytest.approx(float(rows[k]["tip_x"]), abs=1e-12)
    assert transform.transform.translation.y == pytest.approx(float(rows[k]["tip_y"]), abs=1e-12)
    angle = float(rows[k]["angle"])
    q = transform.transform.rotation
    assert abs(q.z * math.cos(angle / 2) - q.w * math.sin(angle / 2)) < 1e-9 and abs(q.x) + abs(q.y) < 1e-12
    assert messages["/outputs/angle"][k][1].data == pytest.approx(angle, abs=1e-12)
    # the statechart state when it changes, and each event at the time of its tick
    fsm = messages["/fsm_state"]
    assert [m.data for _, m in fsm] == runs([r["fsm_state"] for r in rows]) == STATES
    assert fsm[1][0] == round(float(next(r for r in rows if r["fsm_state"] == STATES[1])["time"]) * 1e9)
    fired = [(round(float(r["time"]) * 1e9), r["events"]) for r in rows if r["events"]]
    assert [(t, m.data) for t, m in messages["/events"]] == fired and [e for _, e in fired] == EVENTS


def test_record_writes_a_running_context_as_the_service_publishes_it(files, tmp_path, capsys):
    with running_service(None) as served, EtaslClient(served.network) as client:
        connect = ["--connect", endpoint(served.port)]
        assert main(["upload", "demo", str(files / "task.py"), str(files / "task.fsm.lua"), "--fsm", "task.fsm.lua",
                     "--decimation", "1", "--rate", "100", "--no-start", *connect]) == 0
        states = []
        client.subscribe_state("demo", states.append)

        def start_later():
            time.sleep(1.0)  # the recorder subscribes first
            client.control("demo", "start")

        starter = threading.Thread(target=start_later)
        starter.start()
        out = tmp_path / "run.mcap"
        assert main(["record", "demo", "--out", str(out), "--duration", "6", *connect]) == 0
        starter.join()
    printed = capsys.readouterr().out
    assert f"recording context demo to {out}" in printed and "/joint_states" in printed
    messages, types = read_back(out)

    assert types == TYPES
    joint_states = messages["/joint_states"]
    assert len(joint_states) > 150  # every tick (decimation 1) of 3 s at 100 Hz
    stamps = [stamp(m) for _, m in joint_states]
    assert stamps == sorted(stamps) and all(t == s for (t, _), s in zip(joint_states, stamps))
    # a state sample that a second subscriber saw is in the recording at its controller time
    sample = next(s for s in states if s["tick"] > 50 and s["positions"])
    by_time = {t: m for t, m in joint_states}
    recorded = by_time[round(sample["time"] * 1e9)]
    assert list(recorded.position) == pytest.approx([sample["positions"]["q1"], sample["positions"]["q2"]], abs=1e-12)
    tool = {t: m.transforms[0] for t, m in messages["/tf"]}[round(sample["time"] * 1e9)]
    assert [tool.transform.translation.x, tool.transform.translation.y] == pytest.approx(
        [sample["outputs"]["tip_x"], sample["outputs"]["tip_y"]], abs=1e-12)
    assert [m.data for _, m in messages["/fsm_state"]] == STATES
    assert [m.data for _, m in messages["/events"]] == EVENTS
    arrived = messages["/events"][0][0]
    assert arrived == next(t for t, m in messages["/fsm_state"] if m.data == STATES[1])  # the tick that moved it


def test_topics_of_outputs_are_valid_ros_names_and_distinct():
    topics = topic_names(["tip.x", "tip x", "3d", "ok_name"])
    assert topics["tip.x"] == "/outputs/tip_x" and topics["tip x"] == "/outputs/tip_x_2"
    assert topics["3d"] == "/outputs/_3d" and topics["ok_name"] == "/outputs/ok_name"


def test_message_definitions_carry_each_type_they_use_once():
    text = message_definition("tf2_msgs/TFMessage")
    assert _fields(text) == _fields(TYPESTORE.generate_msgdef("tf2_msgs/msg/TFMessage", ros_version=2)[0])
    assert text.count("MSG: std_msgs/Header") == 1


def test_a_recording_says_what_is_wrong(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(RecordingError, match="cannot write the recording"):
        McapRecording(tmp_path / "file" / "run.mcap")
    with McapRecording(tmp_path / "run.mcap") as rec:
        with pytest.raises(RecordingError, match="finite and >= 0"):
            rec.event(-1.0, "e")
        with pytest.raises(RecordingError, match="4x4 homogeneous"):
            rec.frames(0.0, {"tool": np.eye(3)})
    assert main(["record", "demo", "--out", str(tmp_path / "run.csv"), "--connect", "tcp/127.0.0.1:1"]) == 2
