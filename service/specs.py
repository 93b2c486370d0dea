"""Building a Context from uploaded files: the one place where an untrusted spec becomes a task.

Spec documents go through ``etasl.document.loads`` (data only, size and node limits). Lua task files
go through the Lua front-end (``etasl.lua``), which runs them in its sandbox with memory and
instruction limits. Statecharts (``*.fsm.lua``), robot descriptions (``.urdf``), the data files of
plug-ins (entry point group ``etasl.upload_files``: e.g. etasl.pbd's trajectory models ``*.pbd.json``
and demonstrations ``*.demo.json``, each of which refits the model it names before the task reads it)
are not task files, nor are the files that ``settings.crospi`` names (a crospi task's setup, task list
and Lua robot specification). Nothing here executes Python from a file. The build runs in the
context's own worker process, so a build that crashes or hangs takes nothing else with it.
"""

from __future__ import annotations

import functools
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any, Collection, Mapping, Sequence

from etasl import plugins
from etasl.context import Context
from etasl.crospi import SERVICE_HINTS, CrospiSetup, PackagePath, Setup, Skill, parse_json
from etasl.errors import SpecError

from .protocol import SpecFile
from .settings import CrospiSettings

#: Plug-ins' uploaded data files: each entry an object with ``suffixes`` (the names of its files, which
#: are no task files) and ``prepare(texts)`` (name -> text of every uploaded file; returns the files it
#: rewrites before the task is built, e.g. a model refitted with uploaded demonstrations).
UPLOAD_FILES_GROUP = "etasl.upload_files"


@functools.cache
def upload_plugins() -> tuple[Any, ...]:
    return tuple(entry.load() for entry in sorted(plugins.entry_points(UPLOAD_FILES_GROUP),
                                                  key=lambda e: e.name))


def _data_suffixes() -> tuple[str, ...]:
    return tuple(suffix for plugin in upload_plugins() for suffix in plugin.suffixes)


def task_files(files: Sequence[SpecFile], statecharts: Collection[str] = (),
               data_files: Collection[str] = ()) -> list[SpecFile]:
    """The files that define the task, in upload order: not the statecharts (``*.fsm.lua`` and those
    attached by the ``fsm`` setting), not the robot descriptions, not the plug-ins' data files (e.g.
    ``*.pbd.json``, which a Lua task reads), not the ``data_files`` (read by a task's libraries)."""
    return [f for f in files if f.name.endswith((".lua", ".json"))
            and not f.name.endswith(_data_suffixes())
            and not f.is_statechart and f.name not in statecharts and f.name not in data_files]


def build_context(files: Sequence[SpecFile], params: Mapping[str, object] | None = None,
                  statecharts: Collection[str] = (), crospi: CrospiSettings | None = None) -> Context:
    """A new Context from uploaded files; a SpecError names the file and what is wrong."""
    task = task_files(files, statecharts, crospi_files(crospi, files) if crospi is not None else ())
    if not task:
        names = ", ".join(f.name for f in files) or "none"
        raise SpecError(f"no task file (.lua or a .json spec document) among the uploaded files: {names}")
    documents = [f for f in task if f.name.endswith(".json")]
    if documents:
        if len(task) != 1:
            raise SpecError(f"{documents[0].name}: a spec document is a whole context; upload it as the only "
                            f"task file (task files: {', '.join(f.name for f in task)})")
        return _document(documents[0])
    return _lua(task, files, params or {}, crospi)


def _document(file: SpecFile) -> Context:
    from etasl.document import loads

    try:
        return loads(file.text)
    except SpecError as error:
        raise SpecError(f"{file.name}: {error}") from None


def _lua(task: list[SpecFile], files: Sequence[SpecFile], params: Mapping[str, object],
         crospi: CrospiSettings | None = None) -> Context:
    """Runs the Lua task files in the sandbox. They are written to a private directory first (with the
    other uploaded files, so that a task can name an uploaded URDF) because the front-end reads files."""
    from etasl.lua import LuaOptions, load_lua_files

    with tempfile.TemporaryDirectory(prefix="etasl-upload-") as directory:
        root = Path(directory)
        texts = {f.name: f.text for f in files}
        for plugin in upload_plugins():
            texts.update(plugin.prepare(texts))  # e.g. the trajectory models, with their uploaded demonstrations
        for name, text in texts.items():
            (root / name).write_text(text, encoding="utf-8")
        try:
            options = LuaOptions(confine_files=True, crospi=crospi_setup(crospi, files, root))
            return load_lua_files([root / f.name for f in task], dict(params), Context(), options)
        except SpecError as error:  # name the files as they were uploaded, not where they were written
            raise SpecError(str(error).replace(f"{root}/", "")) from None


def crospi_setup(settings: CrospiSettings | None, files: Sequence[SpecFile], root: Path) -> CrospiSetup:
    """What a crospi task reads, from settings.crospi: its packages are the upload folder ``root``."""
    settings = settings or CrospiSettings()
    texts = {f.name: f.text for f in files}

    def uploaded(name: str, field: str) -> object:
        if name not in texts:
            raise SpecError(f"settings.crospi.{field} = {name!r}: no uploaded file of that name "
                            f"(uploaded: {', '.join(texts) or 'none'})")
        return parse_json(texts[name], name)

    packages = PackagePath({name: root for name in settings.packages}, flat=True, sources="settings.crospi.packages")
    result = CrospiSetup(packages, hints=SERVICE_HINTS,
                         parameter_sources=(("settings.crospi.parameters", settings.parameters, False),))
    if settings.setup is not None:
        setup = Setup.from_json(uploaded(settings.setup, "setup"), settings.setup)
        result = replace(result, robot=setup.robot, initial_joints=setup.initial_joints)
    if settings.skills is not None:
        result = result.with_skill(Skill.from_json(uploaded(settings.skills, "skills"), settings.skill, settings.skills))
    return result


def crospi_files(settings: CrospiSettings, files: Sequence[SpecFile]) -> list[str]:
    """The uploaded files that settings.crospi names: the setup, the task list, a Lua robot specification
    (which reqs.robot_model runs; a package file is found by its name in the upload)."""
    robot = crospi_setup(settings, files, Path(".")).robot
    lua = [Path(robot.file_path).name] if robot is not None and robot.file_path else []
    return [name for name in (settings.setup, settings.skills, *lua) if name]
