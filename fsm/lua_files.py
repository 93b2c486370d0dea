"""The files ``rfsm.load(name)`` and ``dofile(name)`` may read: those beside the statechart, nothing else.

A statechart file may come from someone else (the service runs uploaded ones), so the names it
loads are confined: :class:`FolderFiles` reads files inside the statechart's folder (no absolute
paths, no way out through ``..`` or symbolic links; a name is looked up beside the statechart, then,
as rFSM's ``dofile`` does, from the working folder, if that also leads inside the statechart's
folder), :class:`UploadedFiles` only the files uploaded
with it, by name. Without either, ``rfsm.load`` is refused. Each file is at most ``MAX_BYTES`` of
UTF-8 text, and a statechart loads at most ``MAX_LOADS`` files.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath
from typing import Mapping, Protocol

from .errors import FsmError
from .loader import _read_text

MAX_BYTES = 4 * 2**20
MAX_LOADS = 100


class StatechartFiles(Protocol):
    def read(self, name: str, caller: str = "rfsm.load") -> tuple[str, str]:
        """(the file's display name, its text), or FsmError saying why not."""


class FolderFiles:
    """The files inside one folder (the statechart's)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    def read(self, name: str, caller: str = "rfsm.load") -> tuple[str, str]:
        _check_name(name, caller)
        root = self.folder.resolve()
        beside, from_cwd = (self.folder / name).resolve(), (Path.cwd() / name).resolve()
        if not beside.is_relative_to(root):
            raise FsmError(f"{caller}('{name}'): a statechart loads only files inside its folder {self.folder}")
        found = [p for p in (beside, from_cwd) if p.is_relative_to(root) and p.is_file()]
        if not found:
            raise FsmError(f"{caller}('{name}'): no file {name} beside the statechart (in {self.folder})")
        _check_size(name, found[0].stat().st_size, caller)
        return str(self.folder / name) if found[0] == beside else str(found[0]), _read_text(found[0])


class UploadedFiles:
    """The files uploaded with a statechart, by name."""

    def __init__(self, files: Mapping[str, str]):
        self.files = dict(files)

    def read(self, name: str, caller: str = "rfsm.load") -> tuple[str, str]:
        _check_name(name, caller)
        key = str(PurePosixPath(name))
        if key not in self.files:
            lua = ", ".join(sorted(n for n in self.files if n.endswith(".lua"))) or "none"
            raise FsmError(f"{caller}('{name}'): no such uploaded file (uploaded Lua files: {lua})")
        text = self.files[key]
        _check_size(name, len(text.encode("utf-8")), caller)
        return key, text


def _check_name(name: str, caller: str) -> None:
    if not name or "\0" in name or Path(name).is_absolute() or name.startswith("~"):
        raise FsmError(f"{caller}('{name}'): give a file name relative to the statechart's folder")


def _check_size(name: str, size: int, caller: str) -> None:
    if size > MAX_BYTES:
        raise FsmError(f"{caller}('{name}'): the file is larger than {MAX_BYTES // 2**20} MiB")
