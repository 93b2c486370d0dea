"""Nothing on disk is trusted: a store of the controller service that was damaged or tampered with.

Each part of a stored context is checked as an upload is: a bad part is reported and replaced by its
default while the rest of the context is kept; a stored file name cannot leave the store; a refused
upload leaves the store as it was.
"""

import errno
import json
import os
import tempfile
from pathlib import Path

import pytest

from etasl.clients.client import ClientError, EtaslClient
from etasl.service import store as store_module
from etasl.service.protocol import SpecFile
from etasl.service.settings import ContextSettings
from etasl.service.store import Store
from etasl.service.testing import document, positioning_context, running_service, timed_events_context, wait_for


def stored_spec(store: Path, name: str) -> dict:
    return json.loads((store / "contexts" / name / "spec.json").read_text())


def write_json(path: Path, data) -> None:
    path.write_text(data if isinstance(data, str) else json.dumps(data))


def a_store_with(tmp_path, names=("demo",), **settings):
    """A store holding contexts uploaded to a real service (then stopped)."""
    store = tmp_path / "store"
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            for name in names:
                c.upload_document(name, timed_events_context(), settings=settings or None)
    return store


# --- restore: the state ---------------------------------------------------------------------------
def test_a_state_file_of_the_wrong_shape_is_reported_and_the_context_is_restored_with_defaults(tmp_path):
    store = a_store_with(tmp_path, names=("listed", "mixed", "healthy"))
    write_json(store / "contexts" / "listed" / "state.json", [1, 2, 3])
    write_json(store / "contexts" / "mixed" / "state.json",
               {"positions": [0.1, 0.2], "active": "global", "running": "yes", "fsm_state": 3, "time": 1.5})
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            statuses = wait_for(lambda: {s["context"]: s for s in c.contexts()} if len(c.contexts()) == 3 else None)
            assert {n: s["status"] for n, s in statuses.items()} == {n: "running" for n in ("listed", "mixed", "healthy")}
            assert all(s["restored"] and not s["error"] for s in statuses.values())
    log = "\n".join(svc.messages)
    assert "Traceback" not in log
    listed = store / "contexts" / "listed" / "state.json"
    assert f"context listed: {listed}: expected a JSON object, got a list" in log
    mixed = store / "contexts" / "mixed" / "state.json"
    for part in ("positions = [0.1, 0.2] is not an object joint: finite number",
                 'active = "global" is not a list of group names', 'running = "yes" is not true or false',
                 "fsm_state = 3 is not a state name or null"):
        assert f"context mixed: {mixed}: {part}" in log
    assert "context healthy:" in log and "healthy: restored" in log


def test_a_state_that_is_not_json_or_not_finite_is_reported_and_the_rest_kept(tmp_path):
    store = a_store_with(tmp_path)
    state = store / "contexts" / "demo" / "state.json"
    uploaded_with = stored_spec(store, "demo")["state"]  # the state the upload stored with its spec
    for text, said, used in [("{not json", "invalid JSON at line 1", uploaded_with),
                             ('{"positions": {"q": NaN}, "running": false}', 'positions = {"q": NaN} is not an object',
                              {"running": False})]:  # the good part is kept
        write_json(state, text)
        loaded, problems = Store(store).load_all()
        assert problems == [] and [s.name for s in loaded] == ["demo"]
        assert any(said in p for p in loaded[0].problems), loaded[0].problems
        assert loaded[0].state == used


def test_bad_settings_are_reported_and_the_defaults_used_with_the_stored_files(tmp_path):
    store = a_store_with(tmp_path, rate=50)
    spec = store / "contexts" / "demo" / "spec.json"
    record = json.loads(spec.read_text())
    write_json(spec, {**record, "settings": {"rate": "fast"}, "version": "two"})
    (loaded,), problems = Store(store).load_all()
    assert problems == []
    assert loaded.settings == ContextSettings() and [f.name for f in loaded.files] == ["spec.json"]
    assert loaded.version == 1
    assert f"{spec}: settings.rate = 'fast': expected a number; the default settings are used" in loaded.problems
    assert f"{spec}: version = 'two' is not a positive integer; 1 is used" in loaded.problems


# --- restore: the spec and its file names ---------------------------------------------------------
def test_a_stored_file_name_with_directories_is_refused_and_nothing_is_written_outside_the_store(tmp_path):
    store = a_store_with(tmp_path, names=("healthy", "escaping"))
    target = tmp_path / "escaped.lua"
    # relative to the private directory in which a worker writes a Lua upload's files
    name = os.path.relpath(target, Path(tempfile.gettempdir()) / "etasl-upload-xxxxxxxx")
    spec = store / "contexts" / "escaping" / "spec.json"
    record = json.loads(spec.read_text())
    write_json(spec, {**record, "files": [{"name": "task.lua", "text": "require('context')"},
                                          {"name": name, "text": "-- outside the store"}]})
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            wait_for(lambda: c.status("healthy")["status"] == "running")
            assert [s["context"] for s in c.contexts()] == ["healthy"]
    assert not target.exists()
    assert spec.exists()  # left as it was, for a person to look at
    log = "\n".join(svc.messages)
    assert f"{spec.parent}: not restored: {spec}: files[1]: file name {name!r}" in log
    assert "no directories" in log and "left as it is" in log


@pytest.mark.parametrize("damage, said", [
    (lambda spec: write_json(spec, "[]"), "expected a JSON object, got a list"),
    (lambda spec: write_json(spec, '{"files": "spec.lua"}'), "expected a non-empty list"),
    (lambda spec: spec.write_bytes(b"\xff\xfe"), "not UTF-8 text"),
    (lambda spec: (spec.unlink(), spec.symlink_to("/etc/hostname")), "a symbolic link"),
    (lambda spec: write_json(spec, {"files": [{"name": "a.py", "text": "import os"}]}), "Python files are not accepted"),
])
def test_a_spec_that_cannot_be_trusted_is_not_restored_and_says_why(tmp_path, damage, said):
    store = a_store_with(tmp_path, names=("demo", "other"))
    spec = store / "contexts" / "demo" / "spec.json"
    damage(spec)
    loaded, problems = Store(store).load_all()
    assert [s.name for s in loaded] == ["other"]
    assert len(problems) == 1 and problems[0].startswith(f"{spec.parent}: not restored: ") and said in problems[0]


def test_a_directory_that_is_no_context_name_is_reported(tmp_path):
    store = a_store_with(tmp_path)
    (store / "contexts" / "-bad name").mkdir()
    (store / "contexts" / "stray.txt").write_text("x")
    loaded, problems = Store(store).load_all()
    assert [s.name for s in loaded] == ["demo"] and len(problems) == 2
    assert any("context name '-bad name'" in p for p in problems)
    assert any("stray.txt: not restored: not a directory" in p for p in problems)


# --- writes: whole or not at all ------------------------------------------------------------------
def test_an_upload_is_one_write_and_a_state_of_another_version_is_ignored(tmp_path):
    store = Store(tmp_path / "store")
    files = (SpecFile("spec.json", document(timed_events_context())),)
    store.save_spec("demo", files, ContextSettings(), 1, {"positions": {"q": 0.1}, "running": True})
    store.save_state("demo", {"positions": {"q": 0.2}, "active": ["global"], "running": True}, 1)
    store.save_spec("demo", files, ContextSettings(rate=50), 2, {"positions": {"q": 0.3}, "running": False})
    (loaded,), _ = store.load_all()
    assert loaded.version == 2 and loaded.settings.rate == 50
    assert loaded.state == {"positions": {"q": 0.3}, "running": False}  # version 1's state.json does not count
    store.save_state("demo", {"positions": {"q": 0.4}, "running": True}, 2)
    (loaded,), _ = store.load_all()
    assert loaded.state == {"positions": {"q": 0.4}, "running": True}


def test_a_state_for_a_deleted_context_makes_no_directory(tmp_path):
    store = Store(tmp_path / "store")
    store.save_spec("demo", (SpecFile("spec.lua", "x"),), ContextSettings(), 1, {})
    store.delete("demo")
    store.save_state("demo", {"running": True}, 1)
    assert not (tmp_path / "store" / "contexts" / "demo").exists()


def no_space(path, data, create=True):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def test_a_write_that_fails_names_the_context_the_reason_and_the_file(tmp_path, monkeypatch):
    from etasl.service.store import StoreError

    store = Store(tmp_path / "store")
    monkeypatch.setattr(store_module, "atomic_write", no_space)
    with pytest.raises(StoreError) as error:
        store.save_spec("demo", (SpecFile("spec.lua", "x"),), ContextSettings(), 1, {})
    path = tmp_path / "store" / "contexts" / "demo" / "spec.json"
    assert str(error.value) == f"could not store context demo: No space left on device ({path})"


def worker_processes() -> int:
    """The worker processes this test process started (the services of these tests run in it)."""
    import psutil

    def is_worker(process) -> bool:
        try:
            return "etasl.service.worker" in " ".join(process.cmdline())
        except psutil.Error:  # gone, or a zombie of an earlier test not reaped yet
            return False

    return sum(is_worker(p) for p in psutil.Process().children())


def test_on_a_full_disk_an_upload_is_refused_with_a_sentence_leaks_no_worker_and_keeps_the_old_version(
        tmp_path, monkeypatch):
    store = tmp_path / "store"
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            c.upload_document("demo", positioning_context(), settings={"rate": 50})
            wait_for(lambda: worker_processes() == 2)  # the context's and a spare
            monkeypatch.setattr(store_module, "atomic_write", no_space)
            for _ in range(3):
                with pytest.raises(ClientError) as refused:
                    c.upload_document("demo", positioning_context(), settings={"rate": 70})
                assert str(refused.value) == ("could not store context demo: No space left on device "
                                              f"({store / 'contexts' / 'demo' / 'spec.json'})")
            with pytest.raises(ClientError, match="could not store context fresh: No space left on device"):
                c.upload_document("fresh", positioning_context())
            assert c.status("demo")["version"] == 1 and c.status("demo")["status"] == "running"
            assert [s["context"] for s in c.contexts()] == ["demo"]
            wait_for(lambda: worker_processes() == 2, timeout=5)
            monkeypatch.undo()
    assert stored_spec(store, "demo")["version"] == 1 and not (store / "contexts" / "fresh").exists()
    with running_service(store) as svc:
        with EtaslClient(svc.network) as c:
            wait_for(lambda: c.status("demo")["status"] == "running")
            assert c.status("demo")["version"] == 1 and c.status("demo")["rate"] == 50
