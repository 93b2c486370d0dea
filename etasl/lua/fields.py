"""The table constructors of a spec (``Variable{}``, ``Constraint{}``, ...): their fields, checked by name.

A misspelt field must not be ignored: every field is checked against the constructor's list before
the core sees it, and an unknown one is refused with the closest valid name. Fields that the original
accepts but etasl does not support are refused with that reason. Fields that name something
(``string_fields``) must be Lua strings: a table there would reach the core, which could later
convert it with its ``__tostring`` where no limit holds. A Lua spec declares at most
``MAX_DECLARED`` of each kind (``check_size``).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, Callable

from ..constraints import CONSTRAINT_FIELDS
from ..context import Context
from ..controllers import CONTROLLERS
from ..errors import SpecError
from ..geometric_constraints import GENERATORS, add as add_generated
from ..robot_definitions import Robot_bimanual
from ..tasklib import collision_constraint
from .values import as_list, lua_type


@dataclass(frozen=True)
class TableConstructor:
    """A ``Name{...}`` call: its fields (in the order shown in help), the required ones and what it does."""

    name: str
    fields: tuple[str, ...]
    required: tuple[str, ...]
    build: Callable[[Context, dict[str, Any]], Any]
    help: str
    open_suffixes: tuple[str, ...] = ()  # names that may end in _lower/_upper (controller parameters)
    file_fields: tuple[str, ...] = ()  # fields that name a file (found like readFromFile's, before build)
    string_fields: tuple[str, ...] = ()  # fields that are names or words: a string or nothing

    def valid(self, key: str) -> bool:
        if key in self.fields:
            return True
        base = key.removesuffix("_lower").removesuffix("_upper")
        return base in self.open_suffixes

    def label(self, fields: dict[str, Any]) -> str:
        name = fields.get("name")
        return f"{self.name} '{name}'" if isinstance(name, str) else self.name


#: What one Lua spec may declare at most. A bigger task cannot run in real time, and building it
#: costs the core seconds that the instruction cap does not see.
MAX_DECLARED = {"constraint rows": 1000, "variables": 1000, "box constraints": 1000, "monitors": 1000,
                "input channels": 1000, "outputs": 1000, "groups": 1000}


def check_size(ctx: Context) -> None:
    """Refuses a spec that has declared more than ``MAX_DECLARED`` of something."""
    counts = {"constraint rows": len(ctx.rows), "variables": len(ctx.variables), "box constraints": len(ctx.boxes),
              "monitors": len(ctx.monitors), "input channels": len(ctx.inputs), "outputs": len(ctx.outputs),
              "groups": len(ctx.groups.known)}
    for what, count in counts.items():
        if count > MAX_DECLARED[what]:
            raise SpecError(f"the spec declares {count:,} {what}; a Lua spec may declare at most "
                            f"{MAX_DECLARED[what]:,} (etasl.lua.fields.MAX_DECLARED)")


def _controller_parameters() -> tuple[str, ...]:
    return tuple(sorted({p for kind in CONTROLLERS.values() for p in kind.defaults}))


def suggestion(key: str, candidates: list[str]) -> str:
    close = difflib.get_close_matches(key, candidates, n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def check_fields(spec: TableConstructor, fields: dict[Any, Any]) -> None:
    """Refuses positional entries, unknown names and missing required fields, naming the field."""
    label = spec.label(fields)
    candidates = list(spec.fields) + [f"{p}{s}" for p in spec.open_suffixes for s in ("", "_lower", "_upper")]
    for key in fields:
        if not isinstance(key, str):
            raise SpecError(f"{label}: entry [{key!r}] has no field name; write name = value\n"
                            f"  valid fields: {', '.join(spec.fields)}")
        if not spec.valid(key):
            raise SpecError(f"{label}: unknown field '{key}'{suggestion(key, candidates)}\n"
                            f"  valid fields: {', '.join(candidates)}")
    for key in spec.required:
        if fields.get(key) is None:
            raise SpecError(f"{label}: the field '{key}' is required\n{spec.help}")
    for key in spec.string_fields:
        if fields.get(key) is not None and not isinstance(fields[key], str):
            raise SpecError(f"{label}: field '{key}' must be a string, got {lua_type(fields[key])}")
    if not isinstance(fields["context"], Context):
        raise SpecError(f"{label}: field 'context' must be the Context (context = ctx), "
                        f"got {lua_type(fields['context'])}")


def _without_context(fields: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in fields.items() if k != "context"}


def _variable(ctx: Context, f: dict[str, Any]) -> Any:
    initial, weight = f.get("initial"), f.get("weight")
    return ctx.variable(f["name"], f.get("vartype") or "feature", 0.0 if initial is None else initial,
                        1.0 if weight is None else weight)


def _constraint(ctx: Context, f: dict[str, Any]) -> None:
    ctx.constraint(**_without_context(f))


def _box(ctx: Context, f: dict[str, Any]) -> None:
    if f.get("lower") is None and f.get("upper") is None:
        raise SpecError(f"BoxConstraint on '{f['var_name']}': give lower and/or upper (velocity bounds)")
    kwargs = {k: f[k] for k in ("lower", "upper", "tags") if f.get(k) is not None}
    ctx.box_constraint(f["var_name"], **kwargs)


def _velocity(ctx: Context, f: dict[str, Any]) -> None:
    kwargs = {k: f[k] for k in ("name", "target_velocity", "weight", "priority") if f.get(k) is not None}
    ctx.velocity_constraint(f["expr"], **kwargs)


def _monitor(ctx: Context, f: dict[str, Any]) -> None:
    kwargs = {k: f[k] for k in ("name", "lower", "upper", "argument") if f.get(k) is not None}
    ctx.monitor(f["expr"], f["actionname"], **kwargs)


def _robot_bimanual(ctx: Context, f: dict[str, Any]) -> Any:
    velscale = 1.0 if f.get("velscale") is None else f["velscale"]
    if isinstance(velscale, bool) or not isinstance(velscale, (int, float)) or not velscale > 0:
        raise SpecError(f"Robot_bimanual: field velscale must be a number > 0, got {velscale!r}")
    output = f.get("output")
    if output is not None and not isinstance(output, str):
        raise SpecError(f"Robot_bimanual: field output must be a string, got {lua_type(output)}")
    return Robot_bimanual(ctx, float(velscale), output)


def _collision(ctx: Context, f: dict[str, Any]) -> None:
    pairs = as_list(f["list"], "CollisionConstraint: field list")
    if len(pairs) > MAX_DECLARED["constraint rows"]:
        raise SpecError(f"CollisionConstraint: field list has {len(pairs):,} link pairs; a Lua spec may declare at "
                        f"most {MAX_DECLARED['constraint rows']:,} constraint rows")
    kwargs = {k: f[k] for k in ("K", "margin", "priority") if f.get(k) is not None}
    name = f.get("name") or "collision"
    collision_constraint(ctx, name, pairs, **kwargs)


_HELP = {
    "Variable": "Variable{ context = ctx, name = '...', vartype = 'feature'|'robot' [feature], "
                "initial = number [0], weight = number or expression [1] }",
    "Constraint": "Constraint{ context = ctx, name = '...' [no_name<n>], expr = expression (or model = ..., "
                  "meas = ...), target = number or expression [0] (or target_lower/target_upper), "
                  "K = number or expression [4] (any controller parameter, optionally _lower/_upper), "
                  "weight [1], priority = 0|1|2 [2], controller / controller_lower / controller_upper "
                  "['proportional'] }",
    "BoxConstraint": "BoxConstraint{ context = ctx, var_name = '...', lower = velocity [-1E20], "
                     "upper = velocity [1E20], tags = '...' [''] }",
    "VelocityConstraint": "VelocityConstraint{ context = ctx, name = '...', expr = scalar expression, "
                          "target_velocity = number [0], weight [1], priority [2] }",
    "Monitor": "Monitor{ context = ctx, name = '...', expr = scalar expression, lower = number [-1E100], "
               "upper = number [1E100], actionname = '...', argument = '...' [''] }",
    "Robot_bimanual": "Robot_bimanual{ context = ctx, velscale = number [1], output = '...' }",
    "CollisionConstraint": "CollisionConstraint{ context = ctx, name = '...', list = robot.linklist, K = number [4], "
                           "margin = distance [0], priority [1] }",
}


def _make(name: str, fields: tuple[str, ...], required: tuple[str, ...], build, open_suffixes=(),
          file_fields=(), strings=("name",)) -> TableConstructor:
    return TableConstructor(name, fields, required, build, "  " + _HELP[name], open_suffixes, file_fields, strings)


CONSTRUCTORS: dict[str, TableConstructor] = {
    c.name: c for c in (
        _make("Variable", ("context", "name", "vartype", "initial", "weight"), ("context", "name"), _variable,
              strings=("name", "vartype")),
        _make("Constraint", CONSTRAINT_FIELDS, ("context",), _constraint, _controller_parameters(),
              strings=("name", "controller", "controller_lower", "controller_upper")),
        _make("BoxConstraint", ("context", "var_name", "lower", "upper", "tags"), ("context", "var_name"), _box,
              strings=("var_name", "tags")),
        _make("VelocityConstraint", ("context", "name", "expr", "target_velocity", "weight", "priority"),
              ("context", "expr"), _velocity),
        _make("Monitor", ("context", "name", "expr", "lower", "upper", "actionname", "argument"),
              ("context", "expr", "actionname"), _monitor, strings=("name", "actionname", "argument")),
        _make("Robot_bimanual", ("context", "velscale", "output"), ("context",), _robot_bimanual, strings=("output",)),
        _make("CollisionConstraint", ("context", "name", "list", "K", "margin", "priority"),
              ("context", "list"), _collision),
    )
}


def _geometric3(kind: str) -> Callable[[Context, dict[str, Any]], None]:
    def build(ctx: Context, f: dict[str, Any]) -> None:
        add_generated(kind, f)  # the original returns nothing

    return build


# require("geometric3")'s constraint generators (etasl.geometric_constraints), checked there
CONSTRUCTORS.update({
    name: TableConstructor(name, generator.fields, ("context",), _geometric3(name), generator.help,
                           string_fields=("name",))
    for name, generator in GENERATORS.items()
})


def call(kind: str, fields: dict[Any, Any], find_file: Callable[[str], str] = str,
         plain: Callable[[str, list, list], None] | None = None) -> Any:
    """Checks the fields (then ``plain(label, values, names)``, e.g. the bridge's) and builds."""
    spec = CONSTRUCTORS[kind]
    check_fields(spec, fields)
    if plain is not None:
        plain(spec.label(fields), list(fields.values()), list(fields))
    for key in spec.file_fields:
        if isinstance(fields[key], str):
            fields[key] = find_file(fields[key])
    return spec.build(fields["context"], fields)
