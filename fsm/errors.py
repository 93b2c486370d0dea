"""The errors of the statechart package (part of etasl's one exception family)."""

from __future__ import annotations

from etasl.errors import EtaslError


class FsmError(EtaslError):
    """A statechart cannot be built or run."""


class FsmModelError(FsmError, ValueError):
    """A statechart model is wrong (unknown state reference, bad field): names the state and the field."""


class FsmActionError(FsmError, RuntimeError):
    """User code of a statechart (entry, exit, doo, guard, effect) raised; the statechart has stopped."""

    def __init__(self, message: str, where: str = "", cause: BaseException | None = None):
        super().__init__(message)
        self.where = where
        self.cause = cause
