"""The Python client and the `etasl` client subcommands against a service on 127.0.0.1."""

import json
import textwrap
import threading
import time
from pathlib import Path

import pytest

from etasl.cli import main
from etasl.clients.client import ClientError, EtaslClient, upload_files
from etasl.service.testing import (client_network, endpoint, free_port, positioning_context, running_service,
                                   wait_for)

PY_SPEC = textwrap.dedent('''
    def spec(ctx, params):
        ctx.variable("unused_feature", vartype="feature", initial=params.get("start", 0.0))
''')


@pytest.fixture
def served(tmp_path):
    with running_service(tmp_path / "store") as svc:
        yield svc


def connection(svc):
    return ["--connect", endpoint(svc.port)]


def test_a_local_python_spec_is_run_by_the_client_and_sent_as_a_document(tmp_path):
    spec = tmp_path / "task.py"
    spec.write_text(PY_SPEC)
    chart = tmp_path / "task.fsm.lua"
    chart.write_text("return rfsm.state{}")
    files = upload_files([spec, chart], {"start": 2.0})
    assert [f["name"] for f in files] == ["task.json", "task.fsm.lua"]
    document = json.loads(files[0]["text"])
    assert document["format"] == "etasl-spec"
    assert {v["name"]: v["initial"] for v in document["variables"]}["unused_feature"] == 2.0


def test_the_upload_ls_status_activate_and_control_commands(served, tmp_path, capsys):
    spec = tmp_path / "positioning.json"
    from etasl.document import dumps

    spec.write_text(dumps(positioning_context()))
    assert main(["upload", "demo", str(spec), "--rate", "200", "--decimation", "4", *connection(served)]) == 0
    assert "context demo created (version 1): 2 robot joint(s)" in capsys.readouterr().out
    assert main(["ls", *connection(served)]) == 0
    listing = capsys.readouterr().out
    assert "demo" in listing and "running" in listing
    assert main(["activate", "demo", "+global.going_to_pos1", *connection(served)]) == 0
    assert capsys.readouterr().out.strip() == "active: global global.going_to_pos1"
    assert main(["status", "demo", *connection(served)]) == 0
    status = capsys.readouterr().out
    assert "demo: running at 200 Hz" in status and "active: global global.going_to_pos1" in status
    assert main(["status", "demo", "--json", *connection(served)]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["decimation"] == 4
    assert main(["input", "demo", "offset", "0.2", *connection(served)]) == 0
    with EtaslClient(served.network) as client:
        states = []
        client.subscribe_state("demo", states.append)
        wait_for(lambda: states and abs(states[-1]["outputs"]["tip"][0] - 1.2) < 0.01)  # the offset moved the target
    assert main(["input", "demo", "offset", "zero", *connection(served)]) == 2
    assert "value 'zero': expected JSON" in capsys.readouterr().err
    assert main(["control", "demo", "stop", *connection(served)]) == 0
    assert capsys.readouterr().out.strip() == "stopped"


def test_errors_of_the_service_are_reported_not_raised(served, capsys):
    assert main(["activate", "nothere", "+x", *connection(served)]) == 2
    assert main(["control", "nothere", "start", *connection(served)]) == 2
    assert "no context 'nothere'" in capsys.readouterr().err


def test_no_service_is_a_clear_error(capsys):
    port = free_port()
    assert main(["ls", "--connect", endpoint(port), "--timeout", "1"]) == 2
    assert f"cannot open a Zenoh session (tcp/127.0.0.1:{port})" in capsys.readouterr().err


def test_watch_prints_events_and_selected_values(served, capsys):
    with EtaslClient(served.network) as client:
        client.upload_document("demo", positioning_context(), settings={"decimation": 2})

        def activate_later():
            time.sleep(1.0)
            client.activate("demo", "+global.going_to_pos1")

        thread = threading.Thread(target=activate_later)
        thread.start()
        assert main(["watch", "demo", "--values", "q1,global.going_to_pos1.tip_x", "--duration", "4",
                     *connection(served)]) == 0
        thread.join()
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("[demo t=") and "q1=" in line and "global.going_to_pos1.tip_x=" in line
               for line in lines)
    assert any("event going_to_pos1.e_arrived" in line for line in lines)


def test_the_client_api_subscribes_and_lists(served):
    with EtaslClient(client_network(served.port)) as client:
        assert client.contexts() == [] and client.statuses() == {}
        client.upload_document("a", positioning_context())
        client.upload_document("b", positioning_context(), settings={"rate": 20})
        assert sorted(client.statuses()) == ["a", "b"]
        stored = client.spec("b")
        assert stored["settings"]["rate"] == 20 and stored["files"][0]["name"] == "spec.json"
        events = []
        client.subscribe_events("*", events.append)
        client.activate("b", "+global.going_to_pos2", wait=False)
        wait_for(lambda: events, timeout=20)
        assert events[0].context == "b" and events[0].name == "going_to_pos2.e_arrived"
        with pytest.raises(ClientError, match="no reply from etasl/x/spec|no context"):
            client.spec("x")


def test_upload_with_an_online_estimator_and_its_status_line(served, capsys):
    conveyor = Path(__file__).resolve().parent.parent / "examples" / "estimators" / "conveyor.py"  # sent as a document
    assert main(["upload", "belt", str(conveyor), "--estimator", "conveyor", *connection(served)]) == 0
    with EtaslClient(served.network) as client:
        for _ in range(20):
            assert main(["measure", "belt", "camera", "0.25", *connection(served)]) == 0
            time.sleep(0.02)
        wait_for(lambda: client.status("belt")["estimates"]["updates"] >= 5)
        status = client.status("belt")
    assert status["settings"]["estimator"]["name"] == "conveyor"
    capsys.readouterr()
    assert main(["status", "belt", *connection(served)]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if "estimator conveyor:" in s)
    assert "object_pos=" in line and "belt_speed=" in line and "update(s)" in line


def test_an_online_estimator_starts_from_a_calibration_result(served, tmp_path, capsys):
    conveyor = Path(__file__).resolve().parent.parent / "examples" / "estimators" / "conveyor.lua"
    result = tmp_path / "result.json"
    result.write_text(json.dumps({"estimator": "conveyor", "names": ["belt_speed", "object_pos"],  # not the spec's order
                                  "estimates": {"object_pos": 0.3, "belt_speed": 0.0},
                                  "covariance": [[1e-4, 0.0], [0.0, 1e-6]]}))
    assert main(["upload", "belt", str(conveyor), "--estimator", "conveyor", "--estimator-start", str(result),
                 *connection(served)]) == 0
    with EtaslClient(served.network) as client:
        estimates = wait_for(lambda: client.status("belt")["estimates"])
        assert estimates["values"]["object_pos"] == 0.3 and estimates["std"]["object_pos"] == pytest.approx(1e-3)
        wait_for(lambda: abs(client.status("belt")["positions"]["x"] - 0.3) < 0.01)  # no measurement needed
        assert estimates["std"]["belt_speed"] == pytest.approx(1e-2)
        assert main(["upload", "belt", str(conveyor), "--estimator", "none", *connection(served)]) == 0
        assert client.status("belt")["estimates"] is None
    result.write_text("{}")
    assert main(["upload", "belt", str(conveyor), "--estimator", "conveyor", "--estimator-start", str(result),
                 *connection(served)]) == 2
    assert "not a calibration result" in capsys.readouterr().err
