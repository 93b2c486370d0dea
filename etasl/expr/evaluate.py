"""Evaluation, dependencies and derivatives of typed expressions.

Derivatives follow the original's conventions: a Rotation's derivative is its angular velocity w
(dR/dq = [w]x R), a Frame's is a Twist (dp/dq, w); the other types differentiate element-wise.
"""

from __future__ import annotations

from typing import Iterable, Mapping

import casadi as ca
import numpy as np

from ..errors import SpecError
from .types import Aux, Double, Expr, Frame, Quaternion, Rotation, Twist, Vector, merge_aux


def expand_aux(sx: ca.SX, aux: tuple[Aux, ...], frozen: Mapping[str, np.ndarray] | None = None) -> ca.SX:
    """Replaces auxiliary symbols by their definitions (newest first, as definitions refer backwards).

    ``frozen`` gives values for ``initial`` auxiliaries that were already evaluated once.
    """
    for a in reversed(aux):
        name = a.symbol.name() if a.symbol.numel() == 1 else a.symbol[0].name()
        replacement = ca.SX(frozen[name]) if frozen and name in frozen else a.definition.sx
        sx = ca.substitute(sx, ca.vec(a.symbol), ca.vec(ca.densify(replacement)))
    return sx


def variable_symbols(sx: ca.SX) -> list[ca.SX]:
    """The scalar symbols of a graph, auxiliaries excluded."""
    return [s for s in ca.symvar(sx) if not s.name().startswith("$")]


def dependencies(e: Expr) -> set[str]:
    return {s.name() for s in variable_symbols(expand_aux(e.sx, e.aux))}


def dependencies_of(expressions: Iterable[Expr]) -> set[str]:
    """The variables all the expressions depend on, found in one walk of their graphs."""
    expressions = list(expressions)
    if len(expressions) == 1:
        return dependencies(expressions[0])
    sx = ca.veccat(*(e.sx for e in expressions))
    return {s.name() for s in variable_symbols(expand_aux(sx, merge_aux(*(e.aux for e in expressions))))}


def _name_of(key) -> str:
    if isinstance(key, Double):
        symbols = ca.symvar(key.sx)
        if key.sx.is_symbolic() and len(symbols) == 1:
            return symbols[0].name()
        raise SpecError("a values key must be a variable (a Double made by Variable or ctx.variable), not an expression")
    return str(key)


def evaluate(e: Expr, values: Mapping) -> float | np.ndarray:
    """The value of ``e`` for the given variable values (a dict name or variable -> number).

    Double -> float, Vector/Twist/Wrench/Quaternion -> 1-D array, Rotation -> 3x3, Frame -> 4x4 homogeneous.
    """
    sx = expand_aux(e.sx, e.aux)
    symbols = variable_symbols(sx)
    given = {_name_of(k): float(v) for k, v in values.items()}
    missing = [s.name() for s in symbols if s.name() not in given]
    if missing:
        raise SpecError(f"cannot evaluate the {e.TYPE} expression: no value for variable(s) {', '.join(missing)}")
    f = ca.Function("value", [ca.vertcat(*symbols)] if symbols else [ca.SX(0, 1)], [sx])
    out = np.array(f([given[s.name()] for s in symbols] if symbols else ca.DM(0, 1)), dtype=float)
    return to_numpy(e, out)


def to_numpy(e: Expr, out: np.ndarray) -> float | np.ndarray:
    if isinstance(e, Double):
        return float(out.reshape(-1)[0])
    if isinstance(e, Rotation):
        return out.reshape(3, 3)
    if isinstance(e, Frame):
        return np.vstack([out.reshape(3, 4), [0.0, 0.0, 0.0, 1.0]])
    return out.reshape(-1)


def tangent_jacobian(sx: ca.SX, kind: type[Expr], symbols: ca.SX) -> ca.SX:
    """Jacobian in the type's tangent space: rows of w for Rotation, (v, w) for Frame."""
    if kind is Rotation:
        return _angular_jacobian(sx, symbols)
    if kind is Frame:
        return ca.vertcat(ca.jacobian(sx[:, 3], symbols), _angular_jacobian(sx[:, :3], symbols))
    return ca.jacobian(ca.vec(sx), symbols)


def _angular_jacobian(r: ca.SX, symbols: ca.SX) -> ca.SX:
    d = ca.jacobian(ca.vec(r), symbols)  # column-major vec(R), one column per symbol
    columns = []
    for k in range(symbols.numel()):
        omega = ca.mtimes(ca.reshape(d[:, k], 3, 3), r.T)
        columns.append(ca.vertcat(omega[2, 1], omega[0, 2], omega[1, 0]))
    return ca.horzcat(*columns) if columns else ca.SX(3, 0)


def _symbols_of(variables: Iterable) -> ca.SX:
    parts = []
    for v in variables:
        if not (isinstance(v, Double) and v.sx.is_symbolic()):
            raise SpecError("derivatives are taken with respect to variables (Doubles made by Variable)")
        parts.append(v.sx)
    return ca.vertcat(*parts) if parts else ca.SX(0, 1)


def jacobian(e: Expr, variables: Iterable[Double], values: Mapping) -> np.ndarray:
    """The numeric Jacobian of ``e`` with respect to ``variables`` at ``values`` (tangent rows x n)."""
    variables = list(variables)
    symbols = _symbols_of(variables)
    derivative_sx = expand_aux(tangent_jacobian(e.sx, type(e), symbols), e.aux)
    rows = derivative_sx.shape[0]
    holder = {6: Twist, 4: Quaternion, 3: Vector, 1: Double}[rows]
    result = np.zeros((rows, len(variables)))
    for k in range(len(variables)):
        column = evaluate(holder(derivative_sx[:, k]), values)
        result[:, k] = column
    return result


def derivative(e: Expr, variable: Double) -> Expr:
    """The derivative expression of ``e`` with respect to one variable (derivativeExpression)."""
    symbols = _symbols_of([variable])
    d = tangent_jacobian(e.sx, type(e), symbols)
    if isinstance(e, Rotation):
        return Vector(d, aux=e.aux)
    if isinstance(e, Frame):
        return Twist(d, aux=e.aux)
    return type(e)(ca.reshape(d, *e.SHAPE), aux=e.aux)
