"""The Run: the state of one execution of a Spec, owned by its controller.

A run holds what changes while a task runs: the clock, the active groups and their start times,
which groups joined the problem since the last tick (their monitors restart and their
``initial_value`` nodes are frozen anew at the next tick), the monitors' state, and the finish and
error state. Nothing of it is written into the Spec, so two runs of one Spec are the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .groups import apply_command
from .spec import Spec

KEPT_COMMANDS = 256


@dataclass
class Run:
    """The discrete state of a run; the continuous state (joints, features, time) is the controller's."""

    spec: Spec
    clock: float = 0.0
    active: frozenset[str] = frozenset()
    start_times: dict[str, float] = field(default_factory=dict)
    joined: set[str] = field(default_factory=set)  # activated since the last tick: not yet in its problem
    monitor_inside: dict[str, bool] = field(default_factory=dict)
    finished: bool = False
    error: str | None = None  # a QP failure: the run recovers when a later tick solves
    halted: str | None = None  # stopped for good (e.g. its statechart failed)
    version: int = 0  # counts changes of the active set (the controller caches a problem per set)
    _commands: dict[tuple[frozenset[str], str], tuple[frozenset[str], frozenset[str]]] = field(
        default_factory=dict, repr=False)  # activate_cmd results, so a switch seen before parses nothing

    @classmethod
    def start(cls, spec: Spec) -> "Run":
        """A run at time 0 with the spec's initial groups, every one of them joining at the first tick."""
        active = frozenset(spec.groups.active)
        return cls(spec, 0.0, active, {group: 0.0 for group in spec.groups.known}, set(active),
                   finished=spec.finished)

    def activate_cmd(self, cmd: str) -> frozenset[str]:
        """Applies an activate_cmd now: each group it (re)starts gets the clock as its start time and
        joins the problem at the next tick. Returns the started groups."""
        key = (self.active, cmd)
        done = self._commands.get(key)
        if done is None:
            done = apply_command(self.spec.groups.known, self.active, cmd)
            if len(self._commands) >= KEPT_COMMANDS:  # commands from outside: keep a bounded number
                self._commands.clear()
            self._commands[key] = done
        active, started = done
        self._set_active(active)
        for group in started:
            self.start_times[group] = self.clock
        self.joined |= started
        return started

    def restore(self, active) -> None:
        """Sets the active set as a whole (a stored run continuing); every name must be known."""
        known = self.spec.groups
        self._set_active(frozenset(known.resolve(name) for name in active))
        self.joined |= self.active

    def _set_active(self, active: frozenset[str]) -> None:
        if active != self.active:
            self.active = active
            self.version += 1
        self.joined &= active

    def active_group_names(self) -> list[str]:
        return self.spec.groups.ordered(self.active)

    def take_joined(self) -> set[str]:
        """The groups that joined since the last tick (and forgets them)."""
        joined, self.joined = self.joined, set()
        return joined

    def finish(self) -> None:
        self.finished = True

    def clear_finish(self) -> None:
        self.finished = False

