"""Configuration of ``etasl serve``: its network, key prefix, store, limits and timing.

The Zenoh session itself (endpoints, authentication, TLS) is configured in :mod:`etasl.network.session`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from etasl.network.errors import ServiceError
from etasl.network.keys import DEFAULT_PREFIX, check_prefix
from etasl.network.session import NetworkConfig


@dataclass(frozen=True)
class Limits:
    """What an untrusted client may send."""

    upload_bytes: int = 4 * 2**20  # one upload, all files together
    files: int = 32
    message_bytes: int = 64 * 2**10  # activate, control and input payloads
    contexts: int = 64
    build_seconds: float = 60.0  # a build (parsing, compiling, initializing) that takes longer is killed
    worker_bytes: int = 4 * 2**30  # address space of a context's worker process (a build beyond it fails)


def default_store() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "etasl" / "service"


@dataclass(frozen=True)
class ServiceConfig:
    """Everything ``etasl serve`` is told."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    prefix: str = DEFAULT_PREFIX
    store: Path | None = field(default_factory=default_store)  # None: nothing is persisted
    limits: Limits = field(default_factory=Limits)
    spin_us: float = 0.0  # busy-wait the last part of each period (lower jitter, more CPU)
    realtime: bool = False  # SCHED_FIFO for the context loops where allowed
    spare_workers: int = 1  # processes kept ready so that an upload does not wait for one to start
    rerun: str | None = None  # "spawn", "grpc URL", "web" or a FILE.rrd

    def __post_init__(self) -> None:
        check_prefix(self.prefix)
        if not 0 <= self.spin_us <= 1000:
            raise ServiceError(f"spin_us = {self.spin_us}: valid 0 .. 1000 microseconds")
        if self.spare_workers < 0:
            raise ServiceError(f"spare_workers = {self.spare_workers} must be >= 0")
