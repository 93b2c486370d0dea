"""The Rerun live dashboard: `etasl serve --rerun FILE.rrd` and `etasl watch --rerun FILE.rrd` write a
recording that is read back here (rerun.chunk.RrdReader)."""

import json
import threading
import time

import rerun

from etasl.cli import main
from etasl.clients.client import EtaslClient
from etasl.document import dumps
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
