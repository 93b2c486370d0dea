"""Checks of a statechart against the events that can reach it.

A transition waiting for an event that nobody raises never fires: usually a misspelt event or a
monitor argument without its group prefix (``e_arrived`` instead of ``going_to_pos1.e_arrived``).
The events that can reach a statechart are those raised from outside (the task's monitors, the
controller's ``e_error``) and those it raises itself: ``e_init_fsm``, the completion events of its
leaves, its time events and what its hooks send (hooks made with :func:`etasl.fsm.actions.send`
declare their events; events sent by other code cannot be seen, hence a warning, not an error).
"""

from __future__ import annotations

import difflib
from typing import Iterable

from .engine import INIT_EVENT
from .machine import DONE, Machine, MState


def self_raised_events(machine: Machine) -> set[str]:
    """The events a statechart raises itself, as far as can be seen without running it."""
    raised = {INIT_EVENT}
    for node in machine.nodes.values():
        if not isinstance(node, MState):
            continue
        if node.is_leaf:
            raised.add(f"{DONE}@{node.fqn}")
        raised.update(t.name for t in node.time_events)
        for hook in (node.entry, node.exit, node.doo):
            raised.update(getattr(hook, "raises", ()))
    for tr in machine.transitions:
        for hook in (tr.guard, tr.effect):
            raised.update(getattr(hook, "raises", ()))
    return raised


def unraised_event_warnings(machine: Machine, external: Iterable[str]) -> list[str]:
    """A warning per event that transitions wait for and that neither ``external`` nor the statechart raise."""
    external = sorted(set(external))
    known = set(external) | self_raised_events(machine)
    warnings = []
    for event, transitions in machine.awaited_events().items():
        if event in known or event.startswith(f"{DONE}@"):
            continue
        which = "; ".join(t.label() for t in transitions)
        hint = [e for e in external if e.endswith(f".{event}")] or difflib.get_close_matches(event, external, n=1)
        suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
        raised = ", ".join(external) or "none"
        warnings.append(f"event {event!r} is raised by no monitor and by no part of the statechart, so {which} "
                        f"never fires (monitor events: {raised}){suggestion}")
    return warnings
