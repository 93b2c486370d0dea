"""Portable spec documents: a Context and its expressions as JSON, and back.

A document is plain JSON data. Every expression of the context lives in one shared graph: a list of
nodes in topological order, each ``[type, argument...]``, where the type is a name from a fixed
whitelist (``NODE_TYPES``) and the arguments are indices of earlier nodes:

    ["const", 2.5]          a number ("inf", "-inf" and "nan" are written as strings)
    ["symbol", 3]           graph.symbols[3]: a variable, an input channel element, a group start
                            time or an element of an auxiliary (make_constant / initial_value) node
    ["mul", 0, 1]           an operation on earlier nodes (unary or binary, see ``NODE_TYPES``)

An expression is a reference ``{"type": "Vector", "nodes": [4, 7, 9]}``: one node per element,
column-major. The document of one robot joint q with one constraint q = 0.5 (abridged: the
empty sections and the defaults are left out)::

    {"format": "etasl-spec", "version": 1,
     "graph": {"symbols": [["variable", "time"], ["variable", "q"]],
               "nodes": [["const", 1.0], ["symbol", 1], ["const", 4.0]]},
     "variables": [
       {"name": "time", "vartype": "time", "initial": 0.0, "weight": {"type": "Double", "nodes": [0]}},
       {"name": "q", "vartype": "robot", "initial": 0.0, "weight": {"type": "Double", "nodes": [0]}}],
     "constraints": [
       {"name": "c", "group": "global", "source": "c", "priority": 2,
        "model": {"type": "Double", "nodes": [1]}, "meas": {"type": "Double", "nodes": [1]},
        "weight": {"type": "Double", "nodes": [0]}, "target_lower": 0.5, "target_upper": 0.5,
        "controller_lower": {"kind": "proportional", "params": {"K": {"type": "Double", "nodes": [2]}}},
        "controller_upper": {"kind": "proportional", "params": {"K": {"type": "Double", "nodes": [2]}}}}],
     "constraint_names": ["global.c"],
     "groups": {"known": ["global"], "active": ["global"]},
     "start_times": [], "start_time_values": [["global", 0.0]], ...}

Sections: ``variables``, ``inputs`` (name, type, default values column-major), ``groups`` (known,
active), ``start_times`` (groups whose start time is used), ``start_time_values``, ``auxiliaries``
(kind "constant" or "initial", definition), ``constraints`` (scalar rows), ``constraint_names``,
``boxes``, ``monitors``, ``outputs``, ``defaults``, ``counters``, and (only when there is something
in it) ``extensions``: sections that packages outside the core register (``DocumentSection``), such
as ``estimators`` (the Estimator{} declarations). A document names a section; the code that reads it
is the installed package's, never anything from the document.

The document is canonical: it depends only on the context's content and declaration order, so the
same spec written in Lua or in Python, or built twice in one process, gives the same text.
Auxiliary nodes are numbered by their first appearance, not by the process-wide counter.

Loading only reads data: the JSON parser builds lists, dicts, strings and numbers, checked against
the document's shape (``_Document``, msgspec Structs, etasl.schema: every field, its type, no unknown
field); node types map
to CasADi operation codes through a fixed table. Nothing in a document is ever evaluated, imported
or called, so there is no code to execute. A document that is malformed, uses an unknown node
type, refers forward or out of range, or is too large is refused with a ``SerializationError``
whose message names the place in the document. What the builder (``Context``) would refuse is refused
by the same checks (``etasl.checks``, ``etasl.constraints``), so the message is the builder's, naming
the constraint, box constraint or monitor, after the place in the document: a document the builder
could not have written cannot be loaded. Expressions hold finite constants only.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import warnings
from typing import Any, Callable, Iterator, TypeVar, overload

import casadi as ca
import msgspec
import numpy as np

from . import checks, plugins
from . import constraints as cons
from .constraints import ScalarConstraint
from .context import INPUT_TYPES, VARIABLE_TYPES, BoxConstraint, Context, Monitor, Variable
from .controllers import CONTROLLERS, Controller
from .errors import SerializationError, SpecError
from .expr.types import EXPRESSION_TYPES, Aux, Double, Expr
from .groups import ROOT, Groups
from .schema import convert

FORMAT = "etasl-spec"
VERSION = 1
MAX_BYTES = 16 * 2**20
MAX_NODES = 2_000_000

UNARY_NODES: dict[str, int] = {
    "neg": ca.OP_NEG, "exp": ca.OP_EXP, "log": ca.OP_LOG, "sqrt": ca.OP_SQRT, "sq": ca.OP_SQ,
    "twice": ca.OP_TWICE, "sin": ca.OP_SIN, "cos": ca.OP_COS, "tan": ca.OP_TAN, "asin": ca.OP_ASIN,
    "acos": ca.OP_ACOS, "atan": ca.OP_ATAN, "not": ca.OP_NOT, "floor": ca.OP_FLOOR, "ceil": ca.OP_CEIL,
    "fabs": ca.OP_FABS, "sign": ca.OP_SIGN, "erf": ca.OP_ERF, "inv": ca.OP_INV, "sinh": ca.OP_SINH,
    "cosh": ca.OP_COSH, "tanh": ca.OP_TANH, "asinh": ca.OP_ASINH, "acosh": ca.OP_ACOSH,
    "atanh": ca.OP_ATANH, "erfinv": ca.OP_ERFINV, "log1p": ca.OP_LOG1P, "expm1": ca.OP_EXPM1,
}
BINARY_NODES: dict[str, int] = {
    "add": ca.OP_ADD, "sub": ca.OP_SUB, "mul": ca.OP_MUL, "div": ca.OP_DIV, "pow": ca.OP_POW,
    "constpow": ca.OP_CONSTPOW, "lt": ca.OP_LT, "le": ca.OP_LE, "eq": ca.OP_EQ, "ne": ca.OP_NE,
    "and": ca.OP_AND, "or": ca.OP_OR, "fmod": ca.OP_FMOD, "copysign": ca.OP_COPYSIGN,
    "if_else_zero": ca.OP_IF_ELSE_ZERO, "fmin": ca.OP_FMIN, "fmax": ca.OP_FMAX, "atan2": ca.OP_ATAN2,
    "hypot": ca.OP_HYPOT, "remainder": ca.OP_REMAINDER,
}
NODE_TYPES: tuple[str, ...] = ("const", "symbol", *UNARY_NODES, *BINARY_NODES)
_NODE_OF_OP: dict[int, str] = {op: name for table in (UNARY_NODES, BINARY_NODES) for name, op in table.items()}

# Auxiliary kinds: the names a document uses, and the spellings an Aux may carry.
AUX_KINDS = ("constant", "initial")

_FINITE_CONSTANTS = ("a spec document's expressions hold finite numbers only (a 'no bound' ±1e20 belongs in a "
                     "target or bound field, not in an expression)")


@dataclasses.dataclass(frozen=True)
class DocumentSection:
    """A part of spec documents that a package outside the core adds, under ``extensions.<name>``
    (registered as an entry point of the group ``etasl.document_sections``, e.g. the estimators).

    ``expressions(ctx)``: the expressions it refers to (they join the document's shared graph);
    ``write(ctx, ref)``: its JSON data (``ref(expr)`` gives an expression's reference), or None when
    the context has nothing for it; ``read(data, ctx, expr, path)``: declares it again in a context
    being read (``expr(reference, path, expected_type)`` gives the expression), raising SpecError
    that names the field (prefixed with ``path``).
    """

    expressions: Callable[[Context], list[Expr]]
    write: Callable[[Context, Callable[[Expr], dict]], Any]
    read: Callable[[Any, Context, Callable[..., Expr], str], None]


SECTIONS_GROUP = "etasl.document_sections"


@functools.cache
def document_sections() -> dict[str, DocumentSection]:
    """The registered sections by name, in name order (a canonical document lists them so). A section
    whose package fails to import is left out with a warning: documents without it still work."""
    sections = {}
    for entry in sorted(plugins.entry_points(SECTIONS_GROUP), key=lambda e: e.name):
        try:
            sections[entry.name] = entry.load()
        except Exception as error:
            warnings.warn(f"spec documents: the section {entry.name!r} ({entry.value}) is not available: "
                          f"{type(error).__name__}: {error}", RuntimeWarning, stacklevel=2)
    return sections


# ================================================================================================
# public API
# ================================================================================================


def to_document(ctx: Context) -> dict[str, Any]:
    """The spec document of a context: plain JSON data (dicts, lists, strings, numbers)."""
    return _DocumentWriter(ctx).document()


def dumps(ctx: Context) -> str:
    """The spec document of a context as compact, canonical JSON text."""
    return json.dumps(to_document(ctx), sort_keys=True, separators=(",", ":"), allow_nan=False)


def from_document(doc: Any, max_nodes: int = MAX_NODES) -> Context:
    """The Spec of a spec document, frozen; raises SerializationError naming what is wrong and where."""
    return _DocumentReader(doc, max_nodes).context().freeze()


def loads(text: str | bytes, max_bytes: int = MAX_BYTES, max_nodes: int = MAX_NODES) -> Context:
    """A new Context from JSON text of at most ``max_bytes`` bytes (UTF-8)."""
    return from_document(_parse_json(text, max_bytes), max_nodes)


# ================================================================================================
# numbers
# ================================================================================================


def _encode_number(value: float) -> float | str:
    """A float as JSON: exact (repr round-trips), with the non-finite values as strings."""
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def _finite_field(value: Any, path: str) -> float:
    """A number of a field the reader takes finite only: refused while the context is at hand."""
    number = float(value)
    if not math.isfinite(number):
        raise SerializationError(f"{path}: the context holds {number}; a spec document holds a finite number here")
    return number


def _integer_field(value: Any, path: str) -> int:
    """An integer field (a default priority, a counter): a number with a fraction is not silently cut."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return int(value)
    raise SerializationError(f"{path}: the context holds {value!r}; a spec document holds an integer here")


_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _decode_number(value: Any, path: str, allow: str = "finite") -> float:
    """A float from JSON; ``allow`` is 'finite', 'infinite' (±inf too) or 'any' (NaN too)."""
    if isinstance(value, str) and value in _NON_FINITE:
        number = _NON_FINITE[value]
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:
            raise SerializationError(f"{path}: the number {value} is too large") from None
    else:
        raise SerializationError(f"{path}: expected a number, got {_json_type(value)}")
    if math.isnan(number) and allow != "any":
        raise SerializationError(f"{path}: NaN is not allowed here")
    if math.isinf(number) and allow == "finite":
        raise SerializationError(f"{path}: the number must be finite, got {value}")
    return number


# ================================================================================================
# writing
# ================================================================================================


def _context_expressions(ctx: Context) -> list[Expr]:
    """Every expression the context holds, in declaration order."""
    exprs: list[Expr] = [v.weight for v in ctx.variables.values()]
    for row in ctx.rows:
        exprs += [row.model, row.meas, row.weight]
        exprs += [*row.controller_lower.params.values(), *row.controller_upper.params.values()]
    exprs += [m.expr for m in ctx.monitors]
    exprs += list(ctx.outputs.values())
    return exprs


def _aux_catalogue(exprs: list[Expr]) -> dict[str, Aux]:
    """Every auxiliary the expressions carry (with those of their definitions), by element name."""
    catalogue: dict[str, Aux] = {}
    pending = [aux for e in exprs for aux in e.aux]
    seen: set[int] = set()
    while pending:
        aux = pending.pop()
        if aux.order in seen:
            continue
        seen.add(aux.order)
        for k in range(aux.symbol.numel()):
            catalogue[ca.vec(aux.symbol)[k].name()] = aux
        pending.extend(aux.definition.aux)
    return catalogue


def _stacked(exprs: list[Expr]) -> ca.SX:
    parts = [ca.vec(ca.densify(e.sx)) for e in exprs]
    return ca.vertcat(*parts) if parts else ca.SX(0, 1)


class _DocumentWriter:
    """Collects a context's symbols, auxiliaries and expressions, then writes the document."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.exprs = _context_expressions(ctx)
        for section in document_sections().values():
            self.exprs += section.expressions(ctx)
        leaves = self._declared_leaves()
        self.leaf_names = {symbol.name() for symbol, _ in leaves}
        self.auxiliaries = self._auxiliaries_in_order()
        for index, aux in enumerate(self.auxiliaries):
            leaves += [(ca.vec(aux.symbol)[k], ["aux", index, k]) for k in range(aux.symbol.numel())]
        self.symbols = [descriptor for _, descriptor in leaves]
        graph_exprs = self.exprs + [aux.definition for aux in self.auxiliaries]
        self.nodes, element_nodes = _GraphEncoder().encode([s for s, _ in leaves], graph_exprs)
        self.refs: dict[int, dict[str, Any]] = {}
        self.definition_refs: list[dict[str, Any]] = []
        for position, (expr, nodes) in enumerate(zip(graph_exprs, element_nodes)):
            ref = {"type": expr.TYPE, "nodes": nodes}
            if position < len(self.exprs):
                self.refs.setdefault(id(expr), ref)
            else:
                self.definition_refs.append(ref)

    def _declared_leaves(self) -> list[tuple[ca.SX, list]]:
        ctx = self.ctx
        leaves: list[tuple[ca.SX, list]] = [(v.symbol, ["variable", v.name]) for v in ctx.variables.values()]
        for channel in ctx.inputs.values():
            leaves += [(channel.symbols[k], ["input", channel.name, k]) for k in range(channel.symbols.numel())]
        leaves += [(ctx.start_times[g].sx, ["start_time", g]) for g in self._start_time_groups()]
        return leaves

    def _start_time_groups(self) -> list[str]:
        return [g for g in self.ctx.groups.known if g in self.ctx.start_times]

    def _auxiliaries_in_order(self) -> list[Aux]:
        """The auxiliaries the expressions use, by first appearance; a definition's own come first."""
        catalogue = _aux_catalogue(self.exprs)
        ordered: list[Aux] = []
        placed: set[int] = set()

        def visit(sx: ca.SX, where: str) -> None:
            for symbol in ca.symvar(sx):
                name = symbol.name()
                aux = catalogue.get(name)
                if aux is None:
                    if name not in self.leaf_names:
                        raise SerializationError(
                            f"{where} uses the symbol {name!r}, which is not a variable, input channel, start "
                            "time or auxiliary node of this context")
                    continue
                if aux.order not in placed:
                    placed.add(aux.order)
                    visit(ca.vec(aux.definition.sx), f"the definition of auxiliary node {name!r}")
                    ordered.append(aux)

        visit(_stacked(self.exprs), "an expression of the context")
        return ordered

    def ref(self, expr: Expr) -> dict[str, Any]:
        return self.refs[id(expr)]

    def document(self) -> dict[str, Any]:
        doc = self._core_document()
        extensions = {name: data for name, section in document_sections().items()
                      if (data := section.write(self.ctx, self.ref)) is not None}
        if extensions:
            doc["extensions"] = extensions
        if self.ctx.joint_limits:
            doc["joint_limits"] = [{"name": j.name, "lower": _encode_number(j.lower), "upper": _encode_number(j.upper),
                                    "velocity": _encode_number(j.velocity), "K": _encode_number(j.K)}
                                   for j in self.ctx.joint_limits.values()]
        return doc

    def _core_document(self) -> dict[str, Any]:
        ctx = self.ctx
        return {
            "format": FORMAT,
            "version": VERSION,
            "graph": {"symbols": self.symbols, "nodes": self.nodes},
            "variables": [self._variable(v) for v in ctx.variables.values()],
            "inputs": [{"name": c.name, "type": c.type_name,
                        "default": [_finite_field(x, f"input channel {c.name!r}: default") for x in c.default]}
                       for c in ctx.inputs.values()],
            "groups": {"known": list(ctx.groups.known),
                       "active": [g for g in ctx.groups.known if g in ctx.groups.active]},
            "start_times": self._start_time_groups(),
            "start_time_values": [],  # a run's state (every run starts its groups at 0); kept for old readers
            "auxiliaries": [{"kind": self._aux_kind(aux), "definition": ref}
                            for aux, ref in zip(self.auxiliaries, self.definition_refs)],
            "constraints": [self._row(r) for r in ctx.rows],
            "constraint_names": sorted(ctx.constraint_names),
            "boxes": [self._box(b) for b in ctx.boxes],
            "monitors": [self._monitor(m) for m in ctx.monitors],
            "outputs": [{"name": name, "expr": self.ref(e)} for name, e in ctx.outputs.items()],
            "defaults": {"K": _finite_field(ctx.defaultK, "defaultK"),
                         "weight": _finite_field(ctx.defaultweight, "defaultweight"),
                         "priority": _integer_field(ctx.defaultpriority, "defaultpriority"), "name": ctx.defaultname,
                         "name_counter": _integer_field(ctx.defaultname_counter, "defaultname_counter")},
            "counters": {k: _integer_field(v, f"counter {k!r}") for k, v in sorted(ctx._counters.items())},
        }

    @staticmethod
    def _aux_kind(aux: Aux) -> str:
        if aux.kind not in AUX_KINDS:
            raise SerializationError(f"auxiliary node {aux.symbol.name()!r} has an unknown kind {aux.kind!r}")
        return aux.kind

    def _variable(self, v: Variable) -> dict[str, Any]:
        return {"name": v.name, "vartype": v.vartype, "initial": _encode_number(v.initial),
                "weight": self.ref(v.weight)}

    def _controller(self, c: Controller) -> dict[str, Any]:
        return {"kind": c.kind, "params": {k: self.ref(p) for k, p in c.params.items()}}

    def _row(self, r: ScalarConstraint) -> dict[str, Any]:
        return {"name": r.name, "group": r.group, "source": r.source, "priority": int(r.priority),
                "model": self.ref(r.model), "meas": self.ref(r.meas), "weight": self.ref(r.weight),
                "target_lower": _encode_number(r.target_lower), "target_upper": _encode_number(r.target_upper),
                "controller_lower": self._controller(r.controller_lower),
                "controller_upper": self._controller(r.controller_upper)}

    @staticmethod
    def _box(b: BoxConstraint) -> dict[str, Any]:
        return {"name": b.name, "group": b.group, "variable": b.var_name, "lower": _encode_number(b.lower),
                "upper": _encode_number(b.upper), "tags": b.tags}

    def _monitor(self, m: Monitor) -> dict[str, Any]:
        return {"name": m.name, "group": m.group, "expr": self.ref(m.expr), "lower": _encode_number(m.lower),
                "upper": _encode_number(m.upper), "actionname": m.actionname, "argument": m.argument}


class _GraphEncoder:
    """Turns the algorithm of one CasADi function into the document's node list."""

    def __init__(self) -> None:
        self.nodes: list[list] = []
        self._constants: dict[str, int] = {}
        self._symbols: dict[int, int] = {}

    def encode(self, leaves: list[ca.SX], exprs: list[Expr]) -> tuple[list[list], list[list[int]]]:
        """(nodes, the element nodes of each expression, column-major)."""
        flat = _stacked(exprs)
        inputs = ca.vertcat(*leaves) if leaves else ca.SX(0, 1)
        try:
            function = ca.Function("document", [inputs], [flat])
        except RuntimeError as err:
            raise SerializationError(f"the context's expressions cannot be collected into one graph: {err}") from None
        outputs = self._walk(function, flat.numel())
        element_nodes, offset = [], 0
        for e in exprs:
            size = e.sx.numel()
            element_nodes.append(outputs[offset:offset + size])
            offset += size
        return self.nodes, element_nodes

    def _walk(self, function: ca.Function, n_outputs: int) -> list[int]:
        work: dict[int, int] = {}
        outputs: list[int | None] = [None] * n_outputs
        for k in range(function.n_instructions()):
            op = function.instruction_id(k)
            if op == ca.OP_OUTPUT:
                outputs[function.instruction_output(k)[1]] = work[function.instruction_input(k)[0]]
                continue
            if op == ca.OP_INPUT:
                node = self._symbol(function.instruction_input(k)[1])
            elif op == ca.OP_CONST:
                node = self._constant(function.instruction_constant(k))
            elif op == ca.OP_ASSIGN:
                node = work[function.instruction_input(k)[0]]
            else:
                node = self._operation(op, [work[w] for w in function.instruction_input(k)])
            work[function.instruction_output(k)[0]] = node
        return [self._constant(0.0) if node is None else node for node in outputs]

    def _append(self, node: list) -> int:
        self.nodes.append(node)
        return len(self.nodes) - 1

    def _constant(self, value: float) -> int:
        if not math.isfinite(value):  # the reader refuses it: say so while the context is at hand
            raise SerializationError(
                f"an expression of the context holds the constant {float(value)}; {_FINITE_CONSTANTS}")
        key = float(value).hex()
        if key not in self._constants:
            self._constants[key] = self._append(["const", _encode_number(value)])
        return self._constants[key]

    def _symbol(self, index: int) -> int:
        if index not in self._symbols:
            self._symbols[index] = self._append(["symbol", index])
        return self._symbols[index]

    def _operation(self, op: int, arguments: list[int]) -> int:
        name = _NODE_OF_OP.get(op)
        if name is None:
            raise SerializationError(f"the expression graph uses CasADi operation {op}, which has no node type")
        arity = 1 if name in UNARY_NODES else 2
        return self._append([name, *arguments[:arity]])


# ================================================================================================
# reading
# ================================================================================================


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise SerializationError(f"the document has the key {key!r} twice in one object")
        result[key] = value
    return result


def _refuse_constant(token: str) -> None:
    raise SerializationError(
        f"the document uses the non-standard JSON value {token}; write \"inf\", \"-inf\" or \"nan\"")


def _parse_json(text: Any, max_bytes: int) -> Any:
    if isinstance(text, (bytes, bytearray, memoryview)):
        size = len(text)
    elif isinstance(text, str):
        size = len(text) if len(text) > max_bytes else len(text.encode("utf-8", "surrogatepass"))
    else:
        raise SerializationError(f"a spec document is JSON text (str or bytes), got {type(text).__name__}")
    if size > max_bytes:
        raise SerializationError(f"the document is too large: {size} bytes, the limit is {max_bytes}")
    if not isinstance(text, str):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as err:
            raise SerializationError(f"the document is not UTF-8 text: {err}") from None
    try:
        return json.loads(text, object_pairs_hook=_unique_keys, parse_constant=_refuse_constant)
    except SerializationError:
        raise
    except RecursionError:
        raise SerializationError("the document is nested too deeply") from None
    except ValueError as err:
        raise SerializationError(f"the document is not valid JSON: {err}") from None


Number = Any  # a number, or "inf", "-inf", "nan": read by _decode_number, which says what it allows


class Shape(msgspec.Struct, forbid_unknown_fields=True):
    """An object of a spec document: these fields, each required, none other (see etasl.schema)."""


class Reference(Shape):
    """An expression: its type and one graph node per element, column-major."""

    type: str
    nodes: list[int]


class _GraphShape(Shape):
    symbols: list[Any]  # each checked by _DocumentReader._symbol
    nodes: list[Any]  # each checked by _Graph._replay


class _Defaults(Shape):
    K: Number
    weight: Number
    priority: int
    name: str
    name_counter: int


class _Groups(Shape):
    known: list[str]
    active: list[str]


class _Variable(Shape):
    name: str
    vartype: str
    initial: Number
    weight: Reference


class _Input(Shape):
    name: str
    type: str
    default: list[Number]


class _JointLimit(Shape):
    name: str
    lower: Number
    upper: Number
    velocity: Number
    K: Number


class _Auxiliary(Shape):
    kind: str
    definition: Reference


class _Controller(Shape):
    kind: str
    params: dict[str, Reference]  # the controller kind's parameters (CONTROLLERS[kind].defaults)


class _Row(Shape):
    name: str
    group: str
    source: str
    priority: Any  # the builder's check_priority judges it
    model: Reference
    meas: Reference
    weight: Reference
    target_lower: Number
    target_upper: Number
    controller_lower: _Controller
    controller_upper: _Controller


class _Box(Shape):
    name: str
    group: str
    variable: str
    lower: Number
    upper: Number
    tags: str


class _Monitor(Shape):
    name: str
    group: str
    expr: Reference
    lower: Number
    upper: Number
    actionname: str
    argument: str


class _Output(Shape):
    name: str
    expr: Reference


class _Document(Shape):
    """The whole document (``format`` and ``version`` are checked first, by _check_format)."""

    format: str
    version: int
    graph: _GraphShape
    variables: list[_Variable]
    inputs: list[_Input]
    groups: _Groups
    start_times: list[str]
    start_time_values: list[tuple[str, Number]]
    auxiliaries: list[_Auxiliary]
    constraints: list[_Row]
    constraint_names: list[str]
    boxes: list[_Box]
    monitors: list[_Monitor]
    outputs: list[_Output]
    defaults: _Defaults
    counters: dict[str, int]
    extensions: dict[str, Any] = {}  # written only when there is something in them
    joint_limits: list[_JointLimit] = []


def _integer(value: Any, path: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise SerializationError(f"{path}: expected an integer, got {_json_type(value)}")
    return value


_T = TypeVar("_T")
_E = TypeVar("_E", bound=Expr)


def _number_if_constant(expr: Expr) -> Any:
    """A constant Double as its number, so that a check of 'a number or an expression' (a weight, K)
    sees a constant read from a document as the builder saw the number it was given."""
    return float(expr.value()) if isinstance(expr, Double) and expr.is_constant() else expr


def _checked(path: str, check: Callable[..., _T], *args: Any) -> _T:
    """Runs one of the builder's checks; its SpecError becomes a SerializationError at ``path``."""
    try:
        return check(*args)
    except SerializationError:
        raise
    except SpecError as err:
        raise SerializationError(f"{path}: {err}") from None


def _items(value: list[_T], path: str) -> Iterator[tuple[str, _T]]:
    for index, item in enumerate(value):
        yield f"{path}[{index}]", item


def _unique(name: str, seen: set[str], path: str, what: str) -> None:
    if name in seen:
        raise SerializationError(f"{path}: the {what} name {name!r} appears twice")
    seen.add(name)


def _check_format(doc: Any) -> dict[str, Any]:
    """The document as an object, once its format tag and version are the ones this reader knows."""
    if not isinstance(doc, dict):
        raise SerializationError(f"the document: expected an object, got {_json_type(doc)}")
    if doc.get("format") != FORMAT:
        raise SerializationError(f"format: expected {FORMAT!r}, got {_json_type(doc.get('format'))}")
    version = doc.get("version")
    if type(version) is not int or version != VERSION:
        raise SerializationError(f"version: this reader knows version {VERSION}, got {_json_type(version)}")
    return doc


class _Graph:
    """The replayed node list: one CasADi SX per node, and the auxiliaries each node uses directly."""

    def __init__(self, nodes: list[Any], symbols: list[ca.SX], symbol_aux: list[int | None], max_nodes: int):
        if len(nodes) > max_nodes:
            raise SerializationError(f"graph.nodes: {len(nodes)} nodes, the limit is {max_nodes}")
        self.values: list[ca.SX] = []
        self.uses: list[frozenset[int]] = []
        self._constants: set[int] = set()
        self._total = len(nodes)
        for index, node in enumerate(nodes):
            self._replay(index, node, symbols, symbol_aux)

    @property
    def size(self) -> int:
        return len(self.values)

    def _replay(self, index: int, node: Any, symbols: list[ca.SX], symbol_aux: list[int | None]) -> None:
        path = f"graph.nodes[{index}]"
        if not isinstance(node, list) or not node or not isinstance(node[0], str):
            raise SerializationError(f"{path}: a node is an array [type, arguments...], got {_json_type(node)}")
        kind, arguments = node[0], node[1:]
        if kind == "const":
            self._arity(arguments, 1, path, kind)
            self._constants.add(index)
            self._add(ca.SX(_decode_number(arguments[0], f"{path}[1]", allow="any")), frozenset(), path)
        elif kind == "symbol":
            self._arity(arguments, 1, path, kind)
            k = _integer(arguments[0], f"{path}[1]")
            if not 0 <= k < len(symbols):
                raise SerializationError(f"{path}: symbol index {k} out of range (graph.symbols has {len(symbols)})")
            aux = symbol_aux[k]
            self._add(symbols[k], frozenset() if aux is None else frozenset((aux,)), path)
        elif kind in UNARY_NODES:
            (a,) = self._arguments(index, arguments, 1, path, kind)
            self._add(ca.SX.unary(UNARY_NODES[kind], self.values[a]), self.uses[a], path)
        elif kind in BINARY_NODES:
            a, b = self._arguments(index, arguments, 2, path, kind)
            if kind == "constpow" and b not in self._constants:
                raise SerializationError(f"{path}: the exponent of constpow must be a const node, got node {b}")
            uses = self.uses[a] | self.uses[b] if self.uses[b] else self.uses[a]
            self._add(ca.SX.binary(BINARY_NODES[kind], self.values[a], self.values[b]), uses, path)
        else:
            raise SerializationError(
                f"{path}: unknown node type {kind[:40]!r}; the node types are {', '.join(NODE_TYPES)}")

    def _add(self, value: ca.SX, uses: frozenset[int], path: str) -> None:
        if value.is_constant() and not math.isfinite(number := float(value)):
            raise SerializationError(f"{path}: the value {number} is not finite; {_FINITE_CONSTANTS}")
        self.values.append(value)
        self.uses.append(uses)

    @staticmethod
    def _arity(arguments: list, arity: int, path: str, kind: str) -> None:
        if len(arguments) != arity:
            raise SerializationError(f"{path}: a {kind} node takes {arity} argument(s), got {len(arguments)}")

    def _arguments(self, index: int, arguments: list, arity: int, path: str, kind: str) -> list[int]:
        self._arity(arguments, arity, path, kind)
        result = []
        for position, argument in enumerate(arguments, start=1):
            a = _integer(argument, f"{path}[{position}]")
            if not 0 <= a < self._total:
                raise SerializationError(
                    f"{path}: argument {position} = {a} is out of range (the graph has {self._total} nodes)")
            if a >= index:
                raise SerializationError(
                    f"{path}: argument {position} = {a} refers forward; a node may only use nodes before it")
            result.append(a)
        return result


class _DocumentReader:
    """Checks a document field by field while building the Context it describes."""

    def __init__(self, doc: Any, max_nodes: int):
        self.doc = convert(_check_format(doc), _Document, "", SerializationError)
        self.max_nodes = max_nodes
        self.ctx = Context()
        self.graph: _Graph | None = None
        self.placeholders: list[Aux] = []
        self.auxiliaries: list[Aux] = []
        self.closures: list[frozenset[int]] = []
        self._cache: dict[tuple, Expr] = {}

    def context(self) -> Context:
        doc = self.doc
        self._defaults(doc.defaults)
        self._groups(doc.groups)
        weights = self._variables(doc.variables)
        self._inputs(doc.inputs)
        self._joint_limits(doc.joint_limits)
        self._start_times(doc.start_times, doc.start_time_values)
        definitions = self._aux_placeholders(doc.auxiliaries)
        self._graph(doc.graph)
        self._finish_auxiliaries(definitions)
        self._set_weights(weights)
        self._rows(doc.constraints)
        self._constraint_names(doc.constraint_names)
        self._boxes(doc.boxes)
        self._monitors(doc.monitors)
        self._outputs(doc.outputs)
        self.ctx._counters = dict(doc.counters)
        self._extensions(doc.extensions)
        return self.ctx

    # --- declarations ----------------------------------------------------------------------------
    def _defaults(self, d: _Defaults) -> None:
        ctx = self.ctx
        ctx.defaultK = _decode_number(d.K, "defaults.K")
        ctx.defaultweight = _decode_number(d.weight, "defaults.weight")
        ctx.defaultpriority = d.priority
        ctx.defaultname = d.name
        ctx.defaultname_counter = d.name_counter

    def _groups(self, g: _Groups) -> None:
        known: list[str] = []
        for path, name in _items(g.known, "groups.known"):
            parent = name.rpartition(".")[0]
            if (not known and name != ROOT) or (known and parent not in known):
                raise SerializationError(
                    f"{path}: {name!r} must be {ROOT!r} (first) or a subgroup of a group before it")
            _unique(name, set(known), path, "group")
            if known:
                _checked(path, Groups(known=list(known), stack=[parent]).push, name.rpartition(".")[2])
            known.append(name)
        if not known:
            raise SerializationError(f"groups.known: must list {ROOT!r} first")
        active = set()
        for path, name in _items(g.active, "groups.active"):
            if name not in known:
                raise SerializationError(f"{path}: {name!r} is not a known group")
            active.add(name)
        self.ctx.groups = Groups(known=known, stack=[ROOT], active=frozenset(active))

    def _group(self, group: str, path: str, where: str = "") -> str:
        """A group of groups.known, by its full name; ``where`` names the item that is in it."""
        if group in self.ctx.groups.known:
            return group
        place = f"{path}: {where}" if where else path
        full = _checked(place, self.ctx.groups.resolve, group)  # the builder's message for an unknown group
        raise SerializationError(f"{place}: group {group!r} must be written in full, as {full!r}")

    def _variables(self, value: list[_Variable]) -> list[tuple[str, Reference, str]]:
        """Declares the variables; their weights (graph references) are set once the graph is read."""
        weights = []
        for index, (path, v) in enumerate(_items(value, "variables")):
            name, vartype = v.name, v.vartype
            initial = _decode_number(v.initial, f"{path}.initial", "any")  # the builder checks it
            if vartype not in VARIABLE_TYPES:
                raise SerializationError(
                    f"{path}.vartype: unknown vartype {vartype!r}; valid: {', '.join(VARIABLE_TYPES)}")
            if index == 0:
                if (name, vartype) != ("time", "time"):
                    raise SerializationError(f"{path}: the first variable must be 'time' of vartype 'time'")
                _checked(path, self.ctx.set_initial_scalar_values, {"time": initial})
            else:
                _checked(path, self.ctx.variable, name, vartype, initial)
            weights.append((name, v.weight, f"{path}.weight"))
        if not weights:
            raise SerializationError("variables: must list 'time' first")
        return weights

    def _inputs(self, value: list[_Input]) -> None:
        for path, c in _items(value, "inputs"):
            name, kind = c.name, c.type
            if kind not in INPUT_TYPES:
                raise SerializationError(f"{path}.type: unknown input type {kind!r}; valid: {', '.join(INPUT_TYPES)}")
            _unique(name, set(self.ctx.inputs), path, "input channel")
            try:
                self.ctx.create_input_channel(kind, name)
            except SpecError as err:
                raise SerializationError(f"{path}: {err}") from None
            channel = self.ctx.inputs[name]
            default = [_decode_number(x, p) for p, x in _items(c.default, f"{path}.default")]
            if len(default) != channel.default.size:
                raise SerializationError(
                    f"{path}.default: a {kind} needs {channel.default.size} numbers, got {len(default)}")
            self.ctx.inputs[name] = dataclasses.replace(channel, default=np.array(default, dtype=float))

    def _start_times(self, groups: list[str], values: list[tuple[str, Number]]) -> None:
        for path, group in _items(groups, "start_times"):
            group = self._group(group, path)
            if group in self.ctx.start_times:
                raise SerializationError(f"{path}: the start time of {group!r} appears twice")
            self.ctx.get_start_time(group)
        for path, pair in _items(values, "start_time_values"):
            self._group(pair[0], f"{path}[0]")
            _decode_number(pair[1], f"{path}[1]")  # checked, not used: a run starts its groups at time 0

    def _joint_limits(self, value: list[_JointLimit]) -> None:
        """The robot's joint limits, through the builder's checks."""
        for path, j in _items(value, "joint_limits"):
            numbers = {k: _decode_number(getattr(j, k), f"{path}.{k}", "any")
                       for k in ("lower", "upper", "velocity", "K")}
            try:
                self.ctx.joint_limit(j.name, **numbers)
            except SerializationError:
                raise
            except SpecError as err:
                raise SerializationError(f"{path}: {err}") from None

    def _aux_placeholders(self, value: list[_Auxiliary]) -> list[tuple[Reference, str]]:
        """Creates the auxiliary symbols (definitions follow once the graph is read)."""
        definitions = []
        for path, a in _items(value, "auxiliaries"):
            kind = a.kind
            if kind not in AUX_KINDS:
                raise SerializationError(f"{path}.kind: unknown kind {kind!r}; valid: {', '.join(AUX_KINDS)}")
            cls, _ = self._reference_shape(a.definition, f"{path}.definition")
            self.placeholders.append(Aux.create(kind, cls(ca.SX.zeros(*cls.SHAPE))))
            definitions.append((a.definition, f"{path}.definition"))
        return definitions

    # --- the graph -------------------------------------------------------------------------------
    def _graph(self, graph: _GraphShape) -> None:
        symbols: list[ca.SX] = []
        symbol_aux: list[int | None] = []
        seen: dict[tuple, int] = {}
        for index, (path, item) in enumerate(_items(graph.symbols, "graph.symbols")):
            symbol, aux = self._symbol(item, path)
            key = tuple(item)
            if key in seen:
                raise SerializationError(f"{path}: the same symbol as graph.symbols[{seen[key]}]")
            seen[key] = index
            symbols.append(symbol)
            symbol_aux.append(aux)
        self.graph = _Graph(graph.nodes, symbols, symbol_aux, self.max_nodes)

    def _symbol(self, item: Any, path: str) -> tuple[ca.SX, int | None]:
        """The SX of a symbol descriptor, and the auxiliary it belongs to (if any)."""
        ctx = self.ctx
        kind = item[0] if isinstance(item, list) and item and isinstance(item[0], str) else None
        shapes = {"variable": (str,), "input": (str, int), "start_time": (str,), "aux": (int, int)}
        if kind not in shapes or len(item) != len(shapes[kind]) + 1 or not all(
                isinstance(x, t) and not isinstance(x, bool) for x, t in zip(item[1:], shapes[kind])):
            raise SerializationError(
                f"{path}: a symbol is [\"variable\", name], [\"input\", name, k], [\"start_time\", group] or "
                f"[\"aux\", index, k]; got {json.dumps(item)[:80]}")
        if kind == "variable":
            if item[1] not in ctx.variables:
                raise SerializationError(f"{path}: {item[1]!r} is not a variable of the document")
            return ctx.variables[item[1]].symbol, None
        if kind == "start_time":
            if item[1] not in ctx.start_times:
                raise SerializationError(f"{path}: group {item[1]!r} is not listed in start_times")
            return ctx.start_times[item[1]].sx, None
        if kind == "input":
            channel = ctx.inputs.get(item[1])
            if channel is None:
                raise SerializationError(f"{path}: {item[1]!r} is not an input channel of the document")
            return self._element(channel.symbols, item[2], path), None
        if not 0 <= item[1] < len(self.placeholders):
            raise SerializationError(f"{path}: auxiliary {item[1]} out of range ({len(self.placeholders)} auxiliaries)")
        return self._element(self.placeholders[item[1]].symbol, item[2], path), item[1]

    @staticmethod
    def _element(symbols: ca.SX, k: int, path: str) -> ca.SX:
        if not 0 <= k < symbols.numel():
            raise SerializationError(f"{path}: element {k} out of range ({symbols.numel()} elements)")
        return ca.vec(symbols)[k]

    # --- expressions -----------------------------------------------------------------------------
    @staticmethod
    def _reference_shape(ref: Reference | Any, path: str) -> tuple[type[Expr], list[int]]:
        """The type and nodes of a reference (a section outside the core passes it as plain JSON data)."""
        r = ref if isinstance(ref, Reference) else convert(ref, Reference, path, SerializationError)
        name, nodes = r.type, r.nodes
        if name not in EXPRESSION_TYPES:
            raise SerializationError(f"{path}.type: unknown expression type {_json_type(name)}; valid: "
                                     f"{', '.join(EXPRESSION_TYPES)}")
        cls = EXPRESSION_TYPES[name]
        size = cls.SHAPE[0] * cls.SHAPE[1]
        if len(nodes) != size:
            raise SerializationError(f"{path}.nodes: a {name} has {size} elements, got {len(nodes)}")
        return cls, nodes

    def _reference(self, ref: Reference | Any, path: str) -> tuple[type[Expr], ca.SX, frozenset[int]]:
        """(type, graph, auxiliaries used directly) of a reference."""
        cls, nodes = self._reference_shape(ref, path)
        graph = self.graph
        if graph is None:
            raise SerializationError(f"{path}: an expression before the graph is read")
        for node in nodes:
            if not 0 <= node < graph.size:
                raise SerializationError(f"{path}: node {node} out of range (the graph has {graph.size} nodes)")
        sx = ca.reshape(ca.vertcat(*(graph.values[i] for i in nodes)), *cls.SHAPE)
        uses = frozenset().union(*(graph.uses[i] for i in nodes))
        return cls, sx, uses

    def _finish_auxiliaries(self, definitions: list[tuple[Reference, str]]) -> None:
        for index, (ref, path) in enumerate(definitions):
            cls, sx, uses = self._reference(ref, path)
            later = sorted(u for u in uses if u >= index)
            if later:
                raise SerializationError(f"{path}: uses auxiliary {later[0]}, which is not defined before it")
            closure = frozenset((index,)).union(*(self.closures[u] for u in uses))
            definition = cls(sx, aux=tuple(self.auxiliaries[u] for u in sorted(closure - {index})))
            self.closures.append(closure)
            self.auxiliaries.append(dataclasses.replace(self.placeholders[index], definition=definition))

    @overload
    def expr(self, ref: Any, path: str, expected: type[_E]) -> _E: ...
    @overload
    def expr(self, ref: Any, path: str, expected: None = None) -> Expr: ...
    def expr(self, ref: Any, path: str, expected: type[Expr] | None = None) -> Expr:
        cls, sx, uses = self._reference(ref, path)
        if expected is not None and cls is not expected:
            raise SerializationError(f"{path}: expected a {expected.TYPE}, got a {cls.TYPE}")
        key = (cls.TYPE, tuple(self._reference_shape(ref, path)[1]))
        if key not in self._cache:
            closure = frozenset().union(*(self.closures[u] for u in uses))
            self._cache[key] = cls(sx, aux=tuple(self.auxiliaries[u] for u in sorted(closure)))
        return self._cache[key]

    # --- rows, monitors, boxes, outputs ----------------------------------------------------------
    def _set_weights(self, weights: list[tuple[str, Reference, str]]) -> None:
        for name, ref, path in weights:
            variable = self.ctx.variables[name]
            weight = self.expr(ref, path, Double)
            _checked(path, cons.check_weight, _number_if_constant(weight), f"Variable '{name}'")
            self.ctx.variables[name] = dataclasses.replace(variable, weight=weight)

    def _controller(self, c: _Controller, path: str, where: str) -> Controller:
        kind = c.kind
        if kind not in CONTROLLERS:
            raise SerializationError(f"{path}.kind: unknown controller {kind!r}; valid: {', '.join(CONTROLLERS)}")
        names = tuple(CONTROLLERS[kind].defaults)
        wrong = [(k, "missing") for k in names if k not in c.params] + [(k, "unknown") for k in c.params
                                                                         if k not in names]
        if wrong:  # the parameters depend on the kind: no fixed shape
            raise SerializationError(f"{path}.params: {wrong[0][1]} field {wrong[0][0]!r}; valid fields of a {kind} "
                                     f"controller: {', '.join(names)}")
        params = {k: self.expr(c.params[k], f"{path}.params.{k}", Double) for k in names}
        _checked(path, CONTROLLERS[kind].parameters, {k: _number_if_constant(e) for k, e in params.items()}, where)
        return Controller(kind, params)

    def _rows(self, value: list[_Row]) -> None:
        taken: set[str] = set()
        for path, r in _items(value, "constraints"):
            source = r.source
            _checked(f"{path}.source", cons.check_constraint_name, source)
            where = f"Constraint '{source}'"  # a row is checked as the Constraint{} it comes from
            name, group = r.name, self._group(r.group, f"{path}.group", where)
            bounds = [_checked(f"{path}.{k}", cons.target_value, _decode_number(getattr(r, k), f"{path}.{k}", "any"),
                               k, where) for k in ("target_lower", "target_upper")]
            _checked(path, cons.check_row_bounds, *bounds, where)
            weight = self.expr(r.weight, f"{path}.weight", Double)
            _checked(f"{path}.weight", cons.check_weight, _number_if_constant(weight), where)
            row = ScalarConstraint(
                name=name, group=group, model=self.expr(r.model, f"{path}.model", Double),
                meas=self.expr(r.meas, f"{path}.meas", Double), target_lower=bounds[0], target_upper=bounds[1],
                controller_lower=self._controller(r.controller_lower, f"{path}.controller_lower", where),
                controller_upper=self._controller(r.controller_upper, f"{path}.controller_upper", where),
                priority=_checked(f"{path}.priority", cons.check_priority, r.priority, where), weight=weight,
                source=source)
            _checked(path, cons.check_row_names, [row], taken, where)
            taken.add(row.full_name)
            self.ctx.rows.append(row)

    def _constraint_names(self, value: list[str]) -> None:
        """The Constraint{} names; each is the constraint of rows, and every row's constraint is listed."""
        owners: dict[str, ScalarConstraint] = {}
        for row in self.ctx.rows:
            owners.setdefault(f"{row.group}.{row.source}", row)
        for path, name in _items(value, "constraint_names"):
            row = owners.get(name)
            if row is None:
                raise SerializationError(f"{path}: {name!r} is the constraint of no row in constraints")
            _checked(path, cons.check_new_constraint, row.source, row.group, self.ctx.constraint_names)
            self.ctx.constraint_names.add(name)
        for index, row in enumerate(self.ctx.rows):
            if f"{row.group}.{row.source}" not in self.ctx.constraint_names:
                raise SerializationError(f"constraints[{index}]: Constraint '{row.source}' (group {row.group}) is "
                                         "not listed in constraint_names")

    def _boxes(self, value: list[_Box]) -> None:
        for path, b in _items(value, "boxes"):
            variable = b.variable
            where = f"BoxConstraint on '{variable}'"
            _checked(f"{path}.variable", checks.check_known_variable, variable, self.ctx.variables, where)
            lower, upper = self._bounds(b, path, where)
            self.ctx.boxes.append(BoxConstraint(
                b.name, self._group(b.group, f"{path}.group", where), variable, lower, upper, b.tags))

    @staticmethod
    def _bounds(item: _Box | _Monitor, path: str, where: str) -> tuple[float, float]:
        """The lower and upper fields of a box constraint or monitor, checked as the builder checks them."""
        lower, upper = (_checked(f"{path}.{k}", checks.bound, _decode_number(getattr(item, k), f"{path}.{k}", "any"), k,
                                 where) for k in ("lower", "upper"))
        _checked(path, checks.check_order, lower, upper, where)
        return lower, upper

    def _monitors(self, value: list[_Monitor]) -> None:
        for path, m in _items(value, "monitors"):
            name = m.name
            where = f"Monitor '{name}'"
            group = self._group(m.group, f"{path}.group", where)
            lower, upper = self._bounds(m, path, where)
            actionname = m.actionname
            _checked(f"{path}.actionname", checks.check_actionname, actionname, where)
            _checked(path, checks.check_new_monitor, self.ctx.monitors, name, group, where)
            self.ctx.monitors.append(Monitor(name, group, self.expr(m.expr, f"{path}.expr", Double), lower, upper,
                                             actionname, m.argument))

    def _outputs(self, value: list[_Output]) -> None:
        for path, o in _items(value, "outputs"):
            _unique(o.name, set(self.ctx.outputs), path, "output")  # a document is canonical: each name once
            _checked(path, self.ctx.set_output_expression, o.name, self.expr(o.expr, f"{path}.expr"))

    def _extensions(self, value: dict[str, Any]) -> None:
        sections = document_sections()
        for name, data in value.items():
            if name not in sections:
                raise SerializationError(f"extensions.{name}: unknown section; known: {', '.join(sections) or 'none'}")
            try:
                sections[name].read(data, self.ctx, self.expr, f"extensions.{name}")
            except SerializationError:
                raise
            except SpecError as err:
                raise SerializationError(str(err)) from None
