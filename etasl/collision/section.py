"""The collision pairs of a context in spec documents: the section ``extensions.collision``.

A document cannot hold the Python object that refreshes the witness points each tick, so it holds
what that object is made of; reading it makes the object again. The distance expressions
themselves are ordinary expressions of the document's graph (of the pairs' input channels, which
are in ``inputs``). Each pair::

    {"name": "collision1",
     "frame1": {"type": "Frame", "nodes": [...]}, "shape1": {"kind": "CylinderZ", "args": [0.02, 0.02, 0.05]},
     "radius1": 0.0, "margin1": 0.01,
     "frame2": {...}, "shape2": {"kind": "Convex", "vertices": [[x, y, z], ...]}, "radius2": 0.0, "margin2": 0.01}

A shape is its constructor's name and arguments (``MultiSphere``: centers and radii; a convex hull,
e.g. of a ConvexObject file: its vertices), rebuilt through the same constructor and its checks.
"""

from __future__ import annotations

from typing import Annotated, Any, Callable

import msgspec

from ..context import Context
from ..document import DocumentSection, Shape
from ..errors import SerializationError, SpecError
from ..expr import Expr, Frame
from ..schema import convert
from .pairs import attach_pair, collision_pairs
from .shapes import shape_from_data


class _Pair(Shape):
    """A pair: the frames are references, the shapes are read by shape_from_data, the numbers by attach_pair."""

    name: Annotated[str, msgspec.Meta(min_length=1)]
    frame1: Any
    shape1: Any
    radius1: Any
    margin1: Any
    frame2: Any
    shape2: Any
    radius2: Any
    margin2: Any


def expressions(ctx: Context) -> list[Expr]:
    return [frame for pair in collision_pairs(ctx) for frame in (pair.frame1, pair.frame2)]


def write(ctx: Context, ref: Callable[[Expr], dict]) -> list[dict[str, Any]] | None:
    pairs = collision_pairs(ctx)
    if not pairs:
        return None
    return [{"name": p.name, "frame1": ref(p.frame1), "shape1": p.shape1.data(), "radius1": p.radius1,
             "margin1": p.margin1, "frame2": ref(p.frame2), "shape2": p.shape2.data(), "radius2": p.radius2,
             "margin2": p.margin2} for p in pairs]


def read(data: Any, ctx: Context, expr: Callable[..., Expr], path: str) -> None:
    for k, p in enumerate(convert(data, list[_Pair], path, SerializationError)):
        where = f"{path}[{k}]"
        frame1 = expr(p.frame1, f"{where}.frame1", Frame)
        frame2 = expr(p.frame2, f"{where}.frame2", Frame)
        shape1 = shape_from_data(p.shape1, f"{where}.shape1")
        shape2 = shape_from_data(p.shape2, f"{where}.shape2")
        try:
            attach_pair(ctx, p.name, frame1, shape1, p.radius1, p.margin1, frame2, shape2, p.radius2, p.margin2)
        except SpecError as error:
            raise SpecError(f"{where}: {error}") from None


SECTION = DocumentSection(expressions=expressions, write=write, read=read)
