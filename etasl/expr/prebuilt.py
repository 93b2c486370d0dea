"""Graphs traced once: a function of expressions becomes a CasADi Function of symbols, and each use
calls it on the operands' graphs, which inlines it.

Building a graph from Python costs about 17 µs per CasADi operation (the bindings resolve each call's
overloads); one call of a Function costs about 45 µs however large its graph. A function of some
hundred operations (a segment distance) is so built about 40 times faster.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, TypeVar

import casadi as ca

from .types import Expr, merge_aux

F = TypeVar("F", bound=Callable[..., Any])


def prebuilt(*inputs: type[Expr]) -> Callable[[F], F]:
    """Decorates a function of expressions of the given types that returns one expression or a
    tuple of them; it must add no auxiliary nodes of its own (those could not be traced)."""

    def decorate(fn: F) -> F:
        traced = functools.cache(lambda: _trace(fn, inputs))  # at the first use

        @functools.wraps(fn)
        def call(*operands: Expr) -> Any:
            function, outputs, single = traced()
            graphs = function.call([operand.sx for operand in operands])
            aux = merge_aux(*(operand.aux for operand in operands))
            results = tuple(cls(sx, aux=aux) for cls, sx in zip(outputs, graphs))
            return results[0] if single else results

        call.traced = fn  # type: ignore[attr-defined]  # the Python body, for tests
        return call  # type: ignore[return-value]

    return decorate


def _trace(fn: Callable[..., Any], inputs: tuple[type[Expr], ...]) -> tuple[ca.Function, tuple[type[Expr], ...], bool]:
    symbols = [ca.SX.sym(f"in{i}", *cls.SHAPE) for i, cls in enumerate(inputs)]
    result = fn(*(cls(sx) for cls, sx in zip(inputs, symbols)))
    single = isinstance(result, Expr)
    outputs = (result,) if single else tuple(result)
    if any(out.aux for out in outputs):
        raise TypeError(f"{fn.__qualname__} adds auxiliary nodes: it cannot be prebuilt")
    function = ca.Function("prebuilt", symbols, [out.sx for out in outputs])
    return function, tuple(type(out) for out in outputs), single
