"""Ready-made hooks for Python statecharts: they act on the task through ``fsm.ctx``.

``entry=activate("+global.going_to_pos1")`` is the Python form of the seed's
``entry = function() ctx:activate_cmd('+global.going_to_pos1') end``.
"""

from __future__ import annotations

from typing import Any, Callable

Hook = Callable[..., Any]


def activate(cmd: str) -> Hook:
    """A hook running ``ctx.activate_cmd(cmd)`` (``+name`` activates, ``-name`` and ``-prefix*`` deactivate)."""
    if not isinstance(cmd, str) or not cmd.strip():
        raise TypeError(f"activate: the command must be a non-empty string, got {cmd!r}")

    def hook(fsm: Any) -> None:
        _ctx(fsm).activate_cmd(cmd)

    hook.__qualname__ = f"activate({cmd!r})"
    return hook


def finish() -> Hook:
    """A hook running ``ctx.set_finish_status()``: the run ends."""

    def hook(fsm: Any) -> None:
        _ctx(fsm).set_finish_status()

    hook.__qualname__ = "finish()"
    return hook


def send(*events: str) -> Hook:
    """A hook raising events into the statechart's own queue (``rfsm.send_events(fsm, ...)``)."""

    def hook(fsm: Any) -> None:
        fsm.send_events(*events)

    hook.__qualname__ = f"send{events!r}"
    hook.raises = tuple(events)  # type: ignore[attr-defined] - read by the event check
    return hook


def sequence(*hooks: Hook) -> Hook:
    """A hook running several hooks in order, each given the full (fsm, state, kind, ...) arguments."""

    def hook(*args: Any) -> None:
        for h in hooks:
            h(*args[: _count(h, len(args))])

    hook.raises = tuple(e for h in hooks for e in getattr(h, "raises", ()))  # type: ignore[attr-defined]
    return hook


def _count(hook: Hook, available: int) -> int:
    from .engine import _positional_count

    return min(_positional_count(hook, available), available)


def _ctx(fsm: Any) -> Any:
    ctx = getattr(fsm, "ctx", None)
    if ctx is None:
        raise RuntimeError("this statechart drives no task (it was started without a context)")
    return ctx
