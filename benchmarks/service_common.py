"""Shared pieces of the service benchmarks: a service on 127.0.0.1, the task they run, statistics."""

from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from etasl.context import Context
from etasl.errors import EtaslError
from etasl.service.testing import positioning_context, running_service, wait_for  # noqa: F401  (re-exported)


def probe_context() -> Context:
    """The planar-arm positioning task plus a group ``probe`` whose monitor fires at the first tick the
    group is active in (its value is outside its interval from the start)."""
    ctx = positioning_context()
    with ctx.group("probe"):
        ctx.monitor(name="now", expr=ctx.time, upper=-1.0, actionname="event", argument="e_probe")
    ctx.activate_cmd("+going_to_pos1")
    return ctx


def percentiles(values, points=(50, 99)) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    out = {f"p{p}": float(np.percentile(a, p)) for p in points}
    out["max"] = float(a.max())
    return out


def machine() -> dict:
    return {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
            "load_average": os.getloadavg()}


def store() -> Path:
    return Path(tempfile.mkdtemp(prefix="etasl-bench-"))


def wait(predicate, timeout=60.0):
    """Polls ``predicate``; an overloaded machine may let a query time out: that is a no."""
    return wait_for(predicate, timeout, 0.05, tolerate=(EtaslError,))


def dump(path: str | None, results: dict) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(results, indent=2))
