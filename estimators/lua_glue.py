"""The Python side of ``require("estimcontext")``: Meas{} and Estimator{} called from a Lua spec.

The Lua library (etasl/lua/lib/estimcontext.lua) keeps a Meas{} as a Lua table marked
``__etasl = "Meas"``; Estimator{} hands all its fields here, where the Lua tables become Python
lists and dicts and the declarations go through :func:`etasl.estimators.spec.Meas` and
:func:`etasl.estimators.spec.Estimator` (the same checks and errors as in Python).
"""

from __future__ import annotations

from typing import Any

from .errors import EstimatorSpecError
from .spec import Estimator, EstimatorSpec, Meas, Measurement

MARKER = "__etasl"


def from_lua(value: Any, depth: int = 0) -> Any:
    """Lua tables (recursively) as lists (keys 1..n) or dicts; other values unchanged."""
    import lupa.lua54 as lupa

    if lupa.lua_type(value) != "table":
        return value
    if depth > 6:
        raise EstimatorSpecError("a table nested too deeply in an estimator declaration")
    items = dict(value.items())
    keys = list(items)
    integers = all(isinstance(k, int) and not isinstance(k, bool) for k in keys)
    if integers and sorted(keys) == list(range(1, len(keys) + 1)):
        return [from_lua(items[k], depth + 1) for k in range(1, len(keys) + 1)]
    return {k: from_lua(v, depth + 1) for k, v in items.items()}


def lua_meas(table: Any) -> None:
    """Meas{...} in Lua: checks the fields now, so an error names the line of the Meas{}."""
    _measurement(from_lua(table))


def _measurement(fields: Any) -> Measurement:
    if isinstance(fields, Measurement):
        return fields
    if not isinstance(fields, dict):
        raise EstimatorSpecError(f"Meas expects a table of named fields: Meas{{ name = ..., typeName = ..., model = "
                                 f"..., cov = ... }}, got {type(fields).__name__}")
    fields = {k: v for k, v in fields.items() if k != MARKER}
    return Meas(fields)


def lua_estimator(table: Any) -> dict[str, Any]:
    """Estimator{...} in Lua: declares the estimator; Lua gets a table with its name and variables."""
    fields = from_lua(table)
    if not isinstance(fields, dict):
        raise EstimatorSpecError("Estimator expects a table of named fields: Estimator{ context = ctx, name = ... }")
    measurements = fields.get("measurements")
    if isinstance(measurements, dict):
        raise EstimatorSpecError(f"Estimator '{fields.get('name')}': field measurements must be a list "
                                 "{m1, m2, ...} without gaps (is an element nil, e.g. a misspelt name?)")
    if isinstance(measurements, list):
        fields["measurements"] = [_element(m, k, fields.get("name")) for k, m in enumerate(measurements, start=1)]
    spec = Estimator(fields)
    return _summary(spec)


def _element(item: Any, k: int, name: Any) -> Measurement:
    if not (isinstance(item, dict) and item.get(MARKER) == "Meas"):
        raise EstimatorSpecError(f"Estimator '{name}': field measurements: element {k} is not a Meas{{}}")
    return _measurement(item)


def _summary(spec: EstimatorSpec) -> dict[str, Any]:
    return {"name": spec.name, "uncertaintyVar": list(spec.uncertainty), "uncertaintyFeatureVar": list(spec.features),
            "measurements": [m.name for m in spec.measurements]}


def functions() -> dict[str, Any]:
    """The functions estimcontext.lua calls, by the names it uses (registered as the entry points
    ``etasl.lua_functions`` in pyproject.toml)."""
    return {"estimcontext.Meas": lua_meas, "estimcontext.Estimator": lua_estimator}
