"""The Python half of the Lua bridge: the functions ``_bridge.lua`` calls, and how results go back.

Every function here receives unwrapped arguments (Python objects, Lua numbers, strings, tables) and
returns its result as (value, tag) pairs (see ``export``), so that Lua wraps Python objects in the
metatable of their tag. Errors are raised as ``SpecError``; the loader adds the spec file and line.

Lua functions, coroutines and tables with a metatable stay in Lua (``plain``): the core could keep
one and later run its metamethods (a ``__tostring`` in a message) where no limit holds. After each
call that can declare something, ``check_size`` refuses a spec beyond ``fields.MAX_DECLARED``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Callable, Mapping

import lupa.lua54 as lupa
import numpy as np

import etasl.expr as ex
import etasl.geometric as geometric

from .. import plugins
from ..errors import SpecError
from ..expr import EXPRESSION_TYPES, Expr
from ..expr.types import binary, negate
from ..motionprofile import MotionProfileTrapezoidal
from ..robot import UrdfExpr
from ..robot_definitions import PR2_START, BimanualRobot
from . import api, fields
from .fields import suggestion
from .sandbox import Sandbox
from .values import NamedValues, lua_type, lua_type_names, table_entries

ARITHMETIC_TAGS = tuple(EXPRESSION_TYPES)

#: Functions a spec can call as globals (the expression library of register_kdl), by Lua name.
EXPRESSION_FUNCTIONS: dict[str, Callable[..., Any]] = {name: getattr(ex, name) for name in ex.FUNCTION_NAMES}


#: What a library function raises when a spec calls it with arguments of the wrong kinds (a string where
#: a number goes, a number where an expression goes): the spec gets a SpecError naming the function.
WRONG_CALL = (TypeError, ValueError, NotImplementedError, IndexError, AttributeError, KeyError)


def _python_callable_error(name: str, error: Exception) -> SpecError:
    """A Python error of a wrong call as a SpecError; SpecErrors (ExpressionTypeErrors too) pass unchanged."""
    if isinstance(error, SpecError):
        return error
    text = str(error)
    text = text[text.find("()") + 3:] if "()" in text else text
    return SpecError(f"{name}(): wrong arguments: {lua_type_names(text)}")


class Bridge:
    """The Python functions behind the Lua globals, methods and metatables of one sandbox."""

    def __init__(self, sandbox: Sandbox, module_finder: Callable[[str], tuple[str, str, bool]],
                 resolve_file: Callable[[str], str], resolve_param: Callable[[str], tuple[str, str]],
                 resolve_data_file: Callable[[str], str], check_size: Callable[[], None] = lambda: None):
        self.sandbox = sandbox
        self.check_size = check_size
        self.find_module = module_finder
        self.resolve_data_file = resolve_data_file
        self.methods: dict[str, dict[str, Callable[..., Any]]] = {
            tag: {**api.COMMON, **methods} for tag, methods in api.EXPRESSION_METHODS.items()
        }
        self.methods["Context"] = dict(api.CONTEXT_METHODS)
        self.methods["UrdfExpr"] = api.urdf_methods(resolve_file, resolve_param)
        self.methods["MotionProfile"] = dict(api.MOTION_PROFILE_METHODS)
        self.methods["LinkPair"] = {}
        self.methods["NamedValues"] = {}
        self.fields = {"Context": api.CONTEXT_FIELDS, "UrdfExpr": api.URDF_FIELDS}
        self.read_only = set(api.READ_ONLY_TAGS)
        self.plugin_types: dict[str, str] = {}  # "module.Class" of a plug-in library's objects -> tag
        for library in plugin_libraries().values():
            if isinstance(library, LuaLibrary):
                self._add_library(library)
        self.wrap: Callable[[Any, str], Any] | None = None  # B.wrap, set once _bridge.lua has run

    def _add_library(self, library: "LuaLibrary") -> None:
        """A plug-in library's object kinds and table constructors (its functions come as lua_functions)."""
        for tag, kind in library.tags.items():
            self.methods[tag] = dict(kind.methods)
            self.fields[tag] = tuple(kind.fields)
            self.plugin_types[kind.type_name] = tag
            if kind.read_only:
                self.read_only.add(tag)
        for name, constructor in library.constructors.items():
            fields.CONSTRUCTORS.setdefault(name, constructor)

    # --- the table _bridge.lua receives ---------------------------------------------------------
    def lua_table(self) -> Any:
        sb = self.sandbox
        tags = {tag: sb.table(methods=sb.table(*methods), fields=sb.table(*self.fields.get(tag, ())),
                              arithmetic=tag in ARITHMETIC_TAGS, mapping=tag == "NamedValues")
                for tag, methods in self.methods.items()}
        functions = {name: self._exported(name, fn) for name, fn in self.global_functions().items()}
        return sb.table(
            binary=self.binary, negate=self.negate, method=self.method, no_member=self.no_member,
            getfield=self.getfield, setfield=self.setfield, tostring=self.tostring, same=self.same,
            refuse_operator=self.refuse_operator, construct=self.construct, static=self.static,
            table_call=self.table_call, not_a_table=self.not_a_table, help=self.help,
            unsupported=self.unsupported, find_module=self.find_module,
            keys=lambda mapping: sb.table(*mapping), item=lambda mapping, key: self.export(mapping.get(key)),
            tags=sb.table_from(tags), functions=sb.table_from(functions),
            function_names=sb.table(*EXPRESSION_FUNCTIONS, "getRPY"),
            statics=sb.table_from({kind: sb.table(*names) for kind, names in api.STATICS.items()}),
            unsupported_globals=sb.table(*api.UNSUPPORTED["global"]),
        )

    def global_functions(self) -> dict[str, Callable[..., Any]]:
        functions = dict(EXPRESSION_FUNCTIONS)
        functions["getRPY"] = ex.getRPY
        functions["UrdfExpr"] = _urdf_expr
        functions["create_motionprofile_trapezoidal"] = MotionProfileTrapezoidal
        functions["get_duration"] = MotionProfileTrapezoidal.get_duration
        functions["get_output_profile"] = MotionProfileTrapezoidal.get_output_profile
        for name in geometric.FUNCTION_NAMES:
            functions[f"geometric.{name}"] = getattr(geometric, name)
        for name in geometric.geometric3.FUNCTION_NAMES:
            functions[f"geometric3.{name}"] = getattr(geometric.geometric3, name)
        functions["desired_joint_positions"] = _desired_joint_positions
        functions["rospack_find"] = rospack_find_robot
        functions["deriv"] = _deriv
        functions["link_distance"] = _link_distance
        functions["robot_definitions.PR2_START"] = lambda: NamedValues(PR2_START)
        functions.update(_extension_functions())
        return functions

    def _exported(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any) -> tuple:
            self.plain(f"{name}()", args)
            try:
                result = fn(*args)
            except WRONG_CALL as error:
                raise _python_callable_error(name, error) from None
            self.check_size()
            return self.export(result)

        return call

    def plain(self, where: str, values: Any, names: Any = None) -> None:
        """Refuses Lua functions, coroutines and tables with a metatable among ``values``."""
        for i, value in enumerate(values):
            kind = lupa.lua_type(value)
            if kind in ("function", "thread") or (kind == "table" and self.sandbox.api.has_metatable(value)):
                what = f"field '{names[i]}'" if names is not None else f"argument {i + 1}"
                shown = "a table with a metatable" if kind == "table" else f"a Lua {kind}"
                raise SpecError(f"{where}: {what} is {shown}; the core takes numbers, strings, expressions "
                                "and plain tables")

    # --- results ----------------------------------------------------------------------------------
    def export(self, value: Any) -> tuple:
        """A result as a flat tuple of (value, tag) pairs; several results give several pairs."""
        if isinstance(value, Expr):
            return value, value.TYPE
        if isinstance(value, tuple):
            return sum((self.export(v) for v in value), ())
        if value is None or isinstance(value, (bool, int, float, str)):
            return value, None
        if isinstance(value, (np.floating, np.integer)):
            return float(value), None
        tag = api.OBJECT_TAGS.get(type(value)) or self.plugin_types.get(_type_name(value))
        if tag is not None:
            return value, tag
        if isinstance(value, BimanualRobot):
            return self.export({**value.frames, "linklist": value.linklist})
        if isinstance(value, dict):
            return self.sandbox.table_from({k: self.wrapped(v) for k, v in value.items()}), None
        if isinstance(value, list):
            return self.sandbox.table(*(self.wrapped(v) for v in value)), None
        raise SpecError(f"internal: cannot give a {type(value).__name__} to Lua")

    def wrapped(self, value: Any) -> Any:
        """One value as Lua sees it (a wrapper table for Python objects)."""
        exported = self.export(value)
        if exported[1] is None:
            return exported[0]
        if self.wrap is None:
            raise SpecError("internal: a Python object for Lua before the bridge is set up")
        return self.wrap(*exported)

    # --- operators ----------------------------------------------------------------------------------
    @staticmethod
    def binary(op: str, a: Any, b: Any) -> tuple:
        result = binary(op, a, b)
        return result, result.TYPE

    @staticmethod
    def negate(a: Any) -> tuple:
        result = negate(a)
        return result, result.TYPE

    @staticmethod
    def refuse_operator(what: str) -> None:
        hints = {"<": "use conditional(a, b, c)", "<=": "use conditional(a, b, c)", "^": "use sqr(e) or e*e",
                 "%": "use fmod(e, d)"}
        hint = hints.get(what, "")
        raise SpecError(f"{what} is not defined for expressions" + (f"; {hint}" if hint else ""))

    @staticmethod
    def tostring(obj: Any) -> str:
        if isinstance(obj, (UrdfExpr, MotionProfileTrapezoidal)):
            return f"{type(obj).__name__} object"
        return str(obj) if not isinstance(obj, Expr) else repr(obj)

    @staticmethod
    def same(a: Any, b: Any) -> bool:
        return a is b

    # --- methods and fields -----------------------------------------------------------------------
    def method(self, tag: str, name: str, obj: Any, *args: Any) -> tuple:
        fn = self.methods[tag][name]
        self.plain(f"{tag}:{name}()", args)
        try:
            result = fn(obj, *args)
        except WRONG_CALL as error:
            raise _python_callable_error(f"{tag}:{name}", error) from None
        self.check_size()
        return self.export(result)

    def no_member(self, tag: str, key: Any, setting: bool) -> None:
        kind = "expression" if tag in ARITHMETIC_TAGS else tag
        reason = api.UNSUPPORTED.get(kind, {}).get(key) if isinstance(key, str) else None
        if reason:
            raise SpecError(f"{tag}:{key} is part of the original eTaSL but not supported by etasl yet ({reason})")
        known = sorted(self.methods.get(tag, {})) + list(self.fields.get(tag, ()))
        hint = suggestion(key, known) if isinstance(key, str) else ""
        what = "set the field" if setting else "no field or method"
        prefix = f"a {tag} has {what}" if not setting else f"cannot {what}"
        raise SpecError(f"{prefix} {key!r}{hint}" + (f"\n  available: {', '.join(known)}" if known else ""))

    def getfield(self, tag: str, obj: Any, name: str) -> tuple:
        value = getattr(obj, name)
        return self.export(list(value) if isinstance(value, tuple) else value)  # a tuple would be several results

    def setfield(self, tag: str, obj: Any, name: str, value: Any) -> None:
        if tag in self.read_only:  # _bridge.lua calls this for known fields only
            raise SpecError(f"{tag}.{name} is read-only")
        current = getattr(obj, name)
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise SpecError(f"{tag}.{name} must be true or false, got {lua_type(value)}")
        elif isinstance(current, (int, float)) and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise SpecError(f"{tag}.{name} must be a number, got {lua_type(value)}")
        elif isinstance(current, str) and not isinstance(value, str):
            raise SpecError(f"{tag}.{name} must be a string, got {lua_type(value)}")
        setattr(obj, name, value)

    # --- value types ------------------------------------------------------------------------------
    def construct(self, kind: str, *args: Any) -> tuple:
        self.plain(kind, args)
        try:
            return self.export(api.CONSTRUCTORS[kind](*args))
        except WRONG_CALL as error:
            raise _python_callable_error(kind, error) from None

    def static(self, kind: str, name: str, *args: Any) -> tuple:
        self.plain(f"{kind}.{name}", args)
        try:
            return self.export(api.STATICS[kind][name](*args))
        except WRONG_CALL as error:
            raise _python_callable_error(f"{kind}.{name}", error) from None

    # --- table constructors -------------------------------------------------------------------------
    def table_call(self, kind: str, table: Any) -> tuple:
        result = fields.call(kind, table_entries(table, kind), self.resolve_data_file, self.plain)
        self.check_size()
        return self.export(result)

    @staticmethod
    def not_a_table(kind: str, value: Any) -> None:
        raise SpecError(f"{kind} expects a table of named fields: {kind}{{ context = ctx, ... }}, "
                        f"got {lua_type(value)}\n{fields.CONSTRUCTORS[kind].help}")

    @staticmethod
    def help(kind: str) -> str:
        return fields.CONSTRUCTORS[kind].help.strip()

    @staticmethod
    def unsupported(kind: str, name: str) -> None:
        reason = api.UNSUPPORTED.get(kind, {}).get(name, name)
        raise SpecError(f"{name} is part of the original eTaSL but not supported by etasl yet ({reason})")


#: Entry points by which installed packages add the Python side of their Lua libraries (e.g. the
#: estimators' ``require("estimcontext")``), named ``library.function``; loaded on first call, so the
#: core names no package that extends it.
EXTENSION_GROUP = "etasl.lua_functions"


#: Entry points by which installed packages add whole Lua libraries (``require("pbd")``): the entry's
#: name is the library's, its value a LuaLibrary. They are loaded when a Lua session starts, so a
#: library declares names (its Lua text, object kinds, table constructors) and imports its
#: implementation only when a spec uses it.
LIBRARY_GROUP = "etasl.lua_libraries"


@dataclass(frozen=True)
class ObjectTag:
    """A kind of Python object a plug-in library gives to Lua: its class (``module.QualName``, so that
    the core need not import it), its methods (name -> f(obj, *args)) and the fields Lua may read."""

    type_name: str
    methods: Mapping[str, Callable[..., Any]] = field(default_factory=dict)
    fields: tuple[str, ...] = ()
    read_only: bool = True


@dataclass(frozen=True)
class LuaLibrary:
    """A Lua library of a package outside the core: its Lua source (run like a shipped library, with
    the bridge table as ``...``), the globals it defines (the hint when a spec forgot to require it),
    its object kinds by tag, and its table constructors (fields.TableConstructor) by name."""

    source: str
    globals: tuple[str, ...] = ()
    tags: Mapping[str, ObjectTag] = field(default_factory=dict)
    constructors: Mapping[str, Any] = field(default_factory=dict)


@functools.lru_cache(maxsize=1)
def plugin_libraries() -> dict[str, "LuaLibrary | str"]:
    """The installed plug-in libraries by name; one that cannot be loaded is the message why."""
    found: dict[str, LuaLibrary | str] = {}
    for entry in plugins.entry_points(LIBRARY_GROUP):
        try:
            library = entry.load()
        except Exception as error:  # a broken package must not take the other libraries with it
            found[entry.name] = f"{entry.value} cannot be loaded: {type(error).__name__}: {error}"
            continue
        found[entry.name] = library if isinstance(library, LuaLibrary) else f"{entry.value} is not a LuaLibrary"
    return found


def _type_name(value: Any) -> str:
    return f"{type(value).__module__}.{type(value).__qualname__}"


def _extension_functions() -> dict[str, Callable[..., Any]]:
    def lazy(entry: metadata.EntryPoint) -> Callable[..., Any]:
        def run(*args: Any) -> Any:
            return entry.load()(*args)

        return run

    return {entry.name: lazy(entry) for entry in plugins.entry_points(EXTENSION_GROUP)}


def _urdf_expr(dt: float | None = None, K_limits: float | None = None, velocity_scale: float | None = None) -> UrdfExpr:
    if (K_limits is None) != (velocity_scale is None):
        raise SpecError("UrdfExpr(dt, K_limits, velocity_scale): give both K_limits and velocity_scale, or neither")
    if K_limits is None or velocity_scale is None:
        return UrdfExpr(dt)
    return UrdfExpr(dt, K_limits, velocity_scale)


def _desired_joint_positions(ctx: Any, name: str, namedvalues: Any, K: Any = None, weight: Any = None) -> None:
    from ..tasklib import desired_joint_positions
    from .values import as_mapping

    values = as_mapping(namedvalues, "desired_joint_positions: namedvalues")
    if len(values) > fields.MAX_DECLARED["constraint rows"]:
        raise SpecError(f"desired_joint_positions: {len(values):,} joints; a Lua spec may declare at most "
                        f"{fields.MAX_DECLARED['constraint rows']:,} constraint rows")
    desired_joint_positions(ctx, name, values, K=4.0 if K is None else K, weight=1.0 if weight is None else weight)


def _link_distance(pair: Any) -> Expr:
    from ..tasklib import LinkPair, link_distance

    if not isinstance(pair, LinkPair):
        raise SpecError(f"link_distance(pair): pair must be an entry of a robot's linklist, got {lua_type(pair)}")
    return link_distance(pair)


def _deriv(ctx: Any, e: Any, varname: Any) -> Expr:
    if not isinstance(e, Expr):
        raise SpecError(f"deriv(e, varname): e must be an expression, got {lua_type(e)}")
    if not isinstance(varname, str):
        raise SpecError(f"deriv(e, varname): varname must be a variable name, got {lua_type(varname)}")
    return ctx.deriv(e, varname)


def rospack_find_robot(package: str) -> str:
    """The folder of a ``*_description`` package of example-robot-data (there is no ROS here; the
    packages a run declares come first, etasl.lua.crospi_lib.CrospiLibrary.rospack_find)."""
    from ..robot import robots_directory

    if not isinstance(package, str):
        raise SpecError(f"rospack_find expects a package name, got {lua_type(package)}")
    folder = robots_directory() / package
    if not package or "/" in package or package.startswith(".") or not folder.is_dir():
        known = sorted(p.name for p in robots_directory().iterdir() if p.is_dir())
        raise SpecError(f"rospack_find({package!r}): no such package; the robot packages here are: {', '.join(known)}")
    return str(folder)
