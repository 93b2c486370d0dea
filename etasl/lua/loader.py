"""Loading Lua task specifications into a Context, several files into one, as the original's drivers do.

The files share one Lua state, so a robot file can leave globals (``robot = ...``) that the task file
after it uses. ``ctx`` and ``time`` are globals from the start, like the expression library; the
libraries ``context``, ``geometric``, ``geometric3``, ``robot_definitions``, ``task_library`` and
``collision`` come with ``require``, and so do the libraries of installed packages outside the core
(entry points ``etasl.lua_libraries``, e.g. ``pbd``). Parameters (``--set name=value``) are globals too, and
``readFromParam(name)`` looks a parameter up first.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..context import Context
from ..errors import SpecError
from ..geometric_constraints import GENERATORS
from ..robot import ROBOTS
from . import sandbox as sb
from .bridge import Bridge, LuaLibrary, plugin_libraries
from .diagnostics import SourceFiles, spec_error
from .fields import check_size

#: The Lua libraries shipped in etasl/lua/lib (files whose name starts with "_" are private).
LIBRARIES: tuple[str, ...] = ("context", "geometric", "geometric3", "robot_definitions", "task_library",
                              "estimcontext", "collision", "output_utils")
LIBRARIES += ("libexpressiongraph_spline", "libexpressiongraph_bspline", "bspline")  # etasl.spline

#: Libraries of the original (or of Lua) that a spec may require but that etasl does not provide.
NOT_AVAILABLE = {
    "os": "the os library is not available to a spec", "io": "the io library is not available to a spec",
    "debug": "the debug library is not available to a spec (only debug.getinfo and debug.traceback are)",
    "package": "package is a table of the spec (package.path), not a library",
    "libexpressiongraph_velocities": "the original's velocity library is not supported by etasl yet",
    "libexpressiongraph_context_lua": "the context is given: use require('context')",
    "rfsm": "finite state machines run outside the task specification",
    "ilua": "the interactive console is not available",
}
#: crospi's libraries (the Python side is etasl.lua.crospi_lib): packages, URDF world models, task parameters.
CROSPI_LIBRARIES = ("libamentlua", "urdfreader", "task_requirements")
#: Lua's libraries that a spec has as globals: require gives that global, as Lua's require does.
STANDARD_LIBRARIES = ("math", "string", "table", "coroutine", "utf8")
_MODULE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
MAX_SOURCE_BYTES = 4 * 2**20
MAX_SEARCH_TEMPLATES = 32  # of package.path: more is no search path, only work


@dataclass(frozen=True)
class LuaOptions:
    """How a Lua spec is run: its caps, and whether it may require .lua files beside it."""

    max_memory: int = sb.LuaLimits.max_memory
    max_instructions: int = sb.LuaLimits.max_instructions
    max_seconds: float | None = sb.LuaLimits.max_seconds
    allow_local_require: bool = False
    print_sink: Callable[[str], None] | None = None
    #: what crospi's libraries read: packages, the setup's robot, skill parameters (etasl.crospi.CrospiSetup)
    crospi: Any = None
    #: Read only files beside the spec files and robots of example-robot-data by name (a service
    #: runs specs of others: they must not learn about the machine's other files).
    confine_files: bool = False

    @property
    def limits(self) -> sb.LuaLimits:
        return sb.LuaLimits(self.max_memory, self.max_instructions, self.max_seconds)


class LuaSession:
    """One sandboxed Lua state bound to one Context."""

    def __init__(self, ctx: Context, params: Mapping[str, object], options: LuaOptions):
        self.ctx, self.params, self.options = ctx, dict(params), options
        self.sources = SourceFiles()
        self.folders: list[Path] = []
        self.sandbox = sb.Sandbox(options.limits, options.print_sink)
        self.bridge = Bridge(self.sandbox, self.find_module, self.resolve_file, self.resolve_param,
                             self.resolve_data_file, lambda: check_size(self.ctx))
        self._start()

    def _start(self) -> None:
        g = self.sandbox.globals
        b = self.sandbox.runtime.execute(sb.library_source("_bridge"), self.bridge.lua_table(), self.sandbox.api,
                                         name="=etasl:_bridge.lua", mode="t")
        self.bridge.wrap = b.wrap
        g.require = b.require
        from .crospi_lib import CrospiLibrary

        self.crospi_library = CrospiLibrary(self)
        b.crospi = self.crospi_library.lua_table()
        b.standard = self.sandbox.table_from({name: g[name] for name in STANDARD_LIBRARIES})
        g.ctx = self.bridge.wrapped(self.ctx)
        g.time = self.bridge.wrapped(self.ctx.time)
        for name, value in self.params.items():
            self._set_parameter(name, value)

    def _set_parameter(self, name: str, value: object) -> None:
        g = self.sandbox.globals
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise SpecError(f"--set {name}=...: a Lua parameter name must be an identifier")
        if g[name] is not None:
            raise SpecError(f"--set {name}=...: '{name}' is already a name of the spec environment; choose another")
        g[name] = value

    # --- modules and files ----------------------------------------------------------------------
    def find_module(self, name: Any, search_path: Any = "") -> tuple[str, str, bool]:
        """(source, chunk name, is a shipped library) for require(name): a shipped library, else a
        file on the spec's ``package.path`` that the spec may read (beside its files or in a declared
        package), else, when allowed, a file beside the spec."""
        if not isinstance(name, str):
            raise SpecError(f"require expects a module name (a string), got {type(name).__name__}")
        if name in LIBRARIES or name in CROSPI_LIBRARIES:
            return sb.library_source(name), f"=etasl:{name}.lua", True
        plugin = plugin_libraries().get(name)
        if isinstance(plugin, LuaLibrary):  # a library of a package outside the core (entry point)
            return plugin.source, f"=etasl:{name}.lua", True
        if plugin is not None:
            raise SpecError(f"require('{name}'): the library is installed but {plugin}")
        if name in STANDARD_LIBRARIES:  # the table the sandbox started with, even if a spec reassigned the global
            return f"return (...).standard.{name}", f"=etasl:{name}", True
        if name in NOT_AVAILABLE:
            raise SpecError(f"require('{name}'): {NOT_AVAILABLE[name]}")
        found = self._on_search_path(name, search_path)
        if found is not None:
            return found
        if not self.options.allow_local_require:
            available = ", ".join((*LIBRARIES, *plugin_libraries(), *CROSPI_LIBRARIES, *STANDARD_LIBRARIES))
            raise SpecError(f"require('{name}'): no shipped library of that name (available: {available}) and no "
                            "file on package.path; requiring files beside the spec is not allowed here "
                            "(allow_local_require / --allow-require)")
        if not _MODULE_NAME.fullmatch(name):
            raise SpecError(f"require('{name}'): a module name is words separated by dots")
        relative = Path(*name.split(".")).with_suffix(".lua")
        for folder in self.folders:
            candidate = (folder / relative).resolve()
            if candidate.is_file() and candidate.is_relative_to(folder.resolve()):
                text = _read(candidate)
                display = str(folder / relative)
                self.sources.add(display, text)
                return text, f"@{display}", False
        raise SpecError(f"require('{name}'): no file {relative} beside the spec "
                        f"(looked in {', '.join(map(str, self.folders)) or 'no folder'})")

    def _on_search_path(self, name: str, search_path: Any) -> tuple[str, str, bool] | None:
        """The first template of ``package.path`` (``dir/?.lua;...``) naming a file the spec may read."""
        if not isinstance(search_path, str) or not search_path or not _MODULE_NAME.fullmatch(name):
            return None
        templates = [t for t in search_path.split(";") if "?" in t][:MAX_SEARCH_TEMPLATES]
        for template in templates:
            try:
                path = self.crospi_library.resolve_file(template.replace("?", name.replace(".", "/")), "require")
            except SpecError:
                continue
            display = str(path)
            text = _read(path)
            self.sources.add(display, text)
            return text, f"@{display}", False
        return None

    def resolve_file(self, path: Any) -> str:
        """A URDF path as the spec gives it: as is, else beside a spec file; robot names pass through."""
        return self._resolve(path, robots=True)

    def resolve_data_file(self, path: Any) -> str:
        """A data file a spec names (a trajectory model): as is, else beside a spec file."""
        return self._resolve(path, robots=False)

    def _resolve(self, path: Any, robots: bool) -> str:
        if not isinstance(path, str):
            raise SpecError(f"expected a file name, got {type(path).__name__}")
        if self.options.confine_files:
            return self._confined_file(path, robots)
        if Path(path).is_file():
            return path
        for folder in self.folders:
            if (folder / path).is_file():
                return str(folder / path)
        return path

    def _confined_file(self, path: str, robots: bool) -> str:
        """Only a robot name (for robots), or a file inside the spec files' folders (no way out of them)."""
        if robots and path in ROBOTS:
            return path
        for folder in self.folders:
            candidate = (folder / path).resolve()
            if candidate.is_relative_to(folder.resolve()) and candidate.is_file():
                return str(candidate)
        robot_names = f"robots of example-robot-data by name ({', '.join(sorted(ROBOTS)[:6])}, ...) and " if robots else ""
        raise SpecError(f"file {path!r}: here a spec reads only {robot_names}files uploaded with it")

    def resolve_param(self, name: Any) -> tuple[str, str]:
        """readFromParam: a parameter (--set name=file.urdf or XML text), else a robot of example-robot-data."""
        if not isinstance(name, str):
            raise SpecError(f"readFromParam expects a parameter name, got {type(name).__name__}")
        for key in (name, name.strip("/").replace("/", "_")):
            value = self.params.get(key)
            if isinstance(value, str):
                return ("xml", value) if value.lstrip().startswith("<") else ("file", self.resolve_file(value))
        parts = [p for p in name.split("/") if p and p != "robot_description"]
        return "file", parts[-1] if parts else name

    # --- running ------------------------------------------------------------------------------
    def run_file(self, path: Path) -> None:
        display = str(path)
        text = _read(path)
        self.sources.add(display, text)
        folder = path.parent
        if folder not in self.folders:
            self.folders.append(folder)
        function, message = self.sandbox.load(text, f"@{display}")
        if function is None:
            raise spec_error(f"{message}\n  (a Lua syntax error)", display, None, self.sources)
        ok, kind, error, file, line, traceback = self.sandbox.run(function, what=f"the spec {display}")
        if not ok:
            raise self._error(kind, error, file or display, line, traceback)

    def _error(self, kind: str, error: Any, file: str, line: int | None, traceback: str) -> SpecError:
        if kind == "limit":
            text = self.options.limits.describe(self.sandbox.exhausted() or "instructions")
        elif kind == "memory":
            text = (f"the memory limit of {self.options.max_memory / 2**20:g} MiB for Lua was exceeded "
                    "(a huge table or string?)")
            line = None
        elif kind == "python" and isinstance(error, SpecError):
            text = str(error)
        elif kind == "python" and isinstance(error, BaseException):
            text = f"{type(error).__name__}: {error}"
        else:
            text = _with_library_hint(str(error))
        return spec_error(text, file, line, self.sources, traceback)


#: The globals each shipped library defines, for the hint when a spec forgot to require it.
LIBRARY_GLOBALS = {
    "context": ("Variable", "Constraint", "BoxConstraint", "VelocityConstraint", "Monitor", "deriv", "UrdfExpr",
                "create_motionprofile_trapezoidal", "get_duration", "get_output_profile", "rospack_find",
                "make_identifier", "addJointsToOutputExpression"),
    "geometric": ("translate_x", "translate_y", "translate_z", "rotate_x", "rotate_y", "rotate_z",
                  "angle_between_vectors", "angle_between_vectors2", "angle_plane_vector", "angle_plane_plane",
                  "distance_point_point", "distance_line_point", "distance_line_line", "camera_model",
                  "distance_segment_segment", "distance_segment_point", "trajectory_circular"),
    "geometric3": ("angle_line_line", "angle_line_plane", "distance_point_line", "distance_point_plane",
                   "distance_line_plane", "distance_plane_plane", *GENERATORS),
    "robot_definitions": ("Robot_bimanual", "PR2_START"),
    "task_library": ("CollisionConstraint", "desired_joint_positions", "link_distance"),
    "estimcontext": ("Meas", "Estimator"),
    "libexpressiongraph_spline": ("CubicSpline", "getSplineOutput", "createSpline"),
    "libexpressiongraph_bspline": ("bspline_expr", "bspline_basis"),
    "collision": ("distance_between", "Box", "Sphere", "CapsuleX", "CapsuleY", "CapsuleZ", "CylinderX", "CylinderY",
                  "CylinderZ", "ConeX", "ConeY", "ConeZ", "MultiSphere", "ConvexObject", "ConvexObjectScale"),
}
_NIL_GLOBAL = re.compile(r"a nil value \(global '(\w+)'\)")


def _with_library_hint(message: str) -> str:
    match = _NIL_GLOBAL.search(message)
    if match:
        plugins = {name: lib.globals for name, lib in plugin_libraries().items() if isinstance(lib, LuaLibrary)}
        for library, names in {**LIBRARY_GLOBALS, **plugins}.items():
            if match.group(1) in names:
                return f"{message}\n  {match.group(1)} is defined by require(\"{library}\")"
    return message


def _read(path: Path) -> str:
    try:
        data = path.read_bytes()
    except OSError as error:
        raise SpecError(f"{path}: cannot be read: {error.strerror}") from None
    if len(data) > MAX_SOURCE_BYTES:
        raise SpecError(f"{path}: a spec file of {len(data)} bytes is larger than {MAX_SOURCE_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SpecError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None


def load_lua_files(paths: Sequence[str | Path], params: Mapping[str, object] | None = None,
                   ctx: Context | None = None, options: LuaOptions | None = None) -> Context:
    """Runs the files in order in one Lua state bound to ``ctx`` (a new Context if None) and returns it.

    Python spec files (.py) among them are loaded in their turn into the same context.
    """
    ctx = ctx if ctx is not None else Context()
    params = params or {}
    session = LuaSession(ctx, params, options or LuaOptions())
    for raw in paths:
        path = Path(raw)
        if not path.is_file():
            raise SpecError(f"{path}: no such spec file")
        if path.suffix == ".lua":
            session.run_file(path)
        elif path.suffix == ".py":
            from ..specfile import load_python_spec

            load_python_spec(path, ctx, params)
        else:
            raise SpecError(f"{path}: a {path.suffix or 'file without suffix'} cannot be loaded together with Lua specs")
    return ctx


__all__ = ["LIBRARIES", "LuaOptions", "LuaSession", "load_lua_files"]
