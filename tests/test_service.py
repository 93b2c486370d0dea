"""The controller service over real Zenoh sessions on 127.0.0.1 (peer mode, scouting off, free ports)."""

import contextlib
import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from etasl.clients.client import ClientError, EtaslClient
from etasl.clients.watch import find_value
from etasl.errors import EtaslError
from etasl.network.session import NetworkConfig, open_session
from etasl.network.errors import ServiceError
from etasl.service.testing import (client_network, endpoint, free_port, positioning_context, running_service,
                                   timed_events_context, wait_for)

ZENOH = str(Path(sys.executable).parent / "zenoh")
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture
def served(tmp_path):
    with running_service(tmp_path / "store") as svc:
        yield svc


@pytest.fixture
def client(served):
    with EtaslClient(served.network) as c:
        yield c


def test_upload_then_run_then_events_in_order(client):
    events, states = [], []
    client.subscribe_events("demo", events.append)
    client.subscribe_state("demo", states.append)
    summary = client.upload_document("demo", timed_events_context(), settings={"rate": 200, "decimation": 5})
    assert summary["robot_joints"] == ["q"] and summary["replaced"] is False
    wait_for(lambda: len(events) >= 3)
    assert [e.name for e in events] == ["e_1", "e_2", "e_3"]
    assert [e.tick for e in events] == sorted(e.tick for e in events)
    assert events[0].time > 0.05 and events[0].source == "global.at_1"
    wait_for(lambda: len(states) >= 3)
    times = [s["time"] for s in states]
    assert times == sorted(times) and states[-1]["positions"].keys() == {"q"}
    assert "global.follow" in states[-1]["constraints"]


def test_activation_from_the_zenoh_command_line(client, served):
    events = []
    client.subscribe_events("demo", events.append)
    client.upload_document("demo", positioning_context())
    assert client.status("demo")["active"] == ["global"]
    command = [ZENOH, "--mode", "peer", "--connect", endpoint(served.port), "--cfg", "scouting/multicast/enabled:false",
               "put", "-k", "etasl/demo/activate", "-v", "+global.going_to_pos1"]
    subprocess.run(command, check=True, timeout=60, capture_output=True)
    wait_for(lambda: "global.going_to_pos1" in client.status("demo")["active"])
    wait_for(lambda: any(e.name == "going_to_pos1.e_arrived" for e in events))


def test_events_carry_the_postfix_of_the_context(client):
    events = []
    client.subscribe_events("arm1", events.append)
    client.upload_document("arm1", timed_events_context(), settings={"event_postfix": "arm1"})
    wait_for(lambda: len(events) >= 3)
    assert [e.name for e in events] == ["e_1@arm1", "e_2@arm1", "e_3@arm1"]


def test_an_activation_reply_comes_once_it_is_applied_and_a_bad_one_is_refused(client):
    client.upload_document("demo", positioning_context())
    assert client.activate("demo", "+global.going_to_pos2") == "active: global global.going_to_pos2"
    with pytest.raises(ClientError, match="unknown group 'nowhere'; known groups: global, global.going_to_neutral"):
        client.activate("demo", "+nowhere")
    assert client.status("demo")["active"] == ["global", "global.going_to_pos2"]


def test_two_contexts_are_isolated(client):
    events = {"a": [], "b": []}
    client.subscribe_events("a", events["a"].append)
    client.subscribe_events("b", events["b"].append)
    client.upload_document("a", positioning_context(), settings={"rate": 200})
    client.upload_document("b", positioning_context(), settings={"rate": 50})
    client.activate("a", "+global.going_to_pos1")
    wait_for(lambda: events["a"])
    time.sleep(0.3)
    assert client.status("b")["active"] == ["global"] and events["b"] == []
    assert {c["context"]: c["rate"] for c in client.contexts()} == {"a": 200, "b": 50}
    client.control("a", "delete")
    assert [c["context"] for c in client.contexts()] == ["b"]
    assert client.status("b")["status"] == "running"


def ticks(client, name):
    return client.status(name)["tick"]


BAD_UPLOADS = [
    (b'{"files": [{"name": "x.json", "text": "{"}]}', "x.json"),
    (json.dumps([{"name": "evil.py", "text": "import os; os.system('touch /tmp/pwned')"}]).encode(),
     "Python files are not accepted"),
    (json.dumps({"format": "etasl-spec", "version": 1, "graph": {"symbols": [], "nodes": [["exec", 0]]}}).encode(),
     "spec.json"),
    (b"\x00" * 10, "not a|spec|Lua|no task"),
]


def test_a_bad_upload_is_refused_while_another_context_keeps_ticking(client, served):
    client.upload_document("good", positioning_context(), settings={"rate": 200})
    wait_for(lambda: ticks(client, "good") > 20)
    before = ticks(client, "good")
    for payload, message in BAD_UPLOADS:
        with pytest.raises(ClientError, match=message):
            client.upload_text("bad", payload.decode(errors="replace"))
        with pytest.raises(ClientError):
            client.upload_text("good", payload.decode(errors="replace"))
    with pytest.raises(ClientError, match="the limit is"):
        client.upload_text("bad", "-- " + "x" * served.service.limits.upload_bytes)
    status = client.status("good")
    assert status["status"] == "running" and status["version"] == 1 and status["tick"] > before
    assert [c["context"] for c in client.contexts()] == ["good"]
    assert sorted(os.listdir(served.service.store.contexts)) == ["good"]


def test_a_hostile_lua_upload_is_stopped_by_the_sandbox_and_changes_nothing(client):
    client.upload_document("good", positioning_context(), settings={"rate": 200})
    before = ticks(client, "good")
    for source, message in [("while true do end", "instruction|limit|seconds"),
                            ("local t = {} for i = 1, 1e9 do t[i] = ('x'):rep(1000) end", "memory|limit"),
                            ("os.execute('touch /tmp/pwned')", "os"),
                            ("require('context')\nConstraint{context = ctx, name = 'c', expr = time, traget = 1}",
                             "spec.lua:2.*traget")]:
        with pytest.raises(ClientError, match=message):
            client.upload_text("bad", source)
    assert ticks(client, "good") > before and client.status("good")["version"] == 1


def test_a_replaced_context_hands_over_without_a_jump(client):
    states = []
    client.subscribe_state("demo", states.append)
    client.upload_document("demo", positioning_context(), settings={"rate": 100, "decimation": 1})
    client.activate("demo", "+global.going_to_pos1")
    wait_for(lambda: len(states) > 30)
    replacement = positioning_context()
    replacement.activate_cmd("+going_to_pos2")
    summary = client.upload_document("demo", replacement)
    assert summary["replaced"] and summary["version"] == 2
    wait_for(lambda: any(s["tick"] < 5 and s is not states[0] for s in states[30:]))
    switch = next(i for i in range(31, len(states)) if states[i]["tick"] < states[i - 1]["tick"])
    last_old, first_new = states[switch - 1]["positions"], states[switch]["positions"]
    jump = max(abs(first_new[j] - last_old[j]) for j in last_old)
    step = max(abs(v) for v in states[switch - 1]["velocities"].values()) * 0.01
    assert jump <= step + 1e-9
    assert states[switch]["active"] == ["global", "global.going_to_pos2"]
    assert client.status("demo")["settings"]["decimation"] == 1  # the settings stay with the context


def test_control_start_stop_rate_reset_and_errors(client):
    client.upload_document("demo", timed_events_context())
    wait_for(lambda: ticks(client, "demo") > 5)
    assert client.control("demo", "stop") == "stopped"
    stopped = ticks(client, "demo")
    time.sleep(0.7)
    assert ticks(client, "demo") <= stopped + 1
    assert client.control("demo", "rate 250") == "rate 250"
    assert client.control("demo", "start") == "running"
    wait_for(lambda: client.status("demo")["rate"] == 250 and ticks(client, "demo") > stopped + 10)
    assert client.control("demo", "reset") == "context demo reset"
    wait_for(lambda: client.status("demo")["time"] < 1.0 and client.status("demo")["rate"] == 250)
    with pytest.raises(ClientError, match="unknown command 'jump'"):
        client.control("demo", "jump")
    with pytest.raises(ClientError, match="no context 'nothere'"):
        client.control("nothere", "start")
    with pytest.raises(ClientError, match="statechart nope.fsm.lua: no such uploaded file"):
        client.control("demo", "fsm nope.fsm.lua")


def test_inputs_reach_the_context_and_bad_ones_are_logged(client):
    states, logs = [], []
    client.subscribe_state("demo", states.append)
    client.subscribe_log("demo", logs.append)
    client.upload_document("demo", positioning_context(), settings={"decimation": 2})
    client.activate("demo", "+global.going_to_pos1")
    client.set_input("demo", "offset", 0.2)
    wait_for(lambda: states and abs(states[-1]["outputs"]["tip"][0] - 1.2) < 0.01)
    client.set_input("demo", "offset", [1, 2])
    client.set_input("demo", "nonexistent", 1.0)
    wait_for(lambda: len(logs) >= 2)
    assert "expected 1 number(s), got 2" in logs[0] and "unknown input channel 'nonexistent'" in logs[1]


def load_example(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / "service" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_zenoh_driver_contract_with_a_robot_of_its_own(client, served):
    """examples/service/fake_robot.py publishes joint states and follows the velocity setpoints."""
    robot = load_example("fake_robot").FakeRobot({"q1": 0.3, "q2": 0.6})
    session = open_session(client_network(served.port), serving=False)
    thread = threading.Thread(target=robot.run, args=(session, "lab/arm/joint_states", "lab/arm/command", 200.0))
    thread.start()
    events = []
    client.subscribe_events("arm", events.append)
    try:
        driver = {"kind": "zenoh", "state_key": "lab/arm/joint_states", "command_key": "lab/arm/command",
                  "timeout": 0.2}
        client.upload_document("arm", positioning_context(), settings={"driver": driver, "rate": 100})
        client.activate("arm", "+global.going_to_pos1")
        wait_for(lambda: any(e.name == "going_to_pos1.e_arrived" for e in events))
        assert robot.commands > 50
        assert client.status("arm")["driver"]["connected"]
        robot.publishing = False
        wait_for(lambda: any(e.name == "e_driver_timeout" for e in events))
        status = client.status("arm")  # a robot that was there and went quiet: the context's error state
        assert status["status"] == "error" and "lost the robot" in status["error"]
    finally:
        robot.stop()
        thread.join()
        session.close()


def test_a_restarted_service_restores_its_contexts(tmp_path):
    store = tmp_path / "store"
    with running_service(store) as first:
        with EtaslClient(first.network) as c:
            c.upload_document("demo", positioning_context(), settings={"rate": 200})
            c.upload_document("idle", timed_events_context(), settings={"autostart": False})
            c.activate("demo", "+global.going_to_pos1")
            time.sleep(0.5)
            events = []
            c.subscribe_events("demo", events.append)
            c.activate("demo", "-global.going_to_pos1 +global.going_to_pos2")
            # at rest at pos2 when the service stops, so the restored arm has nowhere to move
            wait_for(lambda: any(e.name == "going_to_pos2.e_arrived" for e in events))
    stored = json.loads((store / "contexts" / "demo" / "state.json").read_text())
    with running_service(store) as second:
        with EtaslClient(second.network) as c:
            wait_for(lambda: len(c.contexts()) == 2)
            demo = c.status("demo")
            assert demo["restored"] and demo["active"] == ["global", "global.going_to_pos2"]
            assert demo["rate"] == 200 and demo["version"] == 1
            start = wait_for(lambda: c.status("demo").get("positions"))
            assert abs(start["q1"] - stored["positions"]["q1"]) < 5e-3
            assert c.status("idle")["status"] == "stopped"
        assert any("demo: restored" in m and "going_to_pos2" in m for m in second.messages)


@contextlib.contextmanager
def serve_process(port: int, store: Path):
    """`etasl serve` in a process of its own, up and answering; killed on the way out if still running."""
    command = [sys.executable, "-m", "etasl.cli", "serve", "--listen", endpoint(port), "--store", str(store)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _wait_for_service(port)
        yield process
    finally:
        if process.poll() is None:
            process.kill()


def test_killing_the_service_loses_no_accepted_upload(tmp_path):
    port, store = free_port(), tmp_path / "store"
    with serve_process(port, store) as process:
        with EtaslClient(client_network(port)) as c:
            for i in range(3):
                c.upload_document(f"ctx{i}", timed_events_context(), settings={"rate": 50 + i})
        process.send_signal(signal.SIGKILL)
        process.wait(10)
    with running_service(store) as restarted:
        with EtaslClient(restarted.network) as c:
            wait_for(lambda: len(c.contexts()) == 3)
            assert {s["context"]: s["rate"] for s in c.contexts()} == {"ctx0": 50, "ctx1": 51, "ctx2": 52}


def _wait_for_service(port):
    def up():
        with EtaslClient(client_network(port, connect_timeout=0.5)) as c:
            return c.contexts() is not None

    wait_for(up, timeout=60, interval=0.2, tolerate=(EtaslError,))


def test_sigterm_stops_the_service_cleanly_and_stores_where_it_was(tmp_path):
    port, store = free_port(), tmp_path / "store"
    with serve_process(port, store) as process:
        with EtaslClient(client_network(port)) as c:
            c.upload_document("demo", positioning_context())
            c.activate("demo", "+global.going_to_pos1")
            wait_for(lambda: c.status("demo").get("tick", 0) > 10)  # no tick yet while it starts
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=30)
    assert process.returncode == 0
    assert "stopped (1 context(s) stored)" in output
    state = json.loads((store / "contexts" / "demo" / "state.json").read_text())
    assert state["active"] == ["global", "global.going_to_pos1"] and state["running"] is True


def test_authentication_refuses_a_wrong_password(tmp_path):
    credentials = tmp_path / "users.txt"
    credentials.write_text("alice:correct-horse\n")
    port = free_port()
    network = NetworkConfig(listen=(endpoint(port),), dictionary_file=str(credentials))
    with running_service(tmp_path / "store", port=port, network=network):
        for user, password in [("alice", "wrong"), ("mallory", "correct-horse"), (None, None)]:
            with pytest.raises(ServiceError, match="cannot open a Zenoh session"):
                open_session(client_network(port, user=user, password=password, connect_timeout=1.0),
                             serving=False)
        with EtaslClient(client_network(port, user="alice", password="correct-horse")) as c:
            c.upload_document("demo", timed_events_context())
            assert [x["context"] for x in c.contexts()] == ["demo"]


def test_tls_with_a_certificate_of_its_own(tmp_path):
    if subprocess.run(["which", "openssl"], capture_output=True).returncode != 0:
        pytest.skip("openssl is not installed")
    ca, cert, key = _certificates(tmp_path)
    port = free_port()
    network = NetworkConfig(listen=(f"tls/127.0.0.1:{port}",), tls_certificate=str(cert), tls_private_key=str(key))
    with running_service(tmp_path / "store", port=port, network=network):
        secure = NetworkConfig(listen=(), connect=(f"tls/localhost:{port}",), tls_root_ca=str(ca))
        with EtaslClient(secure) as c:
            c.upload_document("demo", timed_events_context())
            assert c.status("demo")["status"] == "running"
        with pytest.raises(ServiceError):  # plain TCP does not reach a TLS endpoint
            open_session(NetworkConfig(listen=(), connect=(f"tcp/127.0.0.1:{port}",), connect_timeout=1.0),
                         serving=False)


def _certificates(directory):
    ca, ca_key = directory / "ca.pem", directory / "ca.key"
    key, csr, cert, ext = directory / "s.key", directory / "s.csr", directory / "s.pem", directory / "ext.cnf"
    run = lambda *a: subprocess.run(["openssl", *map(str, a)], check=True, capture_output=True)  # noqa: E731
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", ca_key, "-out", ca, "-days", "2",
        "-subj", "/CN=etasl-test-ca")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", csr, "-subj", "/CN=localhost")
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n")
    run("x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial", "-out", cert, "-days", "2",
        "-extfile", ext)
    return ca, cert, key


def test_a_lua_task_with_its_statechart(client):
    events = []
    client.subscribe_events("pr2", events.append)
    files = [EXAMPLES / "fsm" / "positioning.lua", EXAMPLES / "fsm" / "positioning.fsm.lua"]
    summary = client.upload("pr2", files, settings={"fsm": "positioning.fsm.lua", "rate": 100})
    assert summary["statechart"] == "positioning.fsm.lua" and len(summary["robot_joints"]) == 17
    assert client.status("pr2")["fsm"]["state"] == "root.going_to_pos1"
    wait_for(lambda: any(e.name == "going_to_pos1.e_arrived" for e in events), timeout=30)
    wait_for(lambda: client.status("pr2")["fsm"]["state"] == "root.going_to_pos2")
    assert client.control("pr2", "fsm none") == "statechart detached"
    assert client.status("pr2")["settings"]["fsm"] is None
    client.control("pr2", "reset", timeout=60)  # the detached statechart file is still no task file
    assert client.status("pr2")["status"] == "running" and client.status("pr2")["fsm"]["state"] is None


def test_a_build_that_takes_too_long_is_stopped_and_refused(tmp_path):
    from etasl.service.config import Limits

    with running_service(tmp_path / "store", limits=Limits(build_seconds=0.3)) as svc:
        with EtaslClient(svc.network) as c:
            with pytest.raises(ClientError, match="the build took longer than 0.3 s and was stopped"):
                c.upload("slow", [EXAMPLES / "fsm" / "positioning.lua"])
            assert c.contexts() == []


def test_a_context_whose_worker_dies_says_so_and_reset_restarts_it(client):
    events = []
    client.subscribe_events("victim", events.append)
    client.upload_document("victim", positioning_context())
    client.upload_document("other", positioning_context())
    os.kill(client.status("victim")["pid"], signal.SIGKILL)
    wait_for(lambda: "worker process exited" in client.status("victim")["error"])
    wait_for(lambda: any(e.name == "e_error" for e in events))
    assert client.status("other")["status"] == "running"
    assert client.control("victim", "reset") == "context victim reset"
    wait_for(lambda: client.status("victim")["status"] == "running" and not client.status("victim")["error"])


def test_a_restarted_service_continues_a_statechart_in_its_state(tmp_path):
    """Restored as it was: the statechart stays in its active leaf (no entry action runs again) with
    its state's groups active, and goes on reacting to the monitors' events."""
    store = tmp_path / "store"
    files = [EXAMPLES / "fsm" / "positioning.lua", EXAMPLES / "fsm" / "positioning.fsm.lua"]
    with running_service(store) as first:
        with EtaslClient(first.network) as c:
            c.upload("pr2", files, settings={"fsm": "positioning.fsm.lua", "rate": 100})
            wait_for(lambda: c.status("pr2")["fsm"]["state"] == "root.going_to_pos2", timeout=30)
            c.control("pr2", "stop")
    with running_service(store) as second:
        with EtaslClient(second.network) as c:
            wait_for(lambda: c.status("pr2").get("status") in ("running", "stopped"))
            status = c.status("pr2")
            assert status["fsm"]["state"] == "root.going_to_pos2"
            assert "global.going_to_pos2" in status["active"] and "global.going_to_pos1" not in status["active"]
            c.control("pr2", "start")
            wait_for(lambda: c.status("pr2")["fsm"]["state"] == "root.going_to_pos1", timeout=30)


def test_a_flood_of_commands_is_bounded_and_inputs_keep_only_their_newest_value():
    """Network commands wait in a bounded queue (more are refused); an input keeps one pending value."""
    from etasl.service.context_runner import MAX_PENDING, RateLoop

    class Runtime:
        class settings:
            period = 0.01

        def __init__(self):
            self.applied = []

    runtime = Runtime()
    loop = RateLoop(runtime, publish=lambda *a: None, sample=lambda r: None)
    accepted = sum(loop.submit(lambda r, k=k: r.applied.append(k)) for k in range(MAX_PENDING + 10))
    assert accepted == MAX_PENDING
    for value in range(1000):
        assert loop.set_newest("input/offset", lambda r, v=value: r.applied.append(("offset", v)))
    loop._apply_commands()
    assert runtime.applied[0] == ("offset", 999) and len(runtime.applied) == MAX_PENDING + 1
    assert not loop.commands and not loop.inputs
    kept = sum(loop.set_newest(f"measure/m{k}", lambda r: None) for k in range(MAX_PENDING + 10))  # made-up names
    assert kept == MAX_PENDING and loop.set_newest("measure/m0", lambda r: None)  # a waiting name is replaced


def test_a_worker_cannot_grow_beyond_its_memory_limit():
    """The cap set in each worker before it builds a spec: an allocation beyond it fails there."""
    code = ("import numpy as np\nfrom etasl.service.worker import _limit_memory\n_limit_memory(1536 * 2**20)\n"
            "try:\n    np.ones(2 * 2**30 // 8)\nexcept MemoryError:\n    print('refused')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "refused", done.stderr


def test_an_online_estimator_runs_beside_the_task_and_bad_samples_are_logged(client):
    """The conveyor of examples/estimators, object held at 0.3 m: camera samples on measure/camera
    (object_pos - x) move the estimate there, and the task takes the robot along.

    The camera here sees the robot through its state messages: it takes one image per state message,
    with the robot where that message has it, and says so (the sample's time and joint positions).
    An untimed sample would be applied at the tick after it arrives, with the robot's position then:
    one computed from a state some ticks old would put the object ahead of a moving robot, by the
    robot's speed times that lag (which grows when the machine is loaded), and the filter would take
    that for a moving belt."""
    conveyor = EXAMPLES / "estimators" / "conveyor.lua"
    states, logs = [], []
    client.subscribe_state("belt", states.append)
    client.subscribe_log("belt", logs.append)
    with pytest.raises(ClientError, match="no estimator 'nope'; declared: conveyor"):
        client.upload("belt", [conveyor], settings={"estimator": "nope"})
    with pytest.raises(ClientError, match="run-time initial value: 'speed' is not an uncertainty variable"):
        client.upload("belt", [conveyor], settings={"estimator": {"name": "conveyor", "initial_value": {"speed": 1}}})
    with pytest.raises(ClientError, match="settings.estimator: unknown field 'initial'"):
        client.upload("belt", [conveyor], settings={"estimator": {"name": "conveyor", "initial": 1}})
    client.upload("belt", [conveyor], settings={"estimator": "conveyor", "decimation": 2})
    wait_for(lambda: states)
    assert states[-1]["estimates"]["values"] == {"object_pos": 0.0, "belt_speed": 0.0}
    end, imaged = time.monotonic() + 20.0, None
    while time.monotonic() < end and abs(states[-1]["positions"]["x"] - 0.3) > 0.005:
        state = states[-1]
        if state is not imaged:  # one image per state message, none twice
            x = state["positions"]["x"]
            client.measure("belt", "camera", {"value": 0.3 - x, "time": state["time"], "q": {"x": x}})
            imaged = state
        time.sleep(0.02)
    estimates = states[-1]["estimates"]
    assert estimates["refused"] == 0, estimates["error"]
    assert abs(estimates["values"]["object_pos"] - 0.3) < 0.005 and estimates["std"]["object_pos"] < 0.005
    assert abs(states[-1]["positions"]["x"] - 0.3) <= 0.005
    assert estimates["updates"] >= 10 and estimates["last_update"]["measured"] == ["camera"]
    assert estimates["last_update"]["dof"] == 1 and isinstance(estimates["last_update"]["consistent"], bool)
    assert find_value(states[-1], "object_pos") == estimates["values"]["object_pos"]  # etasl watch --values
    x_before = states[-1]["positions"]["x"]
    client.measure("belt", "camera", 1e6)  # one wild sample (1000 km): refused, the robot does not jump
    refused = wait_for(lambda: client.status("belt")["estimates"]["refused"] >= 1 and client.status("belt"))
    assert "refused as an outlier" in refused["estimates"]["error"]
    assert abs(refused["estimates"]["values"]["object_pos"] - 0.3) < 0.01 and abs(refused["positions"]["x"] - x_before) < 0.01
    client.measure("belt", "camera", [1.0, 2.0])
    client.measure("belt", "nope", 1.0)
    client.measure("belt", "camera", "far")
    wait_for(lambda: len(logs) >= 3)
    logged = "\n".join(logs)  # a malformed payload is logged on arrival, the others at the next tick
    assert "2 value(s), its model has 1" in logged and "no measurement 'nope'; known: camera" in logged
    assert "expected a number or a flat array of numbers" in logged
    assert client.status("belt")["status"] == "running"


def test_a_measurement_for_a_context_without_an_estimator_is_logged(client):
    logs = []
    client.subscribe_log("demo", logs.append)
    client.upload_document("demo", positioning_context())
    client.measure("demo", "camera", 1.0)
    wait_for(lambda: logs)
    assert "runs no estimator (settings.estimator)" in logs[0]
