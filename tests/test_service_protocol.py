"""The service's payloads, key space, settings and store, without a network."""

import json
import os

import pytest

from etasl.network.session import NetworkConfig, zenoh_config
from etasl.service.config import Limits
from etasl.network.errors import ProtocolError, ServiceError
from etasl.network.keys import KeySpace, check_context_name
from etasl.service.protocol import parse_activate, parse_control, parse_input, parse_upload
from etasl.service.settings import ContextSettings
from etasl.service.specs import build_context
from etasl.service.store import Store, atomic_write
from etasl.service.testing import document, timed_events_context

LIMITS = Limits()


def test_the_key_space_is_built_from_one_prefix():
    keys = KeySpace("lab/etasl")
    assert keys.spec("demo") == "lab/etasl/demo/spec"
    assert keys.input("demo", "target") == "lab/etasl/demo/input/target"
    assert keys.every("status") == "lab/etasl/*/status"
    assert keys.parse("lab/etasl/demo/activate", "activate") == "demo"
    assert keys.parse_named("lab/etasl/demo/input/target", "input") == ("demo", "target")
    assert keys.measurement("demo", "camera") == "lab/etasl/demo/measure/camera"
    assert keys.parse_named("lab/etasl/demo/measure/camera", "measure") == ("demo", "camera")
    with pytest.raises(ProtocolError, match="not of the form"):
        keys.parse_named("lab/etasl/demo/input/camera", "measure")
    with pytest.raises(ProtocolError, match="not a wild card"):
        keys.parse("lab/etasl/*/spec", "spec")


@pytest.mark.parametrize("name", ["", "a/b", "a*", "$x", "-x", "x" * 65, "a b"])
def test_a_context_name_is_one_plain_key_chunk(name):
    with pytest.raises(ProtocolError, match="context name"):
        check_context_name(name)


def test_an_upload_is_lua_a_document_a_file_list_or_files_with_settings():
    assert parse_upload(b"-- lua\nctx = 1", LIMITS).files[0].name == "spec.lua"
    doc = document(timed_events_context())
    assert parse_upload(doc.encode(), LIMITS).files[0].name == "spec.json"
    listed = json.dumps([{"name": "a.lua", "text": "x"}, {"name": "a.fsm.lua", "text": "y"}]).encode()
    files = parse_upload(listed, LIMITS).files
    assert [f.name for f in files] == ["a.lua", "a.fsm.lua"] and files[1].is_statechart
    both = json.dumps({"files": [{"name": "t.json", "text": doc}], "settings": {"rate": 500}}).encode()
    upload = parse_upload(both, LIMITS)
    assert upload.merged_settings(None).rate == 500


@pytest.mark.parametrize("payload, message", [
    (b"", "empty"),
    (b"\xff\xfe", "not UTF-8"),
    (b'[{"name": "x.py", "text": "import os"}]', "Python files are not accepted"),
    (b'[{"name": "../x.lua", "text": ""}]', "no directories"),
    (b'[{"name": "x.sh", "text": ""}]', "unknown file type"),
    (b'[{"name": "a.lua", "text": ""}, {"name": "a.lua", "text": ""}]', "appears twice"),
    (b'{"files": [{"name": "a.lua", "text": ""}], "settings": {"rate": 5000}}', "settings.rate = 5000"),
    (b'{"files": [{"name": "a.lua", "text": ""}], "settings": {"rtae": 5}}', "unknown field 'rtae'"),
    (b'{"files": [], "extra": 1}', "unknown field 'extra'"),
    (b'{"a": NaN}', "invalid JSON|NaN"),
    (b"[" * 100000, "nested too deeply|invalid JSON"),
])
def test_a_bad_upload_is_refused_with_what_is_wrong(payload, message):
    with pytest.raises(ProtocolError, match=message):
        parse_upload(payload, LIMITS)


def test_an_upload_above_the_size_limit_is_refused():
    with pytest.raises(ProtocolError, match="the limit is 100"):
        parse_upload(b"x" * 101, Limits(upload_bytes=100))


def test_activate_control_and_input_payloads():
    assert parse_activate(b" +global.a -global.b ", LIMITS) == "+global.a -global.b"
    assert parse_control(b"fsm task.fsm.lua", LIMITS).argument == "task.fsm.lua"
    with pytest.raises(ProtocolError, match="valid: start, stop, reset"):
        parse_control(b"jump", LIMITS)
    with pytest.raises(ProtocolError, match="takes no argument"):
        parse_control(b"stop now", LIMITS)
    assert parse_input(b"2.5", LIMITS, "x").value == 2.5
    frame = parse_input(b'{"value": [0,0,1,0,0,0,1], "derivative": [0,0,0,0,0,1]}', LIMITS, "f")
    assert frame.derivative[-1] == 1.0
    with pytest.raises(ProtocolError, match="input 'x'"):
        parse_input(b'"text"', LIMITS, "x")


def test_settings_are_checked_and_merged():
    s = ContextSettings.from_json({"rate": 1000, "driver": {"kind": "zenoh", "state_key": "robot/js",
                                                            "command_key": "robot/cmd"}})
    assert s.period == 0.001 and s.driver.kind == "zenoh"
    assert ContextSettings.from_json({"decimation": 2}, s).rate == 1000
    with pytest.raises(ProtocolError, match="needs command_key"):
        ContextSettings.from_json({"driver": {"kind": "zenoh", "state_key": "a"}})
    with pytest.raises(ProtocolError, match="no '\\*'"):
        ContextSettings.from_json({"driver": {"kind": "zenoh", "state_key": "a/*", "command_key": "b"}})
    assert ContextSettings.from_json(s.to_json()) == s


def test_specs_from_documents_and_errors_name_the_file():
    ctx = build_context(parse_upload(document(timed_events_context()).encode(), LIMITS).files)
    assert [m.argument for m in ctx.monitors] == ["e_1", "e_2", "e_3"]
    bad = json.dumps([{"name": "task.json", "text": '{"format": "etasl-spec", "version": 1}'}]).encode()
    with pytest.raises(Exception, match="task.json"):
        build_context(parse_upload(bad, LIMITS).files)


def test_the_store_writes_atomically_and_reads_back(tmp_path):
    store = Store(tmp_path)
    files = parse_upload(b"-- lua", LIMITS).files
    store.save_spec("demo", files, ContextSettings(rate=250), 3)
    store.save_state("demo", {"active": ["global"], "positions": {"q": 0.5}})
    (stored,), problems = store.load_all()
    assert problems == [] and stored.version == 3 and stored.settings.rate == 250
    assert stored.state["positions"] == {"q": 0.5}
    assert not [p for p in os.listdir(tmp_path / "contexts" / "demo") if p.endswith(".tmp")]
    store.delete("demo")
    assert store.load_all() == ([], [])


def test_an_interrupted_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "spec.json"
    atomic_write(path, b"old")

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        atomic_write(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["spec.json"]


def test_zenoh_configuration_defaults_to_loopback_without_scouting():
    config = json.loads(zenoh_config(NetworkConfig(), serving=True).get_json("listen/endpoints"))
    assert config == ["tcp/127.0.0.1:7447"]
    scouting = zenoh_config(NetworkConfig(), serving=True).get_json("scouting/multicast/enabled")
    assert json.loads(scouting) is False
    with pytest.raises(ServiceError, match="both a user and a password"):
        NetworkConfig(user="alice")


def test_a_frame_input_as_position_and_quaternion_with_its_twist_reaches_the_controller():
    from etasl.context import Context
    from etasl.expr import origin
    from etasl.service.context_runner import BuildRequest, ContextRuntime
    from etasl.service.protocol import SpecFile

    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.0)
    target = ctx.create_input_channel_frame("target")
    ctx.constraint(name="c", expr=q, target=0.0)
    ctx.set_output_expression("p", origin(target))
    runtime = ContextRuntime(BuildRequest("f", (SpecFile("spec.json", document(ctx)),), ContextSettings()))
    runtime.start({}, True)
    value = parse_input(b'{"value": [1, 2, 3, 0, 0, 0.7071068, 0.7071068], "derivative": [0.1, 0, 0, 0, 0, 1]}',
                        LIMITS, "target")
    runtime.set_input("target", value)
    runtime.tick(0.01)
    assert runtime.state_message()["outputs"]["p"] == pytest.approx([1, 2, 3])
    matrix = parse_input(json.dumps([[1, 0, 0, 4], [0, 1, 0, 5], [0, 0, 1, 6], [0, 0, 0, 1]]).encode(), LIMITS, "t")
    runtime.set_input("target", matrix)
    runtime.tick(0.01)
    assert runtime.state_message()["outputs"]["p"] == pytest.approx([4, 5, 6])


def test_estimator_settings_take_a_name_or_run_time_values_and_round_trip():
    short = ContextSettings.from_json({"estimator": "conveyor"})
    assert short.estimator.name == "conveyor" and short.estimator.initial_value is None
    full = ContextSettings.from_json({"estimator": {"name": "c", "initial_value": {"a": 1.0}, "initial_cov": [[2.0]],
                                                    "meas_cov": {"m": 0.1}}})
    assert ContextSettings.from_json(full.to_json()) == full  # as stored and restored
    with pytest.raises(ProtocolError, match="settings.estimator.initial_value = 1.0: expected an object, an array or null"):
        ContextSettings.from_json({"estimator": {"name": "c", "initial_value": 1.0}})
    with pytest.raises(ProtocolError, match="settings.estimator: missing field 'name'"):
        ContextSettings.from_json({"estimator": {"initial_cov": 1.0}})


def test_a_file_attached_as_statechart_stays_one_after_it_is_detached():
    attached = ContextSettings.from_json({"fsm": "coordination.lua"})
    detached = ContextSettings.from_json({"fsm": None}, attached)
    assert attached.statecharts == detached.statecharts == ("coordination.lua",) and detached.fsm is None
    assert ContextSettings.from_json(detached.to_json()) == detached
    with pytest.raises(ProtocolError, match="settings.statecharts = 'coordination.lua': expected an array"):
        ContextSettings.from_json({"statecharts": "coordination.lua"})
