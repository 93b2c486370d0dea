"""Time events: ``e_after(seconds)`` on a transition fires once, ``seconds`` after its source state
was entered; ``e_at(time)`` fires once when the clock passes ``time`` while its source state is active.

As in rFSM's time-event extension:

* ``'e_after(0.5)'`` (or ``'e_at(12)'``) in a transition's events is rewritten, when the machine is
  built, to ``'e_after(0.5)@<full name of the source state>'``; only that state's timer raises it.
* The timer starts when the source state is entered (before its entry hook runs).
* After every step, the timers of the active states (from the active leaf up to the root) are checked;
  an expired timer (``now > entered + seconds``, or ``now > time``) raises its event once per visit
  of the state, into the queue; the event is consumed by the next step. A state entered after the
  time of its ``e_at`` raises it at once.
* The clock is the statechart's clock: the controller's time when the statechart is coupled to a
  controller (seconds; rFSM's ``e_at`` takes the absolute time of its own clock hook). Time events
  only fire while the statechart is stepped.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .errors import FsmModelError

_TIME_EVENT = re.compile(r"(e_after|e_at)\(\s*([^()]*?)\s*\)")


def e_after(seconds: float) -> str:
    """The event name of a time event ``seconds`` after entering the transition's source state."""
    return _name("e_after", seconds)


def e_at(time: float) -> str:
    """The event name of a time event when the clock passes ``time`` (seconds) in the source state."""
    return _name("e_at", time)


def _name(kind: str, value: float) -> str:
    value = _seconds(value, f"{kind}({value!r})")
    text = str(int(value)) if value == int(value) and abs(value) < 1e15 else repr(value)
    return f"{kind}({text})"


def parse_time_event(event: str) -> "TimeEvent | None":
    """The time event an event name means (its name not yet bound to a state), or None."""
    match = _TIME_EVENT.fullmatch(event)
    if match is None:
        return None
    try:
        value = float(match.group(2))
    except ValueError:
        raise FsmModelError(f"time event {event!r}: the {'delay' if match.group(1) == 'e_after' else 'time'} "
                            "must be a number of seconds") from None
    return TimeEvent(event, _seconds(value, event), absolute=match.group(1) == "e_at")


def _seconds(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise FsmModelError(f"time event {where}: the delay must be a finite number of seconds >= 0")
    return float(value)


@dataclass(frozen=True)
class TimeEvent:
    """A time event of one state: its full event name, its delay (or, ``absolute``, its time)."""

    name: str
    seconds: float
    absolute: bool = False

    def due(self, entered: float, now: float) -> bool:
        return now > (self.seconds if self.absolute else entered + self.seconds)
