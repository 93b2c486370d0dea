"""The Python side of the crospi libraries of one Lua session: ``libamentlua``, ``urdfreader`` and
``task_requirements`` (``etasl/lua/lib/*.lua``) call these through the bridge table ``B.crospi``.

The data and the rules are in :mod:`etasl.crospi` and :mod:`etasl.robot.worldmodel`; here is what a
spec may reach: files only beside its spec files or inside a declared package (after symbolic links
are followed, in the CLI as in the service); nothing is written (``writeDot`` writes no file and prints
that it did not: a spec from the network must not write files on the machine that runs it, and
the older robot files that call it want a drawing, not something the task needs).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import lupa.lua54 as lupa

from .. import crospi
from ..context import Context
from ..errors import SpecError
from ..robot.model import MAX_URDF_CHARACTERS
from ..robot.worldmodel import WorldModel
from .values import as_mapping, lua_type, lua_type_names

if TYPE_CHECKING:
    from .loader import LuaSession

MAX_DEPTH = 4  # the bridge copies tables this deep; a parameter is at most an array of values


class CrospiLibrary:
    """The functions behind ``B.crospi`` for one LuaSession."""

    def __init__(self, session: "LuaSession"):
        self.session = session
        setup = session.options.crospi
        if setup is None:  # a service passes its own (an empty one reads nothing from the environment)
            setup = crospi.CrospiSetup() if session.options.confine_files else \
                crospi.CrospiSetup(crospi.PackagePath.from_options())
        self.setup: crospi.CrospiSetup = setup

    def lua_table(self) -> Any:
        plain: dict[str, Callable[..., Any]] = {
            "share_directory": self.share_directory, "rospack_find": self.rospack_find, "load_file": self.load_file, "connections": self.connections,
            "get_expressions": self.get_expressions, "joint_names": self.joint_names,
            "connections_below": self.connections_below, "resolve": self.resolve,
            "robot_specification": self.robot_specification, "check_robot": self.check_robot,
            "unknown_parameter": self.unknown_parameter, "no_member": self.no_member, "fail": self.fail,
        }
        raw: dict[str, Callable[..., Any]] = {"lua_file": self.lua_file, "read_urdf_model": self.read_urdf_model, "declare": self.declare}
        functions = {name: self._function(name, fn, name in raw) for name, fn in {**plain, **raw}.items()}
        return self.session.sandbox.table_from(functions)

    def _function(self, name: str, fn: Callable[..., Any], raw: bool) -> Callable[..., tuple]:
        """fn as the bridge calls it: results as (value, tag) pairs. The functions take Lua tables
        through ``_python`` only, which keeps no Lua function or table (no metamethod runs later)."""
        bridge = self.session.bridge

        def call(*args: Any) -> tuple:
            try:
                result = fn(*args)
            except TypeError as error:
                if isinstance(error, SpecError):
                    raise
                raise SpecError(f"{name}: wrong arguments: {lua_type_names(str(error))}") from None
            return (result, None) if raw else bridge.export(result)

        return call

    # --- packages and files -----------------------------------------------------------------------
    def share_directory(self, name: Any) -> str:
        return str(self.setup.packages.share_directory(name))

    def rospack_find(self, name: Any) -> str:
        """rospack_find(name): a declared package's folder (--package NAME=DIR, ETASL_PACKAGE_PATH,
        the service's settings.crospi.packages), else a ``*_description`` robot package of
        example-robot-data; an unknown name is refused with both lists."""
        packages = self.setup.packages
        if isinstance(name, str) and name in packages.packages:
            return str(packages.packages[name])
        from .bridge import rospack_find_robot

        try:
            return rospack_find_robot(name)
        except SpecError as error:
            if not isinstance(name, str):
                raise
            declared = ", ".join(sorted(packages.packages)) or "none"
            raise SpecError(f"{error}; declared packages: {declared} (declare one with {packages.sources})") from None

    def resolve_file(self, path: Any, what: str) -> Path:
        """A file a spec may read (see ``_resolve``), e.g. a template of its package.path."""
        return self._resolve(path, what)

    def _resolve(self, path: Any, what: str) -> Path:
        """A file a spec names: relative to its spec files' folders, or absolute inside one of them or
        inside a declared package; the service's flat packages find a file by its name. ``what`` is
        formatted with the path."""
        if not isinstance(path, str) or not path:
            raise SpecError(f"{what.format(path='...')} expects a file name (a string), got {lua_type(path)}")
        folders = [f.resolve() for f in self.session.folders]
        packages = self.setup.packages
        roots = folders + [r.resolve() for r in packages.roots()]
        given = Path(path)
        candidates = [given] if given.is_absolute() else [f / given for f in folders]
        if packages.flat and given.is_absolute():
            candidates += [root / given.name for root in packages.roots() if _lexically_inside(given, root)]
        for candidate in candidates:
            resolved = candidate.resolve()
            if resolved.is_file() and any(resolved.is_relative_to(root) for root in roots):
                return resolved
        if self.session.options.confine_files:
            where = "the files uploaded with the spec"
        else:
            where = (f"files beside the spec files ({', '.join(map(str, folders)) or 'none'}) and inside the declared "
                     f"packages ({', '.join(f'{n}={d}' for n, d in packages.packages.items()) or 'none'})")
        raise SpecError(f"{what.format(path=repr(path))}: no such file among those a spec may read: {where}; "
                        f"declare a package with {packages.sources}")

    def load_file(self, path: Any) -> str:
        """urdfreader.loadFile: the text of a URDF file."""
        resolved = self._resolve(path, "urdfreader.loadFile({path})")
        size = resolved.stat().st_size
        if size > MAX_URDF_CHARACTERS * 4:
            raise SpecError(f"urdfreader.loadFile({path!r}): {size} bytes; a URDF file has at most "
                            f"{MAX_URDF_CHARACTERS} characters")
        try:
            return resolved.read_bytes().decode("utf-8")
        except UnicodeDecodeError as error:
            raise SpecError(f"urdfreader.loadFile({path!r}): not UTF-8 text ({error.reason} at byte {error.start})") \
                from None

    def lua_file(self, path: Any) -> Any:
        """A Lua robot specification file, loaded (not run) as a chunk of this session."""
        from .loader import _read

        resolved = self._resolve(path, "the robot specification file {path}")
        display = str(resolved)
        text = _read(resolved)
        self.session.sources.add(display, text)
        if resolved.parent not in self.session.folders:
            self.session.folders.append(resolved.parent)
        function, message = self.session.sandbox.load(text, f"@{display}")
        if function is None:
            raise SpecError(f"{display}: {message} (a Lua syntax error)")
        return function

    # --- urdfreader -------------------------------------------------------------------------------
    def read_urdf_model(self, xml: Any, options: Any = None) -> WorldModel:
        if options is not None:
            unknown = list(_python(options, "readUrdf options") or ())
            if unknown:
                raise SpecError(f"urdfreader.readUrdf(xml, options): option {unknown[0]!r} is not supported by etasl "
                                "(give {})")
        return WorldModel.from_xml(xml)

    @staticmethod
    def connections(model: Any) -> dict[str, dict[str, str]]:
        """The ``connections`` table of a world model: joint name -> {name, type, parent, child}."""
        return {name: vars(c) for name, c in _world_model(model, "connections").connections.items()}

    def get_expressions(self, model: Any, ctx: Any, requests: Any) -> tuple[dict[Any, Any], list[str]]:
        wm = _world_model(model, "getExpressions")
        if not isinstance(ctx, Context):
            raise SpecError(f"getExpressions(VL, ctx, frames): ctx must be the context, got {lua_type(ctx)}")
        wanted = _python(requests, "getExpressions(VL, ctx, frames): frames")
        if isinstance(wanted, list):
            wanted = {k + 1: pair for k, pair in enumerate(wanted)}
        if not isinstance(wanted, dict):
            raise SpecError(f"getExpressions(VL, ctx, frames): frames must be a table {{name = {{child_link, "
                            f"parent_link}}, ...}}, got {lua_type(requests)}")
        frames, joints = wm.get_expressions(ctx, wanted)
        start = {name: value for name, value in self.setup.initial_joints.items()
                 if name in joints and ctx.variables[name].vartype == "robot"}
        ctx.set_initial_scalar_values(start)  # where the setup's simulated robot starts
        return frames, joints

    @staticmethod
    def joint_names(model: Any) -> list[str]:
        return _world_model(model, "getAllJointNames").joint_names()

    @staticmethod
    def connections_below(model: Any, root: Any = None) -> list[dict[str, str]]:
        if root is not None and not isinstance(root, str):
            raise SpecError(f"allconnections(root): root must be a link name, got {lua_type(root)}")
        return [vars(c) for c in _world_model(model, "allconnections").connections_below(root)]

    # --- task_requirements ------------------------------------------------------------------------
    @staticmethod
    def declare(kind: str, spec: Any) -> crospi.Parameter:
        fields = _python(spec, f"reqs.params.{kind}")
        if not isinstance(fields, dict):
            raise SpecError(f"reqs.params.{kind} expects a table of named fields {{name = ..., description = ..., "
                            f"default = ...}}, got {lua_type(spec)}")
        return crospi.declare(kind, fields)

    def resolve(self, description: Any, declarations: Any, extra: Any = None,
                label: str = "_JSON_TASK_SPECIFICATION_PARAMETERS_STRING") -> tuple[dict[str, Any], list[str]]:
        if not isinstance(description, str):
            raise SpecError(f"reqs.parameters(description, parameters): description must be a string, got "
                            f"{lua_type(description)}")
        items = _python(declarations, "reqs.parameters(description, parameters): parameters", raw_objects=True)
        if not isinstance(items, list):
            raise SpecError("reqs.parameters(description, parameters): parameters must be a list {reqs.params.scalar"
                            "{...}, ...}")
        for k, item in enumerate(items):
            if not isinstance(item, crospi.Parameter):
                raise SpecError(f"reqs.parameters: item {k + 1} is {lua_type(item)}, not a parameter from reqs.params.*")
        source = None
        if isinstance(extra, str):
            source = (label, crospi.parse_json(extra, label))
        elif extra is not None:
            source = (label, _python(extra, label))
        if source is not None and not isinstance(source[1], dict):
            raise SpecError(f"{label}: expected a JSON object of parameters")
        values = crospi.resolve(items, self.setup, source)
        return values, list(values)

    @staticmethod
    def unknown_parameter(name: Any, declared: Any) -> None:
        names = _python(declared, "declared") or []
        raise SpecError(f"param.get({_shown(name)}): no parameter of that name is declared (declared: "
                        f"{', '.join(names)})")

    def robot_specification(self, required: Any, json_text: Any = None) -> dict[str, Any]:
        """What reqs.robot_model loads: the setup's robot specification (or crospi's JSON string)."""
        required = [] if required is None else _python(required, "reqs.robot_model(required_frames)")
        if not isinstance(required, list) or not all(isinstance(r, str) for r in required):
            raise SpecError("reqs.robot_model(required_frames): expected a list of frame names {\"tcp_frame\", ...}")
        if isinstance(json_text, str):
            label = "_JSON_ROBOTSPECIFICATION_STRING"
            spec = crospi.RobotSpecification.from_json(crospi.parse_json(json_text, label), label)
        elif self.setup.robot is not None:
            spec = self.setup.robot
        else:
            raise SpecError(f"reqs.robot_model: no robot specification; give the crospi setup with "
                            f"{self.setup.hints['setup']} (its blackboard.robot.default_robot_specification)")
        packages = self.setup.packages
        result: dict[str, Any] = {"kind": spec.kind, "where": spec.where, "robot_joints": list(spec.robot_joints),
                                  "required": required}
        if spec.file_path is not None:  # kind "lua"
            result["file_path"] = packages.interpolate(spec.file_path)
            return result
        undefined = [r for r in required if r not in spec.frames]
        if undefined:
            raise SpecError(f"reqs.robot_model: the required frame {undefined[0]!r} is not defined by the robot "
                            f"specification ({spec.where} defines {', '.join(spec.frames)})")
        if spec.urdf_path is None:
            raise SpecError(f"reqs.robot_model: the robot specification ({spec.where}) has no urdf_path")
        result["urdf_path"] = packages.interpolate(spec.urdf_path)
        result["requests"] = {name: list(pair) for name, pair in spec.frames.items()
                              if name == "tcp_frame" or name in required}
        return result

    @staticmethod
    def check_robot(where: Any, required: Any, frames: Any, joints: Any, robot_joints: Any) -> None:
        """The checks of crospi's robot_model: required frames defined, robot_joints in the world model."""
        frames, joints = _python(frames, "frames") or [], _python(joints, "joints") or []
        for name in _python(required, "required") or []:
            if name not in frames:
                raise SpecError(f"reqs.robot_model: the required frame {name!r} is not defined by the robot "
                                f"specification ({where} defines {', '.join(map(str, frames)) or 'no frame'})")
        robot_joints = _python(robot_joints, "robot_joints") or []
        if not robot_joints:
            raise SpecError(f"reqs.robot_model: the robot specification defines no robot_joints ({where})")
        missing = [j for j in robot_joints if j not in joints]
        if missing:
            raise SpecError(f"reqs.robot_model: robot_joints {', '.join(missing)} of {where} are not joints of the "
                            f"robot model (its joints: {', '.join(map(str, joints))})")

    # --- refusals -----------------------------------------------------------------------------------
    @staticmethod
    def no_member(owner: Any, key: Any, available: Any = None) -> None:
        names = _python(available, "available") or []
        hint = f"; it has {', '.join(map(str, names))}" if names else ""
        key = key if isinstance(key, str) else f"[{_shown(key)}]"
        raise SpecError(f"{owner}.{key}: not provided by etasl{hint}")

    @staticmethod
    def fail(message: Any) -> None:
        raise SpecError(message if isinstance(message, str) else _shown(message))


def _world_model(value: Any, method: str) -> WorldModel:
    if not isinstance(value, WorldModel):
        raise SpecError(f"{method}: call it on a world model from urdfreader.readUrdf with ':' "
                        f"(wm:{method}(...)), got {lua_type(value)}")
    return value


def _shown(value: Any) -> str:
    """A value in a message: strings and numbers as they are, else only the Lua type (str() of a Lua
    table could run a spec's __tostring)."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(value)
    return f"a {lua_type(value)}"


def _lexically_inside(path: Path, root: Path) -> bool:
    try:
        return Path(os.path.normpath(path)).is_relative_to(root)
    except ValueError:
        return False


def _python(value: Any, what: str, depth: int = 0, raw_objects: bool = False) -> Any:
    """A Lua value as plain Python data: arrays (keys 1..n) as lists, other tables as dicts; Lua
    functions, threads and (unless ``raw_objects``) Python objects are refused."""
    kind = lupa.lua_type(value)
    if kind == "table":
        if depth >= MAX_DEPTH:
            raise SpecError(f"{what}: tables nested more than {MAX_DEPTH} deep")
        entries = as_mapping(value, what)
        for key in entries:
            if isinstance(key, bool) or not isinstance(key, (str, int, float)):
                raise SpecError(f"{what}: a table key is {_shown(key)}; keys are names or numbers")
        if set(entries) == set(range(1, len(entries) + 1)):
            return [_python(entries[i], what, depth + 1, raw_objects) for i in range(1, len(entries) + 1)]
        return {k: _python(v, what, depth + 1, raw_objects) for k, v in entries.items()}
    if kind is not None:
        raise SpecError(f"{what}: a Lua {kind} is not a value (give numbers, strings, booleans and tables)")
    if value is None or isinstance(value, (bool, int, float, str)) or raw_objects:
        return value
    raise SpecError(f"{what}: {lua_type(value)} is not a value here (give numbers, strings, booleans and tables)")


__all__ = ["CrospiLibrary"]
