"""The trajectory supervisors of a context in spec documents: the section ``extensions.pbd``.

A document cannot hold the Supervision object that runs each tick, so it holds what it is made of:
the trajectory's name and model (a model file's object), the executed position's expressions and
the options. The trajectory's variables and inputs are in the document anyway; reading finds them
by their names (task.declared_trajectory) and declares the supervisor again. Each item::

    {"trajectory": "demo", "model": {"format": "etasl-pbd-model", ...}, "component": 0, "start_time": 0.0,
     "executed": [{"type": "Double", ...}, ...], "period": 0.1, "probability": 0.99}
"""

from __future__ import annotations

import sys
from typing import Any, Callable

from ..context import Context
from ..document import DocumentSection, Shape
from ..errors import SerializationError, SpecError
from ..expr import Double, Expr
from ..schema import convert


class _Supervision(Shape):
    """One supervisor: the values are judged by supervise(...) and the model file's reader."""

    trajectory: Any
    model: Any
    component: Any
    start_time: Any
    executed: list[Any]  # references of Double expressions
    period: Any
    probability: Any


def supervisions(ctx: Context) -> list[Any]:
    module = sys.modules.get("etasl.pbd.supervisor")
    if module is None:  # nothing in this process made a supervisor: no import for every document
        return []
    return [p for p in ctx.providers if isinstance(p, module.Supervision)]


def expressions(ctx: Context) -> list[Expr]:
    return [e for s in supervisions(ctx) for e in s.executed]


def write(ctx: Context, ref: Callable[[Expr], dict]) -> list[dict[str, Any]] | None:
    from .model_file import model_data

    found = supervisions(ctx)
    if not found:
        return None
    return [{"trajectory": s.trajectory.name, "model": model_data(s.trajectory.model),
             "component": s.trajectory.component, "start_time": s.trajectory.start_time,
             "executed": [ref(e) for e in s.executed], "period": s.period, "probability": s.probability}
            for s in found]


def read(data: Any, ctx: Context, expr: Callable[..., Expr], path: str) -> None:
    from .model_file import model_from_data
    from .supervisor import supervise
    from .task import declared_trajectory

    for k, d in enumerate(convert(data, list[_Supervision], path, SerializationError)):
        where = f"{path}[{k}]"
        executed: list[Any] = [expr(e, f"{where}.executed[{j}]", Double) for j, e in enumerate(d.executed)]
        try:
            model = model_from_data(d.model, f"{where}.model")
            traj = declared_trajectory(ctx, _name(d.trajectory), model, _component(d.component, model),
                                       _number(d.start_time, "start_time"))
            supervise(ctx, traj, executed, _number(d.period, "period"), _number(d.probability, "probability"))
        except SpecError as error:
            message = str(error)
            raise SpecError(message if message.startswith(where) else f"{where}: {message}") from None


def _name(value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise SpecError(f"trajectory: expected the trajectory's name, got {value!r}")
    return value


def _component(value: Any, model: Any) -> int:
    count = len(getattr(model, "components", ())) or 1
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < count:
        raise SpecError(f"component: expected 0 .. {count - 1}, got {value!r}")
    return value


def _number(value: Any, field: str) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{field}: expected a number, got {value!r}")
    return value


SECTION = DocumentSection(expressions=expressions, write=write, read=read)
