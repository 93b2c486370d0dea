"""JSON data checked against declared shapes (msgspec Structs): settings, model files, spec documents.

``convert(data, Shape, where)`` returns the data as a ``Shape`` (a ``msgspec.Struct``; its fields'
types, ``Annotated[..., msgspec.Meta(ge=..., le=..., max_length=...)]`` bounds and ``Literal``
choices say what is valid) or raises an error whose message names the place, the field and what
is wrong, the same way for every file::

    settings.driver: unknown field 'kidn'; did you mean 'kind'? valid fields: kind, state_key, ...
    settings.rate = 5000: valid 0.1 .. 1000
    m: dof = 0: expected an integer >= 1
    m: method = 'spline'; valid: cubic, linear
    variables[1]: missing field 'vartype'; valid fields: name, vartype, initial, weight

A ``__post_init__`` of a Struct that raises ``ValueError("...")`` adds a check of its own; its
message follows the place. msgspec was chosen over pydantic by its import and load time
(benchmarks/schema_load.py).
"""

from __future__ import annotations

import difflib
import re
import typing
from typing import Any, TypeVar

import msgspec
from msgspec import inspect as mi

from .errors import SpecError

T = TypeVar("T")

_AT = re.compile(r"^(?P<text>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.DOTALL)
_SEGMENT = re.compile(r"\.([A-Za-z_][\w-]*)|\[(\d+|\.\.\.)\]")
_WORDS = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false", "array": "an array",
          "object": "an object", "null": "null", "bytes": "bytes"}


def convert(data: Any, shape: type[T], where: str = "", error: type[Exception] = SpecError, sep: str = ".") -> T:
    """``data`` (parsed JSON) as a ``shape``; a problem is an ``error`` at ``where`` (the place of ``data``;
    ``sep`` joins it to a field's path: "." for a place in a file, ": " after a file name)."""
    try:
        return msgspec.convert(data, shape, strict=True)
    except msgspec.ValidationError as failure:
        raise error(message(str(failure), data, shape, where, sep)) from None


def message(text: str, data: Any, shape: Any, where: str = "", sep: str = ".") -> str:
    """A msgspec validation message in the project's words (see the module's docstring)."""
    match = _AT.match(text)
    assert match is not None
    problem, path = match["text"], (match["path"] or "")
    segments = [name or index for name, index in _SEGMENT.findall(path)]
    place = _place(where, sep, path.lstrip("."))
    value, kind = _value(data, segments), _type_at(mi.type_info(shape), segments)
    field = re.fullmatch(r"Object (missing required|contains unknown) field `(.*)`", problem)
    if field:
        names = [f.name for f in getattr(kind, "fields", ())]
        missing = field[1] == "missing required"
        close = [] if missing else difflib.get_close_matches(field[2], names, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        return (f"{place}: {'missing' if missing else 'unknown'} field {field[2]!r}; {hint}valid fields: "
                f"{', '.join(names)}")
    shown = f"{place} = {_shown(value)}" if segments and value is not _ABSENT else place
    if problem.startswith("Invalid enum value") and isinstance(kind, mi.LiteralType):
        choices = _declared(_type_at(mi.type_info(shape), segments[:-1]), segments[-1:], kind.values)
        return f"{shown}; valid: {', '.join(str(v) for v in choices)}"
    expected = re.fullmatch(r"Expected `([^`]*)`(.*?)(?:, got `[^`]*`)?", problem)
    if expected:
        words = " or ".join(_WORDS.get(t.strip(), t.strip()) for t in expected[1].split("|"))
        low, high = getattr(kind, "ge", None), getattr(kind, "le", None)
        if expected[2].strip() and low is not None and high is not None:
            return f"{shown}: valid {low:g} .. {high:g}"
        bound = _number_text(expected[2].strip())
        return f"{shown}: expected {words}{' ' + bound if bound else ''}"
    return f"{place}: {problem}"


class _Absent:
    pass


_ABSENT = _Absent()


def _place(where: str, sep: str, path: str) -> str:
    if not path:
        return where or "the document"
    if not where:
        return path
    return f"{where}{'' if path.startswith('[') else sep}{path}"


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number_text(bound: str) -> str:
    """'>= 1.0' as '>= 1' (msgspec writes float bounds of integers with .0)."""
    return re.sub(r"(\d+)\.0\b", r"\1", bound)


def _value(data: Any, segments: list[str]) -> Any:
    for segment in segments:
        if segment == "...":
            return _ABSENT
        if isinstance(data, dict) and segment in data:
            data = data[segment]
        elif isinstance(data, list) and segment.isdigit() and int(segment) < len(data):
            data = data[int(segment)]
        else:
            return _ABSENT
    return data


def _type_at(kind: Any, segments: list[str]) -> Any:
    """The type information at a path (the Struct's type for an object, a member of a union that fits)."""
    for segment in segments:
        kind = _structured(kind, segment)
        if isinstance(kind, (mi.StructType, mi.DataclassType)):
            kind = next((f.type for f in kind.fields if f.name == segment), None)
        elif isinstance(kind, (mi.ListType, mi.TupleType, mi.VarTupleType, mi.SetType, mi.FrozenSetType)):
            kind = getattr(kind, "item_type", None)
        elif isinstance(kind, mi.DictType):
            kind = kind.value_type
        else:
            return None
    return _structured(kind, None)


def _declared(parent: Any, field: list[str], values: tuple) -> tuple:
    """A Literal's choices in the order the Struct declares them (msgspec sorts them)."""
    if not isinstance(parent, (mi.StructType, mi.DataclassType)) or not field:
        return values
    hint = typing.get_type_hints(parent.cls).get(field[0])
    declared = [a for a in typing.get_args(hint) if a in values]
    return tuple(declared) if len(declared) == len(values) else values


def _structured(kind: Any, segment: str | None) -> Any:
    """A union's member that has fields (or items, for an index), else the type itself."""
    if isinstance(kind, mi.UnionType):
        for member in kind.types:
            if isinstance(member, (mi.StructType, mi.DataclassType)) and (segment is None or not segment.isdigit()):
                return member
            if isinstance(member, (mi.ListType, mi.DictType)) and segment is not None:
                return member
        return next((m for m in kind.types if not isinstance(m, mi.NoneType)), kind)
    return kind
