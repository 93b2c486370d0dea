"""Time events: ``e_after(seconds)`` on a transition fires once, ``seconds`` after its source state was entered.

As in rFSM's time-event extension:

* ``'e_after(0.5)'`` in a transition's events is rewritten, when the machine is built, to
  ``'e_after(0.5)@<full name of the source state>'``; only that state's timer raises it.
* The timer starts when the source state is entered (before its entry hook runs).
* After every step, the timers of the active states (from the active leaf up to the root) are checked;
  an expired timer (``now > entered + seconds``) raises its event once, into the queue; the event is
  consumed by the next step.
* The clock is the statechart's clock: the controller's time when the statechart is coupled to a
  controller (seconds). Time events only fire while the statechart is stepped.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .errors import FsmModelError

_AFTER = re.compile(r"e_after\(\s*([^()]*?)\s*\)")


def e_after(seconds: float) -> str:
    """The event name of a time event ``seconds`` after entering the transition's source state."""
    value = _seconds(seconds, f"e_after({seconds!r})")
    text = str(int(value)) if value == int(value) and abs(value) < 1e15 else repr(value)
    return f"e_after({text})"


def parse_after(event: str) -> float | None:
    """The delay of an ``e_after(seconds)`` event name, or None for any other event."""
    match = _AFTER.fullmatch(event)
    if match is None:
        return None
    try:
        value = float(match.group(1))
    except ValueError:
        raise FsmModelError(f"time event {event!r}: the delay must be a number of seconds") from None
    return _seconds(value, event)


def _seconds(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise FsmModelError(f"time event {where}: the delay must be a finite number of seconds >= 0")
    return float(value)


@dataclass(frozen=True)
class TimeEvent:
    """A time event of one state: its full event name and its delay."""

    name: str
    seconds: float
