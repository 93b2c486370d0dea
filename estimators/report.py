"""result.json: the outcome of an offline calibration.

Keys: ``estimates`` (name -> value), ``std`` (name -> standard deviation), ``covariance`` (rows in
uncertaintyVar order), ``names`` (that order), ``nis``, ``nis_dof``, ``nis_interval``, ``p_value``,
``consistent``, ``converged``, ``iterations``, ``observability`` (``observable``, unobservable
variables and directions, undetermined features), ``residuals`` (per measurement: count, rms, nis),
``measurements``, ``rows``, ``seconds``; for a process model also ``trajectory``
(``time``, name -> values, name -> std).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from .batch import BatchResult


def _number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def result_dict(result: BatchResult, estimator: str = "") -> dict[str, Any]:
    """The JSON-ready dictionary of a batch result."""
    low, high = result.nis_interval
    out: dict[str, Any] = {
        "estimator": estimator,
        "names": list(result.names),
        "estimates": result.estimates,
        "std": result.stds,
        "covariance": [[float(v) for v in row] for row in result.covariance],
        "nis": result.nis,
        "nis_dof": result.dof,
        "nis_interval": [low, high],
        "p_value": result.p_value,
        "consistent": result.consistent,
        "confidence": result.confidence,
        "converged": result.converged,
        "iterations": result.iterations,
        "observability": result.observability.to_dict(),
        "residuals": {name: {"count": r.count, "rms": [_number(x) for x in r.rms()], "nis": r.nis}
                      for name, r in result.residuals.items()},
        "measurements": result.n_measurements,
        "rows": int(result.features.shape[0]),
        "seconds": result.seconds,
    }
    if result.times.size > 1:
        out["trajectory"] = {
            "time": [float(t) for t in result.times],
            "values": {n: [float(v) for v in result.trajectory[:, k]] for k, n in enumerate(result.names)},
            "std": {n: [float(v) for v in result.trajectory_std[:, k]] for k, n in enumerate(result.names)},
        }
    return out


def write_result(path: str | Path, result: BatchResult, estimator: str = "") -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result_dict(result, estimator), indent=2) + "\n")
    return path
