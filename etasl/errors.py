"""The one exception family of etasl.

Every error a user can act on derives from :class:`EtaslError`, so a caller (the CLI, the service)
can report it without a traceback and keep running.
"""


class EtaslError(Exception):
    """Base class of every error etasl raises on purpose."""


class SpecError(EtaslError, ValueError):
    """A task specification is wrong: names the item, the field and the value, and what is valid."""


class ExpressionTypeError(SpecError, TypeError):
    """An operator or function was applied to expression types it is not defined for."""


class SerializationError(SpecError):
    """A spec document is malformed, too large or uses a node type outside the whitelist."""


class ControllerError(EtaslError, RuntimeError):
    """The controller cannot continue (infeasible hard constraints, solver failure)."""
