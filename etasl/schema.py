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
message follows the place, and a message that starts with a field's name (``"skill = 'Home': ..."``)
is placed at that field. msgspec was chosen over pydantic by its import and load time
(benchmarks/schema_load.py).
"""

from __future__ import annotations

import difflib
import re
import types
import typing
from typing import Any, TypeVar

import msgspec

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
    except UnicodeEncodeError:  # a lone surrogate, as a JSON "\udc80" escape gives
        path, text = _surrogate(data)
        raise error(f"{_place(where, sep, path)}: the string {text!r} is not valid Unicode (a lone surrogate)") \
            from None


def _surrogate(data: Any, path: str = "") -> tuple[str, str]:
    """The path (as messages write it) of the first string in ``data``, a key or a value, that is not
    valid Unicode, and that string ("" when there is none)."""
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, value in items:
        inner = path + (f".{key}" if isinstance(key, str) else f"[{key}]")
        if isinstance(key, str) and not _is_unicode(key):
            return path, key
        if isinstance(value, str) and not _is_unicode(value):
            return inner, value
        found = _surrogate(value, inner)
        if found[1]:
            return found
    return path, ""


def _is_unicode(text: str) -> bool:
    try:
        text.encode()
    except UnicodeEncodeError:
        return False
    return True


def message(text: str, data: Any, shape: Any, where: str = "", sep: str = ".") -> str:
    """A msgspec validation message in the project's words (see the module's docstring)."""
    match = _AT.match(text)
    assert match is not None
    problem = match["text"]
    value, hint, path = _walk(data, shape, [name or index for name, index in _SEGMENT.findall(match["path"] or "")])
    place = _place(where, sep, path)
    field = re.fullmatch(r"Object (missing required|contains unknown) field `(.*)`", problem)
    if field:
        names = list(getattr(hint, "__struct_fields__", ()))
        missing = field[1] == "missing required"
        close = [] if missing else difflib.get_close_matches(field[2], names, n=1)
        hint_text = f"did you mean {close[0]!r}? " if close else ""
        return (f"{place}: {'missing' if missing else 'unknown'} field {field[2]!r}; {hint_text}valid fields: "
                f"{', '.join(names)}")
    shown = f"{place} = {_shown(value)}" if path and value is not _ABSENT else place
    base, bounds = _annotated(hint)
    if problem.startswith("Invalid enum value") and typing.get_origin(base) is typing.Literal:
        return f"{shown}; valid: {', '.join(str(v) for v in typing.get_args(base))}"
    expected = re.fullmatch(r"Expected `([^`]*)`(.*?)(?:, got `[^`]*`)?", problem)
    if expected:
        kinds = [t.strip() for t in expected[1].split("|")]
        words = [_WORDS.get(t, t) for t in kinds if not (t == "int" and "float" in kinds)]  # a number covers both
        words_text = words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"
        low, high = bounds.get("ge"), bounds.get("le")
        if expected[2].strip() and low is not None and high is not None:
            return f"{shown}: valid {low:g} .. {high:g}"
        bound = re.sub(r"(\d+)\.0\b", r"\1", expected[2].strip())  # '>= 1.0' as '>= 1'
        return f"{shown}: expected {words_text}{' ' + bound if bound else ''}"
    first = re.match(r"[A-Za-z_]\w*", problem)
    if first and first[0] in getattr(hint, "__struct_fields__", ()):  # a __post_init__ check that names its field
        return _place(where, sep, f"{path}.{problem}")
    return f"{place}: {problem}"


class _Absent:
    pass


_ABSENT = _Absent()


def _place(where: str, sep: str, path: str) -> str:
    if not path:
        return where or "the document"
    if not where:
        return path.lstrip(".")
    return f"{where}{path}" if path.startswith("[") else f"{where}{sep}{path.lstrip('.')}"


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _walk(data: Any, hint: Any, segments: list[str]) -> tuple[Any, Any, str]:
    """The value and the declared type at msgspec's path, and the path as written in messages. A key
    msgspec does not name (``[...]``) is the first key whose value does not fit."""
    path = ""
    for segment in segments:
        hint = _member(hint, data)
        base, _ = _annotated(hint)
        if isinstance(base, type) and issubclass(base, msgspec.Struct):
            hint = typing.get_type_hints(base, include_extras=True).get(segment)
            data = data.get(segment, _ABSENT) if isinstance(data, dict) else _ABSENT
            path += f".{segment}"
        elif typing.get_origin(base) is dict and isinstance(data, dict):
            hint = typing.get_args(base)[1] if typing.get_args(base) else Any
            key = next((k for k, v in data.items() if not _fits(v, hint)), None)
            if key is None:
                return _ABSENT, hint, path + "[...]"
            data = data[key]
            path += f".{key}" if key.isidentifier() else f"[{key!r}]"
        elif segment.isdigit() and isinstance(data, list) and int(segment) < len(data):
            args = typing.get_args(base)
            hint = args[0] if args else Any
            data = data[int(segment)]
            path += f"[{segment}]"
        else:
            return _ABSENT, None, path + (f".{segment}" if not segment.isdigit() else f"[{segment}]")
    return data, _member(hint, data), path


def _fits(value: Any, hint: Any) -> bool:
    try:
        msgspec.convert(value, hint, strict=True)
        return True
    except (msgspec.ValidationError, TypeError):
        return False


def _annotated(hint: Any) -> tuple[Any, dict[str, Any]]:
    """The type without Annotated, and the bounds of its msgspec.Meta."""
    if typing.get_origin(hint) is typing.Annotated:
        base, *extras = typing.get_args(hint)
        metas = [m for m in extras if isinstance(m, msgspec.Meta)]
        return base, {k: getattr(m, k) for m in metas for k in ("ge", "le") if getattr(m, k) is not None}
    return hint, {}


def _member(hint: Any, data: Any) -> Any:
    """The member of a union (``A | B | None``) that the data is an instance of, as JSON: an object is
    a Struct or a dict, an array a list."""
    if typing.get_origin(hint) not in (typing.Union, types.UnionType):
        return hint
    members = [m for m in typing.get_args(hint) if m is not type(None)]
    for member in members:
        base, _ = _annotated(member)
        origin = typing.get_origin(base) or base
        is_struct = isinstance(origin, type) and issubclass(origin, msgspec.Struct)
        if isinstance(data, dict) and (origin is dict or is_struct):
            return member
        if isinstance(data, list) and origin in (list, tuple):
            return member
    return members[0] if len(members) == 1 else hint
