"""The CAD-style constraint generators of the original ``geometric3`` module.

Each generator is called with named fields, as in Lua ``Coincident_line_line{ context = ctx, ... }``,
and adds one or two Constraint{} rows on the point/direction distances and angles of
``etasl.geometric`` (its ``geometric3`` functions). Lines are (point, direction), planes (point,
normal), cylinders (a point and the direction of the axis, radius ``r``), spheres (``center``, ``r``);
directions and normals should be unit vectors, as for those functions.

Fields common to all: ``context``, ``name`` [``<generator in lower case>_<n>``], ``K`` [4],
``weight`` [1], ``priority`` [2]. The rows (target 0 unless given):

=========================== =========================================================================
generator                   rows: expression (target), gain
=========================== =========================================================================
Coincident_point_point      distance_point_point(point_a, point_b), K
Coincident_point_line       distance_point_line(point_a, point_b, dir_b), K
Coincident_point_plane      distance_point_plane(point_a, point_b, dir_b), K
Coincident_line_line        ``<name>_angle_line_line``: angle_line_line(dir_a, dir_b), 1.5 K;
                            ``<name>_distance_line_line``: distance_line_line(point_a, dir_a, point_b, dir_b), K
Concentric                  the rows of Coincident_line_line (default name ``concentric_<n>``)
Coincident_line_plane       ``<name>_angle_line_plane``: angle_line_plane(dir_a, dir_b), 1.5 K;
                            ``<name>_distance_line_plane``: distance_line_plane(point_a, dir_a, point_b, dir_b), K
Coincident_plane_plane      ``<name>_angle_plane_plane``: angle_plane_plane(dir_a, dir_b), 1.5 K;
                            ``<name>_distance_plane_plane``: distance_plane_plane(point_a, dir_a, point_b, dir_b), K
Perpendicular_line_line     abs(angle_line_line(dir_a, dir_b)) (pi/2), K
Perpendicular_line_plane    abs(angle_line_plane(dir_a, dir_b)) (pi/2), K
Perpendicular_plane_plane   abs(angle_plane_plane(dir_a, dir_b)) (pi/2), K
Parallel_line_line          angle_line_line(dir_a, dir_b), K
Parallel_line_plane         angle_line_plane(dir_a, dir_b), K
Parallel_plane_plane        angle_plane_plane(dir_a, dir_b), K
Tangent_line_cylinder       distance_line_line(point_a, dir_a, point_b, dir_b) (r), K
Tangent_plane_cylinder      distance_line_plane(point_b, dir_b, point_a, dir_a) (r), K
Tangent_line_sphere         distance_point_line(center, point_a, dir_a) (r), K
Tangent_plane_sphere        distance_point_plane(center, point_a, dir_a) (r), K
=========================== =========================================================================

``Coincident_line_point`` and ``Coincident_plane_point`` are Coincident_point_line and
Coincident_point_plane with the line (plane) on either side: the side whose direction is given
(``dir_b``: point a on line b; ``dir_a``: line a through point b).

The distance of a line to a plane, and of two planes, is 0 unless they are parallel (within
``geometric.PARALLEL_TOLERANCE``): the distance row of Coincident_line_plane and
Coincident_plane_plane acts once its angle row has made them parallel, and Tangent_plane_cylinder
acts only on an axis that is parallel to the plane.
"""

from __future__ import annotations

import difflib
import inspect
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping

from . import expr as ex
from . import geometric as geo
from .errors import SpecError
from .expr import Double, Expr, Vector

if TYPE_CHECKING:
    from .context import Context

DEFAULT_K = 4.0
DEFAULT_WEIGHT = 1.0
DEFAULT_PRIORITY = 2
#: The gain of the angle row of the two-row Coincident generators and Concentric, relative to K.
ANGLE_GAIN = 1.5
COMMON_FIELDS = ("context", "name", "K", "weight", "priority")


@dataclass(frozen=True)
class Row:
    """One Constraint{} a generator adds: its name suffix, expression, target and gain (times K)."""

    suffix: str
    expr: Double
    target: Double | float = 0.0
    gain: float = 1.0


@dataclass(frozen=True)
class Generator:
    """A generator: its geometry fields (name -> what it is), its rows and its default name prefix.

    ``either_side`` ("line" or "plane", for the names with the sides swapped): the geometry is point a
    and the line/plane b (``dir_b`` given) or the line/plane a and point b (``dir_a`` given).
    """

    name: str
    geometry: tuple[tuple[str, str], ...]
    rows: Callable[[Mapping[str, Any]], list[Row]]
    prefix: str
    either_side: str | None = None

    @property
    def fields(self) -> tuple[str, ...]:
        return COMMON_FIELDS + tuple(field for field, _ in self.geometry)

    def what(self, field: str) -> str:
        return dict(self.geometry).get(field, field)

    @property
    def help(self) -> str:
        geometry = ", ".join(f"{field} = {what}" for field, what in self.geometry)
        return (f"  {self.name}{{ context = ctx, name = '...' [{self.prefix}_<n>], K = number or expression [4], "
                f"weight [1], priority = 0|1|2 [2], {geometry} }}")


def _point_line(g):
    return [Row("", geo.distance_point_line(g["point_a"], g["point_b"], g["dir_b"]))]


def _point_plane(g):
    return [Row("", geo.distance_point_plane(g["point_a"], g["point_b"], g["dir_b"]))]


def _line_line(g):
    return [Row("_angle_line_line", geo.angle_line_line(g["dir_a"], g["dir_b"]), gain=ANGLE_GAIN),
            Row("_distance_line_line", geo.distance_line_line3(g["point_a"], g["dir_a"], g["point_b"], g["dir_b"]))]


def _chosen_side(generator: Generator, label: str, g: Mapping[str, Any]) -> str:
    """The direction field given to a generator with ``either_side``; refuses both and neither."""
    kind = generator.either_side
    if (g.get("dir_a") is None) == (g.get("dir_b") is None):
        raise SpecError(f"{label}: give the {kind} by one direction field: dir_b (point_a on the {kind} through "
                        f"point_b) or dir_a (the {kind} through point_a contains point_b), got "
                        f"{'both' if g.get('dir_a') is not None else 'neither'}")
    return "dir_a" if g.get("dir_a") is not None else "dir_b"


_POINT_A, _POINT_B = ("point_a", "point a (Vector)"), ("point_b", "point b (Vector)")
_LINE_A = (("point_a", "a point on line a (Vector)"), ("dir_a", "the direction of line a (Vector)"))
_LINE_B = (("point_b", "a point on line b (Vector)"), ("dir_b", "the direction of line b (Vector)"))
_PLANE_A = (("point_a", "a point on plane a (Vector)"), ("dir_a", "the normal of plane a (Vector)"))
_PLANE_B = (("point_b", "a point on plane b (Vector)"), ("dir_b", "the normal of plane b (Vector)"))
_CYLINDER_B = (("point_b", "a point on the axis of the cylinder (Vector)"),
               ("dir_b", "the direction of the axis of the cylinder (Vector)"),
               ("r", "the radius of the cylinder (number >= 0 or Double)"))
_SPHERE = (("center", "the center of the sphere (Vector)"), ("r", "the radius of the sphere (number >= 0 or Double)"))
_DIRECTIONS = {
    "line_line": (("dir_a", "the direction of line a (Vector)"), ("dir_b", "the direction of line b (Vector)")),
    "line_plane": (("dir_a", "the direction of the line (Vector)"), ("dir_b", "the normal of the plane (Vector)")),
    "plane_plane": (("dir_a", "the normal of plane a (Vector)"), ("dir_b", "the normal of plane b (Vector)")),
}
_ANGLES = {"line_line": geo.angle_line_line, "line_plane": geo.angle_line_plane, "plane_plane": geo.angle_plane_plane3}


def _perpendicular(angle: Callable[[Vector, Vector], Double]) -> Callable[[Mapping[str, Any]], list[Row]]:
    return lambda g: [Row("", ex.abs(angle(g["dir_a"], g["dir_b"])), math.pi / 2)]


def _parallel(angle: Callable[[Vector, Vector], Double]) -> Callable[[Mapping[str, Any]], list[Row]]:
    return lambda g: [Row("", angle(g["dir_a"], g["dir_b"]))]


def _generators() -> list[Generator]:
    found = [
        Generator("Coincident_point_point", (_POINT_A, _POINT_B),
                  lambda g: [Row("", geo.distance_point_point(g["point_a"], g["point_b"]))], "coincident_point_point"),
        Generator("Coincident_point_line", (_POINT_A,) + _LINE_B, _point_line, "coincident_point_line"),
        Generator("Coincident_line_point", (_POINT_A, ("dir_a", "the direction of line a (Vector)")) + _LINE_B,
                  _point_line, "coincident_point_line", "line"),
        Generator("Coincident_point_plane", (_POINT_A,) + _PLANE_B, _point_plane, "coincident_point_plane"),
        Generator("Coincident_plane_point", (_POINT_A, ("dir_a", "the normal of plane a (Vector)")) + _PLANE_B,
                  _point_plane, "coincident_point_plane", "plane"),
        Generator("Coincident_line_line", _LINE_A + _LINE_B, _line_line, "coincident_line_line"),
        Generator("Concentric", _LINE_A + _LINE_B, _line_line, "concentric"),
        Generator("Coincident_line_plane", _LINE_A + _PLANE_B, lambda g: [
            Row("_angle_line_plane", geo.angle_line_plane(g["dir_a"], g["dir_b"]), gain=ANGLE_GAIN),
            Row("_distance_line_plane", geo.distance_line_plane(g["point_a"], g["dir_a"], g["point_b"], g["dir_b"]))],
            "coincident_line_plane"),
        Generator("Coincident_plane_plane", _PLANE_A + _PLANE_B, lambda g: [
            Row("_angle_plane_plane", geo.angle_plane_plane3(g["dir_a"], g["dir_b"]), gain=ANGLE_GAIN),
            Row("_distance_plane_plane",
                geo.distance_plane_plane(g["point_a"], g["dir_a"], g["point_b"], g["dir_b"]))],
            "coincident_plane_plane"),
    ]
    for pair, directions in _DIRECTIONS.items():
        found.append(Generator(f"Perpendicular_{pair}", directions, _perpendicular(_ANGLES[pair]),
                               f"perpendicular_{pair}"))
        found.append(Generator(f"Parallel_{pair}", directions, _parallel(_ANGLES[pair]), f"parallel_{pair}"))
    found += [
        Generator("Tangent_line_cylinder", (("point_a", "a point on the line (Vector)"),
                                            ("dir_a", "the direction of the line (Vector)")) + _CYLINDER_B,
                  lambda g: [Row("", geo.distance_line_line3(g["point_a"], g["dir_a"], g["point_b"], g["dir_b"]),
                                 g["r"])], "tangent_line_cylinder"),
        Generator("Tangent_plane_cylinder", (("point_a", "a point on the plane (Vector)"),
                                             ("dir_a", "the normal of the plane (Vector)")) + _CYLINDER_B,
                  lambda g: [Row("", geo.distance_line_plane(g["point_b"], g["dir_b"], g["point_a"], g["dir_a"]),
                                 g["r"])], "tangent_plane_cylinder"),
        Generator("Tangent_line_sphere", (("point_a", "a point on the line (Vector)"),
                                          ("dir_a", "the direction of the line (Vector)")) + _SPHERE,
                  lambda g: [Row("", geo.distance_point_line(g["center"], g["point_a"], g["dir_a"]), g["r"])],
                  "tangent_line_sphere"),
        Generator("Tangent_plane_sphere", (("point_a", "a point on the plane (Vector)"),
                                           ("dir_a", "the normal of the plane (Vector)")) + _SPHERE,
                  lambda g: [Row("", geo.distance_point_plane(g["center"], g["point_a"], g["dir_a"]), g["r"])],
                  "tangent_plane_sphere"),
    ]
    return found


#: The generators by name, in the order of the table above (the Lua globals of ``require("geometric3")``).
GENERATORS: dict[str, Generator] = {g.name: g for g in _generators()}


# --- checking the fields ----------------------------------------------------------------------------


def _kind(value: Any) -> str:
    """The type of a field's value as a spec writer knows it (Lua names for Lua values)."""
    if isinstance(value, Expr):
        return f"a {type(value).__name__} expression"
    if value is None:
        return "nil"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return "a string"
    return type(value).__name__.removeprefix("_Lua").lower()


def _number_or_double(label: str, field: str, value: Any, what: str) -> Double | float:
    """A number >= 0 or a Double expression (a constant one >= 0)."""
    if isinstance(value, Double):
        if value.is_constant() and not float(value.value()) >= 0.0:
            raise SpecError(f"{label}: field '{field}' ({what}) must be >= 0, got the constant {float(value.value())}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
        raise SpecError(f"{label}: field '{field}' ({what}) must be a number >= 0 or a Double expression, "
                        f"got {_kind(value)}")
    return float(value)


def _checked(generator: Generator, fields: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """(label, the fields with defaults) after every check; raises SpecError naming the field."""
    from .context import Context  # the context imports the expression library, as this module does

    name = fields.get("name")
    label = f"{generator.name} '{name}'" if isinstance(name, str) else generator.name
    for key in fields:
        if key not in generator.fields:
            close = difflib.get_close_matches(str(key), generator.fields, n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise SpecError(f"{label}: unknown field '{key}'{hint}\n  valid fields: {', '.join(generator.fields)}")
    if not isinstance(fields.get("context"), Context):
        raise SpecError(f"{label}: field 'context' must be the Context (context = ctx), got {_kind(fields.get('context'))}")
    if name is not None and (not isinstance(name, str) or not name):
        raise SpecError(f"{label}: field 'name' must be a non-empty string, got {_kind(name)}")
    g = dict(fields)
    needs = [field for field, _ in generator.geometry]
    if generator.either_side is not None:
        chosen = _chosen_side(generator, label, g)
        needs = [field for field in needs if field in ("point_a", "point_b", chosen)]
    for field in needs:
        what = generator.what(field)
        if g.get(field) is None:
            raise SpecError(f"{label}: the field '{field}' ({what}) is required\n{generator.help}")
        if field == "r":
            g[field] = _number_or_double(label, field, g[field], what)
        elif not isinstance(g[field], Vector):
            raise SpecError(f"{label}: field '{field}' ({what}) must be a Vector expression, got {_kind(g[field])}")
    if generator.either_side is not None and chosen == "dir_a":  # the line/plane a through point b
        g["point_a"], g["point_b"], g["dir_b"] = g["point_b"], g["point_a"], g.pop("dir_a")
    K = DEFAULT_K if g.get("K") is None else _number_or_double(label, "K", g["K"], "the control constant")
    weight = DEFAULT_WEIGHT if g.get("weight") is None else _number_or_double(label, "weight", g["weight"],
                                                                                "the weight of the soft rows")
    priority = DEFAULT_PRIORITY if g.get("priority") is None else g["priority"]
    if isinstance(priority, bool) or priority not in (0, 1, 2):
        raise SpecError(f"{label}: field 'priority' must be 0, 1 or 2, got {_kind(priority)}")
    g.update(K=K, weight=weight, priority=int(priority))
    return label, g


def add(kind: str, fields: Mapping[str, Any]) -> list[str]:
    """Adds the rows of generator ``kind`` (a name of GENERATORS) with these fields; returns their full names.

    The fields are those of the Lua table; every one is checked before any row is added.
    """
    generator = GENERATORS[kind]
    label, g = _checked(generator, fields)
    ctx: Context = g["context"]
    name = g.get("name") or ctx._counted(f"{generator.prefix}_")
    rows = generator.rows(g)
    taken = [f"{name}{row.suffix}" for row in rows if f"{ctx.groups.current}.{name}{row.suffix}" in ctx.constraint_names]
    if taken:
        raise SpecError(f"{label}: a constraint named '{taken[0]}' exists already in group {ctx.groups.current}")
    added = []
    for row in rows:
        K = g["K"] if row.gain == 1.0 else g["K"] * row.gain
        added.append(ctx.constraint(name=f"{name}{row.suffix}", expr=row.expr, target=row.target, K=K,
                                    weight=g["weight"], priority=g["priority"]))
    return added


def _python_function(generator: Generator) -> Callable[..., list[str]]:
    def generate(context: "Context", **fields: Any) -> list[str]:
        return add(generator.name, {"context": context, **fields})

    generate.__name__ = generate.__qualname__ = generator.name
    generate.__doc__ = (f"{generator.name}{{...}} of geometric3: adds its Constraint rows; returns their full names "
                        f"(see the module's table).\n\n{generator.help.strip()}\n")
    keywords = [inspect.Parameter(field, inspect.Parameter.KEYWORD_ONLY, default=None)
                for field in generator.fields[1:]]
    generate.__signature__ = inspect.Signature(   # type: ignore[attr-defined]
        [inspect.Parameter("context", inspect.Parameter.POSITIONAL_OR_KEYWORD)] + keywords)
    return generate


Coincident_point_point = _python_function(GENERATORS["Coincident_point_point"])
Coincident_point_line = _python_function(GENERATORS["Coincident_point_line"])
Coincident_line_point = _python_function(GENERATORS["Coincident_line_point"])
Coincident_point_plane = _python_function(GENERATORS["Coincident_point_plane"])
Coincident_plane_point = _python_function(GENERATORS["Coincident_plane_point"])
Coincident_line_line = _python_function(GENERATORS["Coincident_line_line"])
Concentric = _python_function(GENERATORS["Concentric"])
Coincident_line_plane = _python_function(GENERATORS["Coincident_line_plane"])
Coincident_plane_plane = _python_function(GENERATORS["Coincident_plane_plane"])
Perpendicular_line_line = _python_function(GENERATORS["Perpendicular_line_line"])
Perpendicular_line_plane = _python_function(GENERATORS["Perpendicular_line_plane"])
Perpendicular_plane_plane = _python_function(GENERATORS["Perpendicular_plane_plane"])
Parallel_line_line = _python_function(GENERATORS["Parallel_line_line"])
Parallel_line_plane = _python_function(GENERATORS["Parallel_line_plane"])
Parallel_plane_plane = _python_function(GENERATORS["Parallel_plane_plane"])
Tangent_line_cylinder = _python_function(GENERATORS["Tangent_line_cylinder"])
Tangent_plane_cylinder = _python_function(GENERATORS["Tangent_plane_cylinder"])
Tangent_line_sphere = _python_function(GENERATORS["Tangent_line_sphere"])
Tangent_plane_sphere = _python_function(GENERATORS["Tangent_plane_sphere"])

__all__ = ["GENERATORS", "Generator", "Row", "add", *GENERATORS]
