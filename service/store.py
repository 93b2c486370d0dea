"""Persistence: each context's spec (files + settings) and run state, as JSON files written atomically.

    <store>/contexts/<ctx>/spec.json    {"files": [{"name", "text"}...], "settings": {...}, "version": n, "uploaded": ...}
    <store>/contexts/<ctx>/state.json   {"active": [...], "running": bool, "positions": {joint: q}, "fsm_state": ...}

Every write goes to a temporary file in the same directory, is flushed and fsync'ed, then renamed
over the old file (``os.replace`` is atomic) and the directory is fsync'ed: a file is always either
the old or the new version, whatever moment the process is killed at. The service replies to an
upload only after its spec is on disk, so an accepted upload is never lost.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from etasl.network.errors import ServiceError
from etasl.network.keys import check_context_name
from .protocol import SpecFile
from .settings import ContextSettings


def atomic_write(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` so that a crash leaves either the old or the new content."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_directory(path.parent)


def _fsync_directory(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass
class StoredContext:
    """A context as the store holds it."""

    name: str
    files: tuple[SpecFile, ...]
    settings: ContextSettings
    version: int = 1
    uploaded: float = 0.0
    state: dict[str, Any] = field(default_factory=dict)


class Store:
    """The directory of stored contexts."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.contexts = self.root / "contexts"
        try:
            self.contexts.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise ServiceError(f"store {self.root}: cannot create it: {error}") from None

    def _dir(self, name: str) -> Path:
        return self.contexts / check_context_name(name)

    def save_spec(self, name: str, files: tuple[SpecFile, ...], settings: ContextSettings, version: int) -> None:
        record = {"files": [f.to_json() for f in files], "settings": settings.to_json(), "version": version,
                  "uploaded": time.time()}
        atomic_write(self._dir(name) / "spec.json", json.dumps(record).encode())

    def save_settings(self, name: str, settings: ContextSettings) -> None:
        """Replaces the settings of a stored spec (its files stay)."""
        path = self._dir(name) / "spec.json"
        record = json.loads(path.read_bytes())
        record["settings"] = settings.to_json()
        atomic_write(path, json.dumps(record).encode())

    def save_state(self, name: str, state: dict[str, Any]) -> None:
        if (self._dir(name) / "spec.json").exists():
            atomic_write(self._dir(name) / "state.json", json.dumps(state).encode())

    def delete(self, name: str) -> None:
        directory = self._dir(name)
        if directory.exists():
            trash = self.root / f".deleted-{name}-{time.monotonic_ns()}"
            os.replace(directory, trash)  # atomic: the context is gone at once
            _fsync_directory(self.contexts)
            shutil.rmtree(trash, ignore_errors=True)

    def load_all(self) -> tuple[list[StoredContext], list[str]]:
        """Every stored context, and a message for each one that could not be read (left on disk)."""
        loaded, problems = [], []
        for directory in sorted(p for p in self.contexts.iterdir() if p.is_dir()):
            try:
                loaded.append(self._load(directory))
            except (OSError, ValueError, KeyError, TypeError) as error:
                problems.append(f"{directory}: cannot be restored ({error}); left as it is")
        return loaded, problems

    def _load(self, directory: Path) -> StoredContext:
        name = check_context_name(directory.name)
        record = json.loads((directory / "spec.json").read_bytes())
        files = tuple(SpecFile(f["name"], f["text"]) for f in record["files"])
        settings = ContextSettings.from_json(record["settings"])
        state_path = directory / "state.json"
        state = json.loads(state_path.read_bytes()) if state_path.exists() else {}
        return StoredContext(name, files, settings, int(record.get("version", 1)), float(record.get("uploaded", 0)), state)

