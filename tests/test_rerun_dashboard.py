"""The Rerun live dashboard: `etasl serve --rerun FILE.rrd` and `etasl watch --rerun FILE.rrd` write a
recording that is read back here (rerun.chunk.RrdReader); the `web` target is served inside a network
namespace of its own (`unshare -n`), where Rerun's servers on 0.0.0.0 are reachable on loopback only."""

import json
import shutil
import subprocess
import sys
import threading
import time

import pytest
import rerun

from etasl.cli import main
from etasl.clients.client import EtaslClient
from etasl.document import dumps
from etasl.dashboard import rerun_target
from etasl.dashboard import Dashboard, web_ports
from etasl.network.errors import ServiceError
from etasl.service.testing import endpoint, positioning_context, running_service, wait_for

ARM_URDF = """<?xml version="1.0"?>
<robot name="planar_arm">
  <link name="base"/>
  <link name="upper"><visual><geometry><box size="1 0.05 0.05"/></geometry></visual></link>
  <link name="fore"><visual><geometry><box size="1 0.05 0.05"/></geometry></visual></link>
  <joint name="q1" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="q2" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>
"""


def upload_arm(client, name="demo"):
    files = [{"name": "spec.json", "text": dumps(positioning_context())}, {"name": "arm.urdf", "text": ARM_URDF}]
    payload = {"files": files, "settings": {"robot": "arm.urdf", "decimation": 2}}
    return json.loads(client._get_one(client.keys.spec(name), json.dumps(payload).encode(), 60))


def read_recording(path):
    store = rerun.chunk.RrdReader(str(path)).store()
    chunks = list(store.stream().to_chunks())
    texts = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if "TextLog:text" in batch.schema.names:
            texts += [t for row in batch.column("TextLog:text").to_pylist() for t in row]
    return {c.entity_path for c in chunks}, texts, chunks


def rows_of(chunks, entity):
    return sum(c.to_record_batch().num_rows for c in chunks if c.entity_path == entity)


def test_the_service_streams_each_context_to_an_rrd_file(tmp_path):
    recording = tmp_path / "live.rrd"
    with running_service(tmp_path / "store", rerun=str(recording)) as svc:
        with EtaslClient(svc.network) as client:
            upload_arm(client)
            client.activate("demo", "+global.going_to_pos1")
            events = []
            client.subscribe_events("demo", events.append)
            wait_for(lambda: events, timeout=20)
            time.sleep(0.3)
    paths, texts, chunks = read_recording(recording)
    for entity in ("/demo/joints", "/demo/velocities", "/demo/constraints", "/demo/monitors", "/demo/events",
                   "/demo/groups", "/demo/outputs", "/demo/outputs/tip", "/demo/outputs/tip/path",
                   "/demo/robot/joints/q1", "/demo/robot/joints/q2"):
        assert entity in paths, entity
    assert "/demo/planar_arm/visual_geometries/upper/visual_0" in paths  # the URDF, under its robot name
    assert "going_to_pos1.e_arrived" in texts and "global global.going_to_pos1" in texts
    assert rows_of(chunks, "/demo/robot/joints/q1") > 5


def test_watch_streams_a_context_to_an_rrd_file(tmp_path):
    recording = tmp_path / "watch.rrd"
    with running_service(tmp_path / "store") as svc:
        with EtaslClient(svc.network) as client:
            upload_arm(client)
            timer = threading.Timer(0.8, lambda: client.activate("demo", "+global.going_to_pos2"))
            timer.start()
            assert main(["watch", "demo", "--duration", "4", "--rerun", str(recording),
                         "--connect", endpoint(svc.port)]) == 0
            timer.join()
    paths, texts, _ = read_recording(recording)
    assert {"/demo/joints", "/demo/robot/joints/q1", "/demo/events"} <= paths
    assert "going_to_pos2.e_arrived" in texts


# Run in a fresh network namespace: its only interface is loopback, so the servers Rerun binds to 0.0.0.0
# are reachable at 127.0.0.1 only, and nothing else is contacted.
WEB_SCRIPT = """
import json, re, socket, urllib.request
from etasl.dashboard import Dashboard

dashboard = Dashboard("web 19090 19876")
dashboard.on_state("demo", {"context": "demo", "tick": 1, "time": 0.01, "status": "running",
                            "positions": {"q1": 0.1, "q2": 0.2}, "velocities": {"q1": 1.0, "q2": 0.5},
                            "features": {}, "outputs": {"tip": [1.0, 0.5, 0.0]}, "active": ["global"], "fsm": None})
dashboard.on_event("demo", "going_to_pos1.e_arrived")
url = re.search(r"http://localhost:19090/\\S*", dashboard.address).group(0).replace("localhost", "127.0.0.1", 1)
with urllib.request.urlopen(url, timeout=10) as response:
    status, page = response.status, response.read().decode()
with urllib.request.urlopen("http://127.0.0.1:19090/re_viewer_bg.wasm", timeout=10) as response:
    wasm = response.read(4).hex()
with socket.create_connection(("127.0.0.1", 19876), timeout=10):
    grpc_accepts = True
dashboard.close()
print(json.dumps({"address": dashboard.address, "status": status, "page": page, "wasm": wasm,
                  "grpc_accepts": grpc_accepts}))
"""


def test_the_web_target_serves_the_viewer_and_grpc_on_the_ports_given(tmp_path):
    unshare, ip = shutil.which("unshare"), shutil.which("ip") or "/usr/sbin/ip"
    if unshare is None or subprocess.run([unshare, "-n", "true"], capture_output=True).returncode != 0:
        pytest.skip("unshare -n is not permitted here (needs root or CAP_SYS_ADMIN): the web target's servers "
                    "listen on 0.0.0.0 and are only started inside a network namespace of their own")
    command = f"{ip} link set lo up && exec \"$0\" -c \"$1\""
    done = subprocess.run([unshare, "-n", "sh", "-c", command, sys.executable, WEB_SCRIPT], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert "http://localhost:19090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A19876%2Fproxy" in result["address"]
    assert "(data rerun+http://127.0.0.1:19876/proxy)" in result["address"]
    assert result["status"] == 200
    assert "<title>Rerun Viewer</title>" in result["page"] and "Rerun SDK-bundled web viewer" in result["page"]
    assert "re_viewer_bg.wasm" in result["page"] and result["wasm"] == "0061736d"  # the viewer's WebAssembly
    assert result["grpc_accepts"]


@pytest.mark.parametrize("target, message", [
    ("web 0", "web viewer port (PORT) '0' is not an integer 1..65535"),
    ("web 65536", "web viewer port (PORT) '65536' is not an integer 1..65535"),
    ("web http", "web viewer port (PORT) 'http' is not an integer 1..65535"),
    ("web 19090 -1", "gRPC port (GRPC_PORT) '-1' is not an integer 1..65535"),
    ("web 19090 1.5", "gRPC port (GRPC_PORT) '1.5' is not an integer 1..65535"),
    ("web 9876", "web viewer port (PORT) and gRPC port (GRPC_PORT) are both 9876"),
    ("web 1 2 3", "use spawn, web [PORT [GRPC_PORT]], grpc [URL] or FILE.rrd"),
])
def test_bad_web_ports_are_refused_before_anything_is_served(target, message):
    with pytest.raises(ServiceError) as error:
        web_ports(target)
    assert str(error.value) == f"rerun target {target!r}: {message}"
    with pytest.raises(ServiceError) as error:
        rerun_target(target.split())
    assert str(error.value) == f"--rerun {target}: {message}"


def test_the_web_target_takes_optional_ports():
    assert web_ports("web") == (9090, 9876)
    assert web_ports("web 19090") == (19090, 9876)
    assert web_ports("web 19090 19876") == (19090, 19876)
    assert rerun_target(["web", "19090", "19876"]) == "web 19090 19876"
    assert rerun_target(["web", "19090"]) == "web 19090" and rerun_target(["web"]) == "web"
    assert rerun_target([]) == "spawn" and rerun_target(["grpc", "rerun+http://127.0.0.1:9876/proxy"])
    with pytest.raises(ServiceError, match="--rerun spawn x: use spawn, web"):
        rerun_target(["spawn", "x"])


def test_estimates_of_an_online_estimator_are_time_series(tmp_path):
    recording = tmp_path / "estimates.rrd"
    dashboard = Dashboard(str(recording), max_rate=0.0)
    for k in range(3):
        dashboard.on_state("belt", {"context": "belt", "time": 0.01 * k, "positions": {"x": 0.0},
                                    "estimates": {"estimator": "conveyor", "values": {"object_pos": 0.1 * k},
                                                  "std": {"object_pos": 0.1 / (k + 1)}, "updates": k}})
    dashboard.close()
    paths, _, chunks = read_recording(recording)
    assert {"/belt/estimates", "/belt/estimates_std"} <= paths
    scalars = [v for c in chunks if c.entity_path == "/belt/estimates"
               for name in c.to_record_batch().schema.names if name == "Scalars:scalars"
               for v in c.to_record_batch().column(name).to_pylist()]
    assert [row[0] for row in scalars] == pytest.approx([0.0, 0.1, 0.2])
