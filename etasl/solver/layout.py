"""The state vector of a context: every symbol a compiled function reads, in one flat array.

    z = [ robot q | feature chi | time | uncertainty u | inputs | group start times | frozen initial values
          | rates: uncertainty du/dt | input rates ]

One array means one buffer and one CasADi call per tick. Rates are the time derivatives that the
partial time derivative (the feedforward) uses besides d/dtime.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..spec import Spec
from ..errors import SpecError
from ..expr.types import Aux


@dataclass
class StateLayout:
    """Where each symbol lives in z, and the symbolic z itself."""

    names: list[str] = field(default_factory=list)
    symbols: list[ca.SX] = field(default_factory=list)
    index: dict[str, int] = field(default_factory=dict)
    robot: list[str] = field(default_factory=list)
    feature: list[str] = field(default_factory=list)
    timed: list[int] = field(default_factory=list)  # indices of time-dependent symbols (time, u, inputs)
    rates: list[int] = field(default_factory=list)  # index of each timed symbol's rate
    frozen: dict[str, int] = field(default_factory=dict)  # initial_value auxiliaries -> first index

    def add(self, name: str, symbol: ca.SX) -> int:
        self.index[name] = len(self.names)
        self.names.append(name)
        self.symbols.append(symbol)
        return self.index[name]

    @property
    def z(self) -> ca.SX:
        return ca.vertcat(*self.symbols)

    @property
    def size(self) -> int:
        return len(self.names)

    def timed_symbols(self) -> tuple[ca.SX, ca.SX]:
        """(w, dw/dt) for the partial time derivative."""
        z = self.symbols
        return ca.vertcat(*(z[i] for i in self.timed)), ca.vertcat(*(z[i] for i in self.rates))


def build_layout(ctx: Spec, frozen_aux: list[Aux]) -> StateLayout:
    layout = StateLayout()
    for var in ctx.variables_of("robot"):
        layout.add(var.name, var.symbol)
        layout.robot.append(var.name)
    for var in ctx.variables_of("feature"):
        layout.add(var.name, var.symbol)
        layout.feature.append(var.name)
    layout.timed.append(layout.add("time", ctx.time.sx))
    for var in ctx.variables_of("uncertainty"):
        layout.timed.append(layout.add(var.name, var.symbol))
    for channel in ctx.inputs.values():
        for k in range(channel.symbols.numel()):
            symbol = channel.symbols[k]
            layout.timed.append(layout.add(symbol.name(), symbol))
    for group, start in ctx.start_times.items():
        layout.add(start.sx.name(), start.sx)
    for aux in frozen_aux:
        positions = [layout.add(aux.symbol[k].name(), aux.symbol[k]) for k in range(aux.symbol.numel())]
        layout.frozen[_aux_key(aux)] = positions[0]
    one = layout.add("rate:time", ca.SX.sym("rate:time"))
    layout.rates.append(one)
    for i in layout.timed[1:]:
        layout.rates.append(layout.add(f"rate:{layout.names[i]}", ca.SX.sym(f"rate:{layout.names[i]}")))
    return layout


def _aux_key(aux: Aux) -> str:
    return aux.symbol.name() if aux.symbol.numel() == 1 else aux.symbol[0].name()


def initial_state(ctx: Spec, layout: StateLayout) -> np.ndarray:
    """z filled with the variables' initial values, the inputs' defaults, rate of time = 1."""
    z = np.zeros(layout.size)
    for var in ctx.variables.values():
        if var.name in layout.index:
            z[layout.index[var.name]] = var.initial
    for channel in ctx.inputs.values():
        first = layout.index[channel.symbols[0].name()]
        z[first:first + channel.default.size] = channel.default
    z[layout.index["rate:time"]] = 1.0  # group start times are 0 at the start of a run
    return z


def refuse_uncertainty_features(ctx: Spec, symbols: set[str], where: str) -> None:
    """The seed's rule: a task specification may not use uncertainty feature variables."""
    bad = sorted(symbols & {v.name for v in ctx.variables_of("uncertaintyfeature")})
    if bad:
        raise SpecError(f"{where} uses uncertainty feature variable(s) {', '.join(bad)}; these belong to an "
                        "estimator, not to a task specification")
