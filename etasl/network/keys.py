"""The key space of the service: every Zenoh key it declares, built from one prefix (default ``etasl``).

    <prefix>/<ctx>/spec            queryable: get with a payload uploads (creates or replaces) a context
    <prefix>/<ctx>/activate        subscriber (and queryable): an activate_cmd string
    <prefix>/<ctx>/control         subscriber (and queryable): start, stop, reset, fsm <file>, rate <hz>, ...
    <prefix>/<ctx>/input/<name>    subscriber: a value for an input channel (JSON)
    <prefix>/<ctx>/measure/<name>  subscriber: a sample of a measurement of the context's online estimator
    <prefix>/<ctx>/events          publisher: one event per sample, as text
    <prefix>/<ctx>/state           publisher: JSON state, every ``decimation`` ticks
    <prefix>/<ctx>/log             publisher: what went wrong with a put (there is no reply to a put)
    <prefix>/<ctx>/status          queryable: JSON status of one context (``<prefix>/*/status``: all)
    <prefix>/contexts              queryable: JSON list of all contexts
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .errors import ProtocolError

DEFAULT_PREFIX = "etasl"
CONTEXT_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}")
_CHUNK = re.compile(r"[A-Za-z0-9_.\-]+")
INPUT_NAME = re.compile(r"[A-Za-z0-9_.:\-]{1,128}")


def check_context_name(name: str) -> str:
    """A context name is one key chunk: letters, digits, ``_ . -``, at most 64 characters."""
    if not isinstance(name, str) or not CONTEXT_NAME.fullmatch(name):
        raise ProtocolError(f"context name {name!r}: use 1-64 letters, digits, '_', '.', '-' "
                            "(not starting with '.' or '-'; no '/', '*', '$', '?', '#', '@')")
    return name


def check_prefix(prefix: str) -> str:
    chunks = prefix.split("/") if isinstance(prefix, str) else [""]
    if not all(_CHUNK.fullmatch(c) for c in chunks):
        raise ProtocolError(f"key prefix {prefix!r}: chunks of letters, digits, '_', '.', '-' separated by '/'")
    return prefix


@dataclass(frozen=True)
class KeySpace:
    """The keys of one service instance."""

    prefix: str = DEFAULT_PREFIX

    def __post_init__(self) -> None:
        check_prefix(self.prefix)

    def key(self, context: str, kind: str) -> str:
        return f"{self.prefix}/{check_context_name(context)}/{kind}"

    def spec(self, context: str) -> str:
        return self.key(context, "spec")

    def activate(self, context: str) -> str:
        return self.key(context, "activate")

    def control(self, context: str) -> str:
        return self.key(context, "control")

    def events(self, context: str) -> str:
        return self.key(context, "events")

    def state(self, context: str) -> str:
        return self.key(context, "state")

    def log(self, context: str) -> str:
        return self.key(context, "log")

    def status(self, context: str) -> str:
        return self.key(context, "status")

    def input(self, context: str, name: str) -> str:
        return self._named(context, "input", name, "input channel")

    def inputs(self, context: str) -> str:
        return f"{self.prefix}/{check_context_name(context)}/input/*"

    def measurement(self, context: str, name: str) -> str:
        return self._named(context, "measure", name, "measurement")

    def measurements(self, context: str) -> str:
        return f"{self.prefix}/{check_context_name(context)}/measure/*"

    def _named(self, context: str, kind: str, name: str, what: str) -> str:
        if not INPUT_NAME.fullmatch(name or ""):
            raise ProtocolError(f"{what} name {name!r}: 1-128 letters, digits, '_', '.', ':', '-'")
        return f"{self.prefix}/{check_context_name(context)}/{kind}/{name}"

    def contexts(self) -> str:
        return f"{self.prefix}/contexts"

    def every(self, kind: str) -> str:
        """The wild-card key of one kind over all contexts, e.g. ``etasl/*/spec``."""
        return f"{self.prefix}/*/{kind}"

    def parse(self, key: str, kind: str) -> str:
        """The context name in a concrete key ``<prefix>/<ctx>/<kind>``; refuses wild cards."""
        head, tail = f"{self.prefix}/", f"/{kind}"
        if not (key.startswith(head) and key.endswith(tail)):
            raise ProtocolError(f"key {key!r} is not of the form {head}<context>{tail}")
        name = key[len(head):len(key) - len(tail)]
        if "*" in name or "$" in name:
            raise ProtocolError(f"key {key!r}: name one context, not a wild card")
        return check_context_name(name)

    def parse_named(self, key: str, kind: str) -> tuple[str, str]:
        """(context, name) of ``<prefix>/<ctx>/<kind>/<name>`` (kind ``input`` or ``measure``)."""
        head = f"{self.prefix}/"
        parts = key[len(head):].split("/") if key.startswith(head) else []
        if len(parts) != 3 or parts[1] != kind:
            raise ProtocolError(f"key {key!r} is not of the form {head}<context>/{kind}/<name>")
        return check_context_name(parts[0]), parts[2]
