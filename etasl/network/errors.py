"""Errors of the controller service; all derive from :class:`etasl.errors.EtaslError`."""

from __future__ import annotations

from etasl.errors import EtaslError


class ServiceError(EtaslError, RuntimeError):
    """The service cannot do what was asked (no such context, a worker failed, a limit reached)."""


class ProtocolError(ServiceError, ValueError):
    """A message on the key space is malformed: names the key, the field and what would be valid."""
