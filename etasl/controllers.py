"""The controllers that turn a constraint's error into a velocity bound (the original's registry).

For a task function e with error ``target - meas`` and partial time derivative de/dt, a row of the QP
asks  J qdot  =  controller(target - meas)  -  de/dt,  i.e. e evolves as a first order system.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import casadi as ca

from .errors import SpecError
from .expr import Double, as_double


@dataclass(frozen=True)
class ControllerKind:
    """A controller by name, with its parameters and their defaults."""

    name: str
    defaults: Mapping[str, float]

    def parameters(self, given: Mapping[str, object], where: str,
                   labels: Mapping[str, str] | None = None) -> dict[str, Double]:
        """``labels`` gives the field name a parameter came from (e.g. K_lower), for the error messages."""
        params = {}
        for key, default in self.defaults.items():
            value = given.get(key, default)
            params[key] = _checked_parameter(value, (labels or {}).get(key, key), where)
        return params


def _checked_parameter(value: object, key: str, where: str) -> Double:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if value != value or abs(value) == float("inf"):
            raise SpecError(f"{where}: field {key} = {value} must be a finite number")
        if key.removesuffix("_lower").removesuffix("_upper") == "K" and value < 0:
            raise SpecError(f"{where}: field {key} = {value}: the control constant should be >= 0")
    try:
        return as_double(value, f"{where}: field {key}")
    except SpecError:
        raise


CONTROLLERS: dict[str, ControllerKind] = {
    "proportional": ControllerKind("proportional", {"K": 4.0}),
    "proportional_saturated": ControllerKind(
        "proportional_saturated", {"K": 4.0, "min_output": -1.5, "max_output": 1.5}
    ),
}


@dataclass(frozen=True)
class Controller:
    """A controller instance: ``bound(error, feedforward)`` gives the row's velocity bound."""

    kind: str
    params: dict[str, Double] = field(default_factory=dict)

    def bound(self, error: ca.SX, feedforward: ca.SX) -> ca.SX:
        k = self.params["K"].sx
        if self.kind == "proportional":
            return k * error + feedforward
        low, high = self.params["min_output"].sx, self.params["max_output"].sx
        return ca.fmin(ca.fmax(k * error + feedforward, low), high)


def controller_kind(name: object, where: str) -> ControllerKind:
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise SpecError(f"{where}: unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name]
