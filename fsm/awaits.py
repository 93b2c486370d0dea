"""Await events: ``await(e1, e2, ...)`` in a transition's events enables it once all of e1, e2, ...
have been received while its source state is active (in one step or in several).

As in rFSM's await extension, ``events={"await(e_motor_on, e_checks_passed)"}`` waits for both;
the names may be quoted (``"await('e_a', 'e_b')"``). The set of events received is emptied when the
source state is entered and when it is left, so each visit of the state waits afresh. (rFSM's
extension clears it only on exit and also counts events that arrive while the state is inactive;
here only the events the state sees count, as its documentation describes.) The transition is tried
in the step that brings the last missing event; ``e_done`` inside ``await(...)`` is the completion
of the source, as elsewhere. With other events beside ``await(...)`` (``{"e_x", "await(a, b)"}``)
any of them triggers the attempt, but a and b must both have come; several ``await(...)`` of one
transition wait for all of their events together.
"""

from __future__ import annotations

import re

from .errors import FsmModelError

_AWAIT = re.compile(r"\s*await\s*\((.*)\)\s*")


def parse_await(event: str) -> tuple[str, ...] | None:
    """The events of an ``await(...)`` event name, or None for any other event."""
    match = _AWAIT.fullmatch(event)
    if match is None:
        if event.strip().startswith("await"):
            raise FsmModelError(f"event {event!r}: an await event is written await(e1, e2, ...)")
        return None
    names = tuple(part.strip().strip("'\"").strip() for part in match.group(1).split(","))
    if not all(names):
        raise FsmModelError(f"await event {event!r}: list one or more event names, e.g. await(e_a, e_b)")
    return names
