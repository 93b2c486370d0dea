"""The controller service: a Zenoh session, the contexts and their workers, uploads, persistence.

The service's own Zenoh callbacks are short: they check a payload and hand the work to a thread
pool (uploads, resets, deletes: they wait for a build) or forward it to the context's worker
(control commands). Latency-critical keys (activate, input, events, state) are declared by the
workers themselves (see ``worker.py``); the service routes them in its Zenoh session (Rust, no
Python on the way).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import secrets
import shutil
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import msgspec

from etasl.errors import EtaslError

from etasl.network.session import NetworkConfig, message_bound, open_session

from .config import Limits, ServiceConfig
from .context_runner import BuildRequest
from etasl.network.errors import ProtocolError, ServiceError, did_you_mean, listed, no_context
from etasl.network.keys import KeySpace, check_context_name
from .protocol import ControlCommand, SpecFile, Upload, bounded_bytes, encode, parse_control, parse_upload
from .settings import ContextSettings
from .store import Store, StoredContext, StoreError
from .worker import WorkerParams
from .watchdog import StallWatch
from .workers import WorkerHandle, WorkerPool

UNKNOWN_PUT_RING = 1024  # puts waiting to be checked for an unknown context (a ring: a flood drops the oldest)
UNKNOWN_PUT_KEYS = 256  # keys of unknown contexts reported a second at most


@dataclass
class ContextEntry:
    """A context as the service knows it (its worker runs it)."""

    name: str
    files: tuple[SpecFile, ...]
    settings: ContextSettings
    version: int
    uploaded: float
    handle: WorkerHandle | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    state: dict[str, Any] = field(default_factory=dict)  # the last persistent state the worker sent
    restored: bool = False
    error: str = ""

    def status(self, asked: int | None = None, deadline: float | None = None) -> dict[str, Any]:
        """The worker's status (the answer to ``asked``, see WorkerHandle.ask_status, else its last
        periodic report) and the service's."""
        live = {}
        if self.handle is not None and self.handle.alive:
            live = dict(self.handle.fresh_status(asked, deadline) if asked is not None else self.handle.status)
        status = live.get("status") or ("error" if self.error else "starting")
        return {**live, "context": self.name, "status": status, "error": self.error or live.get("error", ""),
                "version": self.version, "uploaded": self.uploaded, "restored": self.restored,
                "files": [{"name": f.name, "bytes": len(f.text.encode())} for f in self.files],
                "settings": self.settings.to_json(), "summary": self.summary}

    def brief(self) -> dict[str, Any]:
        s = self.status()
        return {k: s.get(k) for k in ("context", "status", "rate", "tick", "time", "active", "fsm", "version",
                                      "restored", "error")}


class Service:
    """``start()``, then ``wait()`` until a signal, then ``stop()``; or use it as a context manager."""

    def __init__(self, config: ServiceConfig, log: Callable[[str], None] = print):
        self.config = config
        self.keys = KeySpace(config.prefix)
        self.limits = config.limits
        self.log = _never_raising(log)
        self.store = Store(config.store, config.limits) if config.store is not None else None
        self.contexts: dict[str, ContextEntry] = {}
        self._locks: dict[str, threading.Lock] = {}
        self._locks_guard = threading.Lock()
        self._pending: dict[int, tuple[Any, float]] = {}
        self._ids = itertools.count(1)
        self._executor = ThreadPoolExecutor(max_workers=4, thread_name_prefix="etasl-upload")
        self._queries = ThreadPoolExecutor(max_workers=4, thread_name_prefix="etasl-query")
        self._declared: list[Any] = []
        self._stopped = threading.Event()
        self.session = None
        self.pool: WorkerPool | None = None
        self.dashboard = None
        self.stall_watch: StallWatch | None = None  # stops the workers whose tick loop stalls (watchdog.py)
        self._closed = False
        self._private = _private_directory()
        self._unknown_puts: dict[str, float] = {}  # key -> when a put to it was last reported
        self._unknown_lock = threading.Lock()

    # ================================================================================================
    # start and stop
    # ================================================================================================
    def start(self) -> "Service":
        try:
            return self._start()
        except BaseException:
            self.stop()  # nothing half-started stays behind: workers, the private directory
            raise

    def _start(self) -> "Service":
        network, worker_network = self._networks()
        try:
            self.session = open_session(network, serving=True)
        finally:
            # Zenoh reads the dictionary when the session opens: the copy with the workers' credential
            # is on disk only for that moment (a service killed then leaves it to the next start's
            # clean-up, see _private_directory)
            with contextlib.suppress(OSError):
                (self._private / "credentials").unlink()
        self.pool = WorkerPool(WorkerParams(worker_network, self.config.prefix, self.limits,
                                            self.config.spin_us, self.config.realtime), self.config.spare_workers)
        self._declare()
        self._announce()
        self.stall_watch = StallWatch(self).start()
        if self.config.rerun:
            from etasl.dashboard import Dashboard

            self.dashboard = Dashboard(self.config.rerun, robot_of=self._robot_of)
            self._declare_dashboard()
            self.log(f"etasl service: Rerun dashboard to {self.dashboard.address}")
        public = [e for e in network.listen if not e.startswith("unixsock-stream/")] or list(network.connect)
        self.log(f"etasl service: {'listening on' if network.mode != 'client' else 'connected to'} "
                 f"{', '.join(public) or 'no endpoint'}, key prefix "
                 f"{self.config.prefix!r}, store {self.store.root if self.store else 'none (nothing is persisted)'}")
        self._restore()
        return self

    def _networks(self) -> tuple[NetworkConfig, NetworkConfig]:
        """The service's network (the configured one, plus a private Unix socket for its workers) and the
        workers' (clients of that socket; with an internal credential when passwords are required). A
        service in client mode cannot listen: its workers then connect where it connects."""
        net = self.config.network
        if net.mode == "client":
            return replace(net, max_message_bytes=_max_message_bytes(self.limits)), replace(net, listen=())
        socket = f"unixsock-stream/{self._private / 'workers.sock'}"
        user = password = None
        dictionary = net.dictionary_file
        if dictionary is not None:
            user, password = f"etasl-worker-{secrets.token_hex(4)}", secrets.token_hex(16)
            combined = os.open(self._private / "credentials", os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(combined, "w") as handle:
                handle.write(Path(dictionary).read_text().rstrip("\n") + f"\n{user}:{password}\n")
            dictionary = str(self._private / "credentials")
        serving = replace(net, listen=_listen_endpoints(net) + (socket,), dictionary_file=dictionary,
                          max_message_bytes=_max_message_bytes(self.limits))
        workers = NetworkConfig(mode="client", listen=(), connect=(socket,), user=user, password=password)
        return serving, workers

    def _declare(self) -> None:
        k, s = self.keys, self.session
        self._declared += [
            s.declare_queryable(k.every("spec"), self._on_spec),
            s.declare_queryable(k.every("status"), self._on_status),
            s.declare_queryable(k.contexts(), self._on_contexts),
            s.declare_queryable(k.every("control"), self._on_control_get),
            s.declare_subscriber(k.every("control"), self._on_control_put),
        ]
        self._declare_unknown_puts()

    def _declare_unknown_puts(self) -> None:
        """A put to a context the service does not have reaches no worker (a put has no reply): the
        service says so on that context's log key and in its log. These subscribers fill rings inside
        Zenoh, so no Python runs on the way of the inputs of the contexts that exist; a thread each reads."""
        import zenoh

        for key in (self.keys.every("activate"), self.keys.every("input/*"), self.keys.every("measure/*")):
            subscriber = self.session.declare_subscriber(key, zenoh.handlers.RingChannel(UNKNOWN_PUT_RING))
            self._declared.append(subscriber)
            threading.Thread(target=self._read_unknown_puts, args=(subscriber,), name="etasl-unknown-puts",
                             daemon=True).start()

    def _read_unknown_puts(self, subscriber: Any) -> None:
        head = len(self.keys.prefix) + 1
        for sample in subscriber:  # ends when the subscriber is undeclared
            key = str(sample.key_expr)
            name = key[head:].partition("/")[0]
            if name not in self.contexts and self._first_in_a_while(key):
                text = f"put to {key}: {no_context(name, self.contexts)}"
                self.log(f"etasl service: {text}")
                self._log_to(name, text)

    def _first_in_a_while(self, key: str) -> bool:
        """A key is reported at most once a second; a flood of keys at most UNKNOWN_PUT_KEYS a second."""
        now = time.monotonic()
        with self._unknown_lock:
            if len(self._unknown_puts) >= UNKNOWN_PUT_KEYS:
                self._unknown_puts = {k: t for k, t in self._unknown_puts.items() if now - t < 1.0}
            if now - self._unknown_puts.get(key, -1.0) < 1.0 or len(self._unknown_puts) >= UNKNOWN_PUT_KEYS:
                return False
            self._unknown_puts[key] = now
            return True

    def _announce(self) -> None:
        """The service's liveliness token, after its queryables: whoever sees it finds them
        (etasl.network.presence; etasl ls lists the services by their tokens)."""
        from etasl.network.presence import service_token

        self._declared.append(self.session.liveliness().declare_token(service_token(self.keys.prefix)))

    def _declare_dashboard(self) -> None:
        d, k = self.dashboard, self.keys
        self._declared += [
            self.session.declare_subscriber(k.every("state"), lambda s: d.on_state(k.parse(str(s.key_expr), "state"),
                                                                                   json.loads(s.payload.to_bytes()))),
            self.session.declare_subscriber(k.every("events"), lambda s: d.on_event(k.parse(str(s.key_expr), "events"),
                                                                                    s.payload.to_bytes().decode())),
        ]

    def wait(self) -> None:
        """Blocks until :meth:`stop` is called (from a signal handler, another thread)."""
        while not self._stopped.wait(0.2):
            self._expire_pending()

    def request_stop(self) -> None:
        self._stopped.set()

    def stop(self) -> None:
        """Stops every context with its robot at rest, stores where each one was, closes the session."""
        self._stopped.set()
        if self._closed:
            return
        self._closed = True
        if self.stall_watch is not None:
            self.stall_watch.stop()
        handles = [(e, e.handle) for e in list(self.contexts.values()) if e.handle is not None]
        threads = [threading.Thread(target=self._shutdown_one, args=pair) for pair in handles]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if self.pool is not None:
            self.pool.close()
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._queries.shutdown(wait=False, cancel_futures=True)
        for entity in reversed(self._declared):
            with contextlib.suppress(Exception):
                entity.undeclare()
        if self.dashboard is not None:
            self.dashboard.close()
        if self.session is not None:
            self.session.close()
        shutil.rmtree(self._private, ignore_errors=True)
        self.log(f"etasl service: stopped ({len(handles)} context(s) stored)" if self.store else "etasl service: stopped")

    def _shutdown_one(self, entry: ContextEntry, handle: WorkerHandle) -> None:
        result = handle.stop("shutdown")
        if result is not None:
            self._persist(entry, *result)

    def __enter__(self) -> "Service":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ================================================================================================
    # contexts: upload, hand-over, restore, delete
    # ================================================================================================
    def _lock(self, name: str) -> threading.Lock:
        with self._locks_guard:
            return self._locks.setdefault(name, threading.Lock())

    def upload(self, name: str, upload: Upload) -> dict[str, Any]:
        """Creates or replaces a context; the summary, or an EtaslError naming what is wrong. A refused
        upload changes nothing: it is not stored, its worker is stopped."""
        check_context_name(name)
        with self._lock(name):
            old = self.contexts.get(name)
            if old is None and len(self.contexts) >= self.limits.contexts:
                raise ServiceError(f"upload {name}: the service holds {len(self.contexts)} contexts, its limit")
            settings, notes = _settings_for(upload, old)
            positions = _positions_of(old)
            entry = ContextEntry(name, upload.files, settings, (old.version + 1) if old else 1, time.time())
            self._build(entry, BuildRequest(name, upload.files, settings, positions, None, settings.autostart))
            try:  # stored before the old version stops: a store that fails leaves it running
                self._store_spec(entry, {"positions": positions, "running": settings.autostart})
            except StoreError:
                entry.handle.kill()
                raise
            try:
                self._hand_over(old, entry, settings.autostart)
            except ServiceError as error:
                raise self._undo_upload(old, entry, error) from None
            self.log(f"context {name}: {'replaced' if old else 'created'} (version {entry.version}, "
                     f"{', '.join(f.name for f in upload.files)})")
            return {**entry.summary, "replaced": old is not None, "version": entry.version, "notes": notes}

    def _store_spec(self, entry: ContextEntry, state: dict[str, Any]) -> None:
        if self.store is not None:
            self.store.save_spec(entry.name, entry.files, entry.settings, entry.version, state, entry.uploaded)

    def _undo_upload(self, old: ContextEntry | None, new: ContextEntry, error: ServiceError) -> ServiceError:
        """A new version that did not start: its worker is stopped, and the service and its store go back
        to the old version (stopped by the hand-over; ``control reset`` restarts it) or to nothing."""
        name = new.name
        with self._locks_guard:
            if old is None:
                self.contexts.pop(name, None)
            else:
                self.contexts[name] = old
        new.handle.listener = None
        new.handle.kill()
        try:
            if old is None:
                if self.store is not None:
                    self.store.delete(name)
            else:
                self._store_spec(old, old.state)
        except StoreError as store_error:
            self.log(f"context {name}: {store_error}")
        if old is None:
            return ServiceError(f"upload {name} refused: {error}; nothing is stored")
        old.error = (f"stopped for version {new.version}, which did not start; `control reset` restarts "
                     f"version {old.version}")
        self.log(f"context {name}: version {new.version} did not start ({error}); version {old.version} is kept")
        return ServiceError(f"upload {name} refused: {error}; version {old.version} is kept, stopped "
                            "(`control reset` restarts it)")

    def _build(self, entry: ContextEntry, request: BuildRequest) -> None:
        handle = self.pool.take()
        entry.summary = handle.build(request, self.limits.build_seconds)
        entry.handle = handle

    def _hand_over(self, old: ContextEntry | None, new: ContextEntry, running: bool) -> None:
        positions = _positions_of(old)
        if old is not None and old.handle is not None and old.handle.alive:
            result = old.handle.stop("handover")
            if result is not None:
                old.state = result[0]
                positions = result[0].get("positions", positions)
        with self._locks_guard:
            new.handle.phase = old.handle.phase if old is not None and old.handle is not None else self._free_phase()
            self.contexts[new.name] = new
        try:
            new.handle.start(positions, running, self, new.handle.phase, timeout=self._start_seconds)
        except ServiceError as error:
            new.error = str(error)
            raise

    @property
    def _start_seconds(self) -> float:
        """A start initializes the features again at the joint positions handed over: as long as a build."""
        return max(10.0, self.limits.build_seconds)

    def _free_phase(self) -> float:
        """The middle of the largest gap between the phases of the running contexts (0 for the first)."""
        phases = sorted(e.handle.phase for e in self.contexts.values() if e.handle is not None and e.handle.alive
                        and not e.error)
        if not phases:
            return 0.0
        gaps = [(b - a, a) for a, b in zip(phases, phases[1:] + [phases[0] + 1.0])]
        width, start = max(gaps)
        return (start + width / 2) % 1.0

    def reset(self, name: str) -> str:
        """Builds the context again from its stored spec and hands over at the current joint positions."""
        with self._lock(name):
            old = self._entry(name)
            entry = ContextEntry(name, old.files, old.settings, old.version, old.uploaded)
            self._build(entry, BuildRequest(name, old.files, old.settings, _positions_of(old), None, True))
            self._hand_over(old, entry, True)
            return f"context {name} reset"

    def delete(self, name: str) -> str:
        with self._lock(name):
            entry = self._entry(name)
            if self.store is not None:
                self.store.delete(name)  # first: a delete that cannot be stored leaves the context as it was
            del self.contexts[name]
            if entry.handle is not None:
                entry.handle.listener = None
                entry.handle.stop("shutdown")
            self.log(f"context {name}: deleted")
            return f"context {name} deleted"

    def _restore(self) -> None:
        if self.store is None:
            return
        stored, problems = self.store.load_all()
        for problem in problems:
            self.log(f"etasl service: {problem}")
        threads = [threading.Thread(target=self._restore_one, args=(s,)) for s in stored]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    def _restore_one(self, stored: StoredContext) -> None:
        """Restores one stored context (its state checked by the store: a bad part is reported and left
        to its default); whatever fails, the context is listed with the reason and its files are kept."""
        for problem in stored.problems:
            self.log(f"context {stored.name}: {problem}")
        entry = ContextEntry(stored.name, stored.files, stored.settings, stored.version, stored.uploaded,
                             state=stored.state, restored=True)
        try:
            self._restore_entry(stored, entry)
        except Exception as error:  # one bad context never stops the others or the service
            if entry.handle is not None:
                entry.handle.kill()
            reason = str(error) if isinstance(error, EtaslError) else f"unexpected {type(error).__name__}: {error}"
            entry.error = f"not restored: {reason}"
            with self._locks_guard:
                self.contexts[stored.name] = entry
            self.log(f"context {stored.name}: {entry.error} (its stored spec is kept)")

    def _restore_entry(self, stored: StoredContext, entry: ContextEntry) -> None:
        state = stored.state
        running = state.get("running", stored.settings.autostart)
        request = BuildRequest(stored.name, stored.files, stored.settings, dict(state.get("positions", {})),
                               state.get("active"), running, restored=True, fsm_state=state.get("fsm_state"))
        self._build(entry, request)
        with self._locks_guard:
            entry.handle.phase = self._free_phase()
            self.contexts[stored.name] = entry
        entry.handle.start(request.positions, running, self, entry.handle.phase, timeout=self._start_seconds)
        active = ", ".join(entry.summary.get("active", []))
        fsm = f", statechart {stored.settings.fsm}" if stored.settings.fsm else ""
        self.log(f"context {stored.name}: restored (version {stored.version}, {len(stored.files)} file(s), "
                 f"active {active}{fsm}, {'running' if running else 'stopped'})")

    def _entry(self, name: str) -> ContextEntry:
        entry = self.contexts.get(name)
        if entry is None:
            raise ServiceError(no_context(name, self.contexts))
        return entry

    # ================================================================================================
    # what the workers report (their reader threads call these)
    # ================================================================================================
    def _current(self, handle: WorkerHandle) -> ContextEntry | None:
        entry = self.contexts.get(handle.name)
        return entry if entry is not None and entry.handle is handle else None

    def on_persist(self, handle: WorkerHandle, state: dict, settings: dict, ack: int | None = None) -> None:
        """Stores what a worker sent; ``ack``: the worker waits for ("persisted", ack, problem) to answer
        the command that changed it (an activation is acknowledged once its active set is stored)."""
        entry = self._current(handle)
        handle.store_problem = (self._persist(entry, state, settings) if entry is not None
                                else f"context {handle.name} is no longer run by this worker; not stored")
        if ack is not None:
            with contextlib.suppress(ServiceError):
                handle.send("persisted", ack, handle.store_problem)

    def _persist(self, entry: ContextEntry, state: dict, settings: dict) -> str:
        """Stores a context's state (and changed settings); what could not be stored, or ""."""
        entry.state = state
        try:
            new = ContextSettings.from_json(settings)
        except ProtocolError as error:
            return f"could not store context {entry.name}: its worker sent settings that are not valid ({error})"
        if self.store is None:
            entry.settings = new
            return ""
        try:
            if new != entry.settings:
                self.store.save_settings(entry.name, new)
                entry.settings = new
            self.store.save_state(entry.name, state, entry.version)
        except StoreError as error:
            self.log(f"context {entry.name}: {error}")
            return str(error)
        return ""

    def on_reply(self, handle: WorkerHandle, reply_id: int | None, ok: bool, text: str) -> None:
        """A worker's answer to a control command; it comes after the persist of what the command
        changed (the same pipe, in order), so a command is acknowledged only once that is stored."""
        pending = self._pending.pop(reply_id, None) if reply_id is not None else None
        if ok and handle.store_problem:
            ok, text = False, f"applied ({text}), but {handle.store_problem}"
        if pending is not None:
            _reply(pending[0], ok, text)
        elif not ok:
            self._log_to(handle.name, text)

    def on_log(self, handle: WorkerHandle, text: str) -> None:
        self._log_to(handle.name, text)

    def on_exit(self, handle: WorkerHandle) -> None:
        entry = self._current(handle)
        if entry is None or self._stopped.is_set():
            return
        entry.error = f"its worker process exited unexpectedly (exit code {handle.exitcode})"
        self.log(f"context {entry.name}: {entry.error}; `control reset` restarts it")
        with contextlib.suppress(Exception):
            self.session.put(self.keys.events(entry.name), b"e_error")
            self._log_to(entry.name, entry.error)

    def _log_to(self, name: str, text: str) -> None:
        with contextlib.suppress(Exception):
            self.session.put(self.keys.log(name), f"error: {text}".encode())

    def _expire_pending(self) -> None:
        now = time.monotonic()
        for reply_id, (query, since) in list(self._pending.items()):
            if now - since > 30.0 and self._pending.pop(reply_id, None) is not None:
                _reply(query, False, "the context did not answer within 30 s")

    # ================================================================================================
    # Zenoh callbacks (short: check, then hand over)
    # ================================================================================================
    def _on_spec(self, query: Any) -> None:
        key = str(query.key_expr)
        if query.payload is None:
            self._reply_each(query, "spec", lambda e: encode({"context": e.name, "version": e.version,
                                                             "files": [f.to_json() for f in e.files],
                                                             "settings": e.settings.to_json()}))
            return
        try:
            name = self.keys.parse(key, "spec")
            # refused by its length before it is copied out of Zenoh (an oversize upload costs no copy)
            upload = parse_upload(bounded_bytes(query.payload, "upload", self.limits.upload_bytes), self.limits)
        except ProtocolError as error:
            _reply(query, False, str(error))
            return
        self._executor.submit(self._answer_with, query, f"upload {name}", lambda: encode(self.upload(name, upload)))

    def _answer_with(self, query: Any, what: str, work: Callable[[], bytes | str]) -> None:
        try:
            result = work()
        except EtaslError as error:
            _reply(query, False, str(error))
        except Exception as error:  # never take the service down; say what happened
            self.log(f"{what}: failed: {_describe(error)}")
            _reply(query, False, f"{what} failed: {_describe(error)}")
        else:
            _reply(query, True, result)

    def _on_status(self, query: Any) -> None:
        """Status is asked of the workers (all at once, then a round trip), waiting in the thread pool."""
        self._queries.submit(self._fresh_statuses, query)

    def _fresh_statuses(self, query: Any) -> None:
        asked = {name: e.handle.ask_status() for name, e in list(self.contexts.items())
                 if e.handle is not None and e.handle.alive and query.key_expr.intersects(
                     _key_expr(self.keys.status(name)))}
        deadline = time.monotonic() + 2.0
        self._reply_each(query, "status", lambda e: encode(e.status(asked.get(e.name), deadline)))

    def _on_contexts(self, query: Any) -> None:
        _reply(query, True, encode([e.brief() for _, e in sorted(self.contexts.items())]))

    def _reply_each(self, query: Any, kind: str, payload: Callable[[ContextEntry], bytes]) -> None:
        """Replies for every context whose key matches the query (``etasl/*/status`` asks all)."""
        asked = query.key_expr
        matched = False
        try:
            for name, entry in sorted(self.contexts.items()):
                key = self.keys.key(name, kind)
                if asked.intersects(_key_expr(key)):
                    query.reply(key, payload(entry))
                    matched = True
            if not matched and "*" not in str(asked):
                name = str(asked)[len(self.keys.prefix) + 1:].partition("/")[0]
                query.reply_err(no_context(name, self.contexts).encode())
        finally:
            query.drop()

    def _on_control_put(self, sample: Any) -> None:
        self._control(str(sample.key_expr), sample.payload, None)

    def _on_control_get(self, query: Any) -> None:
        if query.payload is None and "*" in str(query.key_expr):  # a get over everything: nothing to say
            query.drop()
            return
        self._control(str(query.key_expr), query.payload, query)

    def _control(self, key: str, payload: Any, query: Any) -> None:
        try:
            name = self.keys.parse(key, "control")
            command = parse_control(bounded_bytes(payload, "control", self.limits.message_bytes), self.limits)
            entry = self._entry(name)
        except EtaslError as error:
            self._refuse(query, key, str(error))
            return
        if command.verb in ("reset", "delete"):
            work = self.reset if command.verb == "reset" else self.delete
            if query is None:
                self._executor.submit(self._logged, name, lambda: work(name))
            else:
                self._executor.submit(self._answer_with, query, f"control {command.verb} {name}", lambda: work(name))
            return
        self._forward(entry, command, query)

    def _forward(self, entry: ContextEntry, command: ControlCommand, query: Any) -> None:
        if entry.handle is None or not entry.handle.alive:
            self._refuse(query, self.keys.control(entry.name),
                         f"context {entry.name} has no running worker ({entry.error}); use reset")
            return
        reply_id = None
        if query is not None:
            reply_id = next(self._ids)
            self._pending[reply_id] = (query, time.monotonic())
        try:
            entry.handle.send("control", reply_id, command.verb, command.argument)
        except ServiceError as error:
            self._pending.pop(reply_id, None)
            self._refuse(query, self.keys.control(entry.name), str(error))

    def _logged(self, name: str, work: Callable[[], str]) -> None:
        try:
            work()
        except EtaslError as error:
            self._log_to(name, str(error))
        except Exception as error:  # a put has no reply: the context's log key says what failed
            self.log(f"context {name}: failed: {_describe(error)}")
            self._log_to(name, f"failed: {_describe(error)}")

    def _refuse(self, query: Any, key: str, text: str) -> None:
        if query is not None:
            _reply(query, False, text)
            return
        with contextlib.suppress(EtaslError):
            prefix = f"{self.keys.prefix}/"
            name = key[len(prefix):].split("/")[0] if key.startswith(prefix) else ""
            self._log_to(check_context_name(name), text)

    # ================================================================================================
    # dashboards
    # ================================================================================================
    def _robot_of(self, name: str) -> Path | None:
        """The URDF file of a context's ``robot`` setting: an uploaded .urdf or a robot name."""
        entry = self.contexts.get(name)
        robot = entry.settings.robot if entry is not None else None
        if robot is None:
            return None
        for f in entry.files:
            if f.name == robot and f.name.endswith(".urdf"):
                path = self._private / "urdf" / name / f.name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(f.text, encoding="utf-8")
                return path
        from etasl.robot import find_robot_urdf

        try:
            return find_robot_urdf(robot)
        except EtaslError as error:
            self.log(f"context {name}: no robot for the dashboard: {error}")
            return None


def _listen_endpoints(net: NetworkConfig) -> tuple[str, ...]:
    """The configured endpoints, or (none configured) those of the Zenoh configuration file."""
    if net.listen or not net.config_file:
        return tuple(net.listen)
    import zenoh

    config = zenoh.Config.from_file(net.config_file)
    endpoints = json.loads(config.get_json("listen/endpoints") or "[]")
    if isinstance(endpoints, dict):  # per mode
        endpoints = endpoints.get(json.loads(config.get_json("mode") or '"peer"'), [])
    return tuple(endpoints)


def _max_message_bytes(limits: Limits) -> int:
    """Zenoh's own bound on a message the service receives (clients check uploads against it)."""
    return message_bound(limits.upload_bytes, limits.message_bytes)


def _describe(error: BaseException) -> str:
    """An unexpected error as a sentence: its kind and its message (some have none)."""
    text = str(error).strip()
    return f"{type(error).__name__}: {text}" if text else f"{type(error).__name__} (with no message)"


def _never_raising(log: Callable[[str], None]) -> Callable[[str], None]:
    """A log that cannot be written (a closed pipe) never fails what is being logged; it says so once."""
    failed: list[BaseException] = []

    def write(text: str) -> None:
        try:
            log(text)
        except Exception as error:
            if not failed:
                failed.append(error)
                with contextlib.suppress(Exception):
                    sys.stderr.write(f"etasl service: its log cannot be written ({_describe(error)}); "
                                     "further log lines are dropped\n")

    return write


PRIVATE_PREFIX = "etasl-service-"


def _private_directory() -> Path:
    """The service's private directory (the workers' socket, the short-lived credentials copy, dashboard
    files), mode 0700 in the temporary directory. Its name carries the service's process id and
    start time, so that a later start removes the directories of services that were killed."""
    _remove_stale_private_directories()
    pid = os.getpid()
    return Path(tempfile.mkdtemp(prefix=f"{PRIVATE_PREFIX}{pid}-{_started(pid)}-"))


def _started(pid: int) -> str:
    """A process's start time in clock ticks since boot (Linux), to tell a reused process id; "0" elsewhere."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[19]
    except (OSError, IndexError):
        return "0"


def _remove_stale_private_directories() -> None:
    for directory in Path(tempfile.gettempdir()).glob(f"{PRIVATE_PREFIX}*-*-*"):
        pid, _, rest = directory.name[len(PRIVATE_PREFIX):].partition("-")
        started = rest.partition("-")[0]
        try:
            if (not pid.isdigit() or directory.is_symlink() or directory.stat().st_uid != os.getuid()
                    or _started(int(pid)) == started):
                continue  # not ours, or its service is still running
        except OSError:
            continue
        shutil.rmtree(directory, ignore_errors=True)


def _key_expr(key: str) -> Any:
    import zenoh

    return zenoh.KeyExpr(key)


def _reply(query: Any, ok: bool, payload: bytes | str) -> None:
    data = payload.encode() if isinstance(payload, str) else payload
    try:
        if ok:
            query.reply(query.key_expr, data)
        else:
            query.reply_err(data)
    finally:
        query.drop()


def _positions_of(entry: ContextEntry | None) -> dict[str, float]:
    if entry is None:
        return {}
    if entry.handle is not None and entry.handle.status.get("positions"):
        return dict(entry.handle.status["positions"])
    return dict(entry.state.get("positions", {}))


def _settings_for(upload: Upload, old: ContextEntry | None) -> tuple[ContextSettings, list[str]]:
    """A replacing upload keeps the old settings unless it gives new ones; a statechart file that the
    new files no longer hold is detached (and said so)."""
    settings = upload.merged_settings(old.settings if old else None)
    notes = []
    names = {f.name for f in upload.files}
    if settings.fsm is not None and settings.fsm not in names:
        if "fsm" in upload.settings:
            raise ProtocolError(f"settings.fsm = {settings.fsm!r}: no such file in the upload "
                                f"(files: {', '.join(sorted(names))})")
        notes.append(f"statechart {settings.fsm} detached: the new files do not hold it")
        settings = msgspec.structs.replace(settings, fsm=None)  # a msgspec Struct (settings.py)
    if "robot" in upload.settings and settings.robot is not None:
        check_robot(settings.robot, names)
    return settings, notes


def check_robot(robot: str, files: set[str]) -> None:
    """The ``robot`` setting names an uploaded .urdf file or a robot of example-robot-data."""
    from etasl.robot.catalog import ROBOTS

    urdf = {n for n in files if n.endswith(".urdf")}
    if robot not in urdf and robot not in ROBOTS:
        known = [*sorted(urdf), *sorted(ROBOTS)]
        raise ProtocolError(f"settings.robot = {robot!r}: neither an uploaded .urdf file nor a robot name "
                            f"(known: {listed(known, most=40)}{did_you_mean(robot, known)})")
