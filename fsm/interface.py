"""The small interface through which a statechart drives a task: what its actions and timers need.

A statechart never imports the controller. Its hooks reach the task through ``fsm.ctx``, an object
with these three methods; :class:`etasl.fsm.coordinator.TaskHandle` adapts an etasl Context and
its controller, :class:`RecordingContext` records the calls (for tests and dry runs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable


@runtime_checkable
class ContextHandle(Protocol):
    def activate_cmd(self, cmd: str) -> None:
        """Activates (+name) and deactivates (-name, -prefix*) groups of constraints and monitors."""

    def set_finish_status(self) -> None:
        """Ends the run."""

    def now(self) -> float:
        """The clock of time events, in seconds (the controller's time)."""


@dataclass
class RecordingContext:
    """A ContextHandle that records the commands; its clock is ``time``, set by the caller."""

    time: float = 0.0
    commands: list[str] = field(default_factory=list)
    finished: bool = False

    def activate_cmd(self, cmd: str) -> None:
        if not isinstance(cmd, str):
            raise TypeError(f"activate_cmd takes a string, got {type(cmd).__name__}")
        self.commands.append(cmd)

    def set_finish_status(self) -> None:
        self.finished = True

    def now(self) -> float:
        return self.time
