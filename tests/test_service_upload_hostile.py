"""Hostile input and faults at the controller service: uploads that are too large or do not start,
acknowledgements that must come after the store, replies that must be sentences, and a service that
is killed or loses its standard output."""

import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import psutil
import pytest

from etasl.clients.client import ClientError, EtaslClient
from etasl.network.session import NetworkConfig, zenoh_config
from etasl.service.config import Limits
from etasl.service.server import Service
from etasl.service.testing import (client_network, endpoint, free_port, positioning_context, running_service,
                                   service_config, timed_events_context, wait_for)
from etasl.service.workers import WorkerHandle
from test_service import _wait_for_service as wait_for_service
from test_service_store_hostile import worker_processes

PRIVATE_PREFIX = "etasl-service-"  # the service's private directories: etasl-service-<pid>-<start time>-...


def serve(port: int, *options: str, **popen) -> subprocess.Popen:
    command = [sys.executable, "-m", "etasl.cli", "serve", "--listen", endpoint(port), *options]
    popen.setdefault("stdout", subprocess.PIPE)
    popen.setdefault("stderr", subprocess.STDOUT)
    return subprocess.Popen(command, text=True, **popen)


class FakeQuery:
    """What the service's Zenoh callbacks see of a query: a key, a payload, replies."""

    def __init__(self, key: str, payload=None):
        self.key_expr, self.payload, self.replies = key, payload, []

    def reply(self, key, data):
        self.replies.append((True, bytes(data).decode()))

    def reply_err(self, data):
        self.replies.append((False, bytes(data).decode()))

    def drop(self):
        pass


class HugePayload:
    """A Zenoh payload whose bytes must not be copied out: only its length may be asked."""

    def __init__(self, size: int):
        self.size = size

    def __len__(self):
        return self.size

    def to_bytes(self):
        raise AssertionError("an oversize payload was copied before its length was checked")


# --- item 9: the size of an upload ----------------------------------------------------------------
def test_an_oversize_upload_is_refused_by_its_length_without_a_copy():
    service = Service(service_config(free_port(), None, limits=Limits(upload_bytes=1000, message_bytes=100)))
    try:
        query = FakeQuery("etasl/big/spec", HugePayload(10**9))
        service._on_spec(query)
        assert query.replies == [(False, "upload: the payload has 1000000000 bytes; the limit is 1000")]
        query = FakeQuery("etasl/big/control", HugePayload(10**6))
        service._on_control_get(query)
        assert query.replies == [(False, "control: the payload has 1000000 bytes; the limit is 100")]
    finally:
        service.stop()


def test_zenoh_itself_drops_a_message_far_beyond_the_upload_limit():
    limits = Limits(upload_bytes=64 * 2**10)
    service = Service(service_config(free_port(), None, limits=limits))
    try:
        serving, _ = service._networks()
        expected = 4 * limits.upload_bytes + 2**20
        assert serving.max_message_bytes == expected
        assert json.loads(zenoh_config(serving, serving=True).get_json("transport/link/rx/max_message_size")) == expected
    finally:
        service.stop()
    # a configuration file's smaller limit stays; a larger one is lowered
    for configured, result in [(1000, 1000), (2**30, expected)]:
        with tempfile.NamedTemporaryFile("w", suffix=".json5") as f:
            f.write(json.dumps({"transport": {"link": {"rx": {"max_message_size": configured}}}}))
            f.flush()
            config = zenoh_config(NetworkConfig(config_file=f.name, max_message_bytes=expected), serving=True)
            assert json.loads(config.get_json("transport/link/rx/max_message_size")) == result


def test_a_huge_upload_costs_the_service_no_memory_to_speak_of_and_it_goes_on_answering():
    """An upload of 256 MB (64 times the limit): Zenoh drops it at its own bound, so the service holds
    neither Zenoh's reassembly of it nor a copy in Python (before: +386 MiB for 413 MB, kept)."""
    port = free_port()
    process = serve(port, "--no-store", "--spare-workers", "0", stdout=subprocess.DEVNULL)
    try:
        wait_for_service(port)
        service = psutil.Process(process.pid)
        before = service.memory_info().rss
        with EtaslClient(client_network(port)) as c:
            with pytest.raises(ClientError):  # no reply: the message never reached the service's callback
                c._get_one("etasl/big/spec", b"-" * (256 * 10**6), timeout=5)
            grown = service.memory_info().rss - before
            assert grown < 64 * 2**20, f"the service grew by {grown / 2**20:.0f} MiB"
            with pytest.raises(ClientError, match="the payload has 5000000 bytes; the limit is 4194304"):
                c._get_one("etasl/big/spec", b"-" * 5_000_000)
            assert c.contexts() == []
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait(30)


# --- item 5: an upload that does not start --------------------------------------------------------
def test_an_upload_that_does_not_start_is_neither_kept_nor_stored_and_leaks_no_worker(tmp_path, monkeypatch):
    store = tmp_path / "store"
    start, send = WorkerHandle.start, WorkerHandle.send
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            c.upload_document("demo", timed_events_context(), settings={"rate": 50})
            wait_for(lambda: worker_processes() == 2)
            # a new worker's start hangs: it never gets the command, and the service waits 0.5 s for it
            monkeypatch.setattr(WorkerHandle, "send", lambda self, *m: None if m[0] == "start" else send(self, *m))
            monkeypatch.setattr(WorkerHandle, "start", lambda self, *a, **k: start(self, *a, **{**k, "timeout": 0.5}))
            with pytest.raises(ClientError) as refused:
                c.upload_document("demo", timed_events_context(), settings={"rate": 70})
            assert str(refused.value) == ("upload demo refused: context demo: no start answer from its worker "
                                          "within 0.5 s; version 1 is kept, stopped (`control reset` restarts it)")
            with pytest.raises(ClientError, match="upload fresh refused: .*; nothing is stored"):
                c.upload_document("fresh", timed_events_context())
            assert [s["context"] for s in c.contexts()] == ["demo"]
            status = c.status("demo")
            assert status["version"] == 1 and "which did not start" in status["error"]
            wait_for(lambda: worker_processes() == 1, timeout=5)  # the spare: no new worker started later
            monkeypatch.undo()
            assert c.control("demo", "reset") == "context demo reset"
            wait_for(lambda: c.status("demo")["status"] == "running" and not c.status("demo")["error"])
    spec = json.loads((store / "contexts" / "demo" / "spec.json").read_text())
    assert spec["version"] == 1 and spec["settings"]["rate"] == 50
    assert not (store / "contexts" / "fresh").exists()
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            wait_for(lambda: c.status("demo")["status"] == "running")
            assert c.status("demo")["version"] == 1 and [s["context"] for s in c.contexts()] == ["demo"]


# --- item 10: an activation is acknowledged once it is stored -------------------------------------
def stored_active(store: Path, name: str) -> list[str]:
    return json.loads((store / "contexts" / name / "state.json").read_text()).get("active")


def test_an_acknowledged_activation_is_already_stored(tmp_path):
    store = tmp_path / "store"
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            c.upload_document("demo", positioning_context())
            for i in range(6):
                sign = "+" if i % 2 == 0 else "-"
                reply = c.activate("demo", f"{sign}global.going_to_pos1")
                expected = ["global", "global.going_to_pos1"] if sign == "+" else ["global"]
                assert reply == "active: " + " ".join(expected)
                assert stored_active(store, "demo") == expected, f"activation {i}: acknowledged before it was stored"
            # a control command is acknowledged after its state is stored as well
            assert c.control("demo", "stop") == "stopped"
            assert json.loads((store / "contexts" / "demo" / "state.json").read_text())["running"] is False


def test_an_activation_survives_a_kill_of_the_service_right_after_its_ack(tmp_path):
    port, store = free_port(), tmp_path / "store"
    process = serve(port, "--store", str(store), stdout=subprocess.DEVNULL)
    try:
        wait_for_service(port)
        with EtaslClient(client_network(port)) as c:
            for name in ("a", "b", "c", "d"):
                c.upload_document(name, positioning_context())
            for name in ("a", "b", "c"):
                c.activate(name, "+global.going_to_pos1")
            c.activate("d", "+global.going_to_pos2")
            process.send_signal(signal.SIGKILL)
        process.wait(10)
    finally:
        if process.poll() is None:
            process.kill()
    assert {n: stored_active(store, n) for n in "abcd"} == {
        **{n: ["global", "global.going_to_pos1"] for n in "abc"}, "d": ["global", "global.going_to_pos2"]}


# --- item 11: every reply error is a sentence -----------------------------------------------------
def test_an_unexpected_failure_is_replied_as_a_sentence_naming_what_failed():
    service = Service(service_config(free_port(), None))
    try:
        for error, said in [(RuntimeError(), "upload demo failed: RuntimeError (with no message)"),
                            (KeyError("rate"), "upload demo failed: KeyError: 'rate'")]:
            query = FakeQuery("etasl/demo/spec")

            def fail(error=error):
                raise error

            service._answer_with(query, "upload demo", fail)
            assert query.replies == [(False, said)]
    finally:
        service.stop()


def test_a_build_error_without_a_message_or_with_a_python_traceback_becomes_a_sentence():
    from etasl.service.workers import build_error_text

    assert build_error_text("LuaError: ", "demo") == "context demo: the build failed with LuaError and no message"
    assert build_error_text("", "demo") == "context demo: the build failed with an error and no message"
    traceback = "spec.lua:3: bad thing\nTraceback (most recent call last):\n  File \"x.py\", line 1\nValueError"
    assert build_error_text(traceback, "demo") == "spec.lua:3: bad thing"
    lua = "spec.lua:1: stack overflow\n  Lua stack traceback:\n    spec.lua:1: in upvalue 'f'"
    assert build_error_text(lua, "demo") == lua  # the Lua front-end's own traceback names the spec's lines


# --- item 12: credentials and standard output -----------------------------------------------------
def private_directories(pid: int) -> list[Path]:
    return list(Path(tempfile.gettempdir()).glob(f"{PRIVATE_PREFIX}{pid}-*"))


def test_the_credentials_copy_is_gone_once_the_session_is_open(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("alice:correct-horse\n")
    port = free_port()
    network = NetworkConfig(listen=(endpoint(port),), dictionary_file=str(users))
    with running_service(tmp_path / "store", port=port, network=network) as svc:
        private = svc.service._private
        assert private.is_dir() and not (private / "credentials").exists()
        with EtaslClient(client_network(port, user="alice", password="correct-horse")) as c:
            c.upload_document("demo", timed_events_context())  # its worker reached the service with its credential
            assert c.status("demo")["status"] == "running"
    assert not private.exists()


def test_a_start_removes_what_killed_services_left_and_only_that(tmp_path):
    from etasl.service.server import _started

    temp = Path(tempfile.gettempdir())
    finished = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = temp / f"{PRIVATE_PREFIX}{finished.stdout.strip()}-12345-abcdefgh"
    reused = temp / f"{PRIVATE_PREFIX}{os.getpid()}-1-abcdefgh"  # our process id, another start time: reused
    alive = temp / f"{PRIVATE_PREFIX}{os.getpid()}-{_started(os.getpid())}-abcdefgh"
    for directory in (dead, reused, alive):
        directory.mkdir()
        (directory / "credentials").write_text("alice:correct-horse\n")
    try:
        service = Service(service_config(free_port(), None))
        service.stop()
        assert not dead.exists() and not reused.exists()
        assert (alive / "credentials").exists()
    finally:
        for directory in (dead, reused, alive):
            if directory.exists():
                (directory / "credentials").unlink()
                directory.rmdir()


def test_sigterm_removes_the_private_directory(tmp_path):
    port = free_port()
    process = serve(port, "--no-store")
    try:
        wait_for_service(port)
        assert len(private_directories(process.pid)) == 1
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert private_directories(process.pid) == []


def test_a_closed_standard_output_costs_one_line_on_standard_error_and_no_failed_reply(tmp_path):
    port = free_port()
    process = serve(port, "--store", str(tmp_path / "store"), stderr=subprocess.PIPE)
    try:
        wait_for_service(port)
        process.stdout.close()  # the reader of the service's log is gone
        with EtaslClient(client_network(port)) as c:
            for name in ("a", "b"):
                assert c.upload_document(name, timed_events_context())["version"] == 1
            assert c.control("a", "delete") == "context a deleted"
        process.send_signal(signal.SIGTERM)
        _, errors = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, errors[-3000:]
    assert "Traceback" not in errors and "BrokenPipe" not in errors
    assert errors.count("standard output is closed") == 1
    assert "context b: created" in errors and "etasl service: stopped" in errors
