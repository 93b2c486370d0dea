"""Typed eTaSL expression graphs (Double, Vector, Rotation, Frame, Twist, Wrench) over CasADi SX.

The names are the Lua names, so a Lua spec reads the same in Python.
"""

from . import operators as _operators  # noqa: F401  (registers the operators)
from .evaluate import derivative, evaluate, jacobian
from .functions import *  # noqa: F401,F403
from .functions import __dict__ as _functions
from .types import (
    EXPRESSION_TYPES,
    Double,
    Expr,
    Frame,
    Quaternion,
    Rotation,
    Twist,
    Vector,
    Wrench,
    as_double,
)

FUNCTION_NAMES = tuple(
    name for name, value in _functions.items() if callable(value) and not name.startswith("_")
    and getattr(value, "__module__", "") == "etasl.expr.functions"
)
