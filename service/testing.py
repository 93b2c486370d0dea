"""Helpers for tests and benchmarks: a service on the loopback interface with a free port, and small
spec documents. Sessions here listen and connect on 127.0.0.1 only, with scouting off."""

from __future__ import annotations

import contextlib
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from etasl.context import Context
from etasl.document import dumps
from etasl.expr import constant, cos, sin

from etasl.network.session import NetworkConfig

from .config import ServiceConfig
from .server import Service


def wait_for(predicate: Callable[[], Any], timeout: float = 15.0, interval: float = 0.02,
             tolerate: tuple[type[BaseException], ...] = ()) -> Any:
    """Polls ``predicate`` until it returns something true (returned); an exception of ``tolerate``
    counts as a no. AssertionError after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            value = predicate()
        except tolerate:
            value = None
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"not within {timeout} s: {predicate}")


def free_port() -> int:
    """A TCP port that is free on 127.0.0.1 now (the kernel picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def client_network(port: int, **options: Any) -> NetworkConfig:
    return NetworkConfig(listen=(), connect=(endpoint(port),), **options)


def service_config(port: int, store: Path | None, **options: Any) -> ServiceConfig:
    network = options.pop("network", None) or NetworkConfig(listen=(endpoint(port),))
    return ServiceConfig(network=network, store=store, **options)


@dataclass
class LoopbackService:
    service: Service
    port: int
    messages: list[str] = field(default_factory=list)  # what the service logged

    @property
    def network(self) -> NetworkConfig:
        return client_network(self.port)


@contextlib.contextmanager
def running_service(store: Path | None, port: int | None = None, **options: Any) -> Iterator[LoopbackService]:
    """A started service on 127.0.0.1 (stopped on exit), its port and its log."""
    port = port or free_port()
    messages: list[str] = []
    service = Service(service_config(port, store, **options), log=messages.append)
    service.start()
    try:
        yield LoopbackService(service, port, messages)
    finally:
        service.stop()


def planar_arm(ctx: Context, lengths: tuple[float, float] = (1.0, 1.0)):
    """Two revolute joints q1, q2 in a plane; the tip as a Vector expression."""
    q1 = ctx.variable("q1", vartype="robot", initial=0.3)
    q2 = ctx.variable("q2", vartype="robot", initial=0.6)
    from etasl.expr import vector

    l1, l2 = lengths
    tip = vector(l1 * cos(q1) + l2 * cos(q1 + q2), l1 * sin(q1) + l2 * sin(q1 + q2), constant(0.0))
    return q1, q2, tip


def positioning_context() -> Context:
    """The seed's section 3 task on a planar arm: groups going_to_neutral, going_to_pos1,
    going_to_pos2 (each raising <group>.e_arrived within 1 mm), e_time_elapsed after 30 s,
    an input channel ``offset`` and the tip as an output."""
    from etasl.expr import coord_x, coord_y, norm, vector

    ctx = Context()
    q1, q2, tip = planar_arm(ctx)
    offset = ctx.create_input_channel_scalar("offset", 0.0)
    targets = {"going_to_neutral": (1.2, 1.0), "going_to_pos1": (1.0, 1.2), "going_to_pos2": (1.4, 0.8)}
    for name, (x, y) in targets.items():
        with ctx.group(name):
            d = tip - vector(constant(x) + offset, constant(y), constant(0.0))
            ctx.constraint(name="tip_x", expr=coord_x(d), K=4)
            ctx.constraint(name="tip_y", expr=coord_y(d), K=4)
            ctx.monitor(name="reached", expr=norm(d), lower=0.001, actionname="event", argument="e_arrived")
    ctx.monitor(name="absolute_time", expr=ctx.time, lower=-1.0, upper=30.0, actionname="event",
                argument="e_time_elapsed")
    ctx.constraint(name="posture", expr=q2 - constant(0.6), K=1, weight=1e-3)
    ctx.set_output_expression("tip", tip)
    ctx.set_output_expression("q_sum", q1 + q2)
    return ctx


def timed_events_context(times: tuple[float, ...] = (0.05, 0.1, 0.15)) -> Context:
    """One joint following sin(t), and a monitor per time raising e_1, e_2, ... in that order."""
    ctx = Context()
    q = ctx.variable("q", vartype="robot", initial=0.0)
    ctx.constraint(name="follow", expr=q - 0.5 * sin(ctx.time), K=4)
    for i, t in enumerate(times, start=1):
        ctx.monitor(name=f"at_{i}", expr=ctx.time, upper=t, actionname="event", argument=f"e_{i}")
    return ctx


def document(ctx: Context) -> str:
    return dumps(ctx)


def upload_payload(ctx: Context, **settings: Any) -> bytes:
    import json

    return json.dumps({"files": [{"name": "spec.json", "text": dumps(ctx)}], "settings": settings}).encode()


__all__ = ["LoopbackService", "client_network", "document", "endpoint", "free_port", "planar_arm",
           "positioning_context", "running_service", "service_config", "timed_events_context", "upload_payload",
           "wait_for"]
