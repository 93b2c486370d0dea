"""Trajectory models as files: JSON a Lua spec or the service can read (``*.pbd.json``).

    {"format": "etasl-pbd-model", "version": 1, "dof": 3, "method": "cubic",
     "knots": [0.0, ..., 1.0], "durations": [2.1, 1.9, ...] | null,
     "ppca": {"mean": [...], "modes": [[...], ...], "noise_variance": 1e-06,
              "eigenvalues": [...], "n_samples": 8}}

``modes`` holds the D x q matrix H row by row (D = dof x number of knots, the stacked layout of
demonstrations.py). A file holds only these fitted numbers: reading it interpolates them again
(:meth:`TrajectoryModel.from_ppca`), so a file cannot hold an inconsistent interpolation. Reading
checks every field and names the one that is wrong; it never evaluates anything.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpecError
from .ppca import PPCAModel
from .trajectory import METHODS, TrajectoryModel

FORMAT = "etasl-pbd-model"
VERSION = 1
SUFFIX = ".pbd.json"
MAX_BYTES = 16 * 2**20
_KEYS = ("format", "version", "dof", "method", "knots", "durations", "ppca")
_PPCA_KEYS = ("mean", "modes", "noise_variance", "eigenvalues", "n_samples")


def dumps_model(model: TrajectoryModel) -> str:
    p = model.ppca
    data = {"format": FORMAT, "version": VERSION, "dof": model.dof, "method": model.method,
            "knots": model.knots.tolist(), "durations": None if model.durations is None else model.durations.tolist(),
            "ppca": {"mean": p.mean.tolist(), "modes": p.modes.tolist(), "noise_variance": p.noise_variance,
                     "eigenvalues": p.eigenvalues.tolist(), "n_samples": p.n_samples}}
    return json.dumps(data, separators=(",", ":"))


def save_model(model: TrajectoryModel, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(dumps_model(model))
    return path


def read_model(path: str | Path) -> TrajectoryModel:
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise SpecError(f"{path}: a model file of {size} bytes is larger than {MAX_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise SpecError(f"{path}: cannot be read: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise SpecError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    return loads_model(text, str(path))


def loads_model(text: str, where: str = "the model") -> TrajectoryModel:
    try:
        data = json.loads(text, parse_constant=lambda token: _refuse(f"{where}: {token} is not a number here"))
    except RecursionError:
        raise SpecError(f"{where}: nested too deeply") from None
    except ValueError as error:
        raise SpecError(f"{where}: not valid JSON: {error}") from None
    d = _fields(data, where, _KEYS)
    if d["format"] != FORMAT or d["version"] != VERSION:
        raise SpecError(f"{where}: format {d['format']!r} version {d['version']!r}; expected {FORMAT!r} version {VERSION}")
    dof = _integer(d["dof"], f"{where}: dof", 1)
    if d["method"] not in METHODS:
        raise SpecError(f"{where}: method = {d['method']!r}; valid: {', '.join(METHODS)}")
    knots = _array(d["knots"], f"{where}: knots", 1)
    durations = None if d["durations"] is None else _array(d["durations"], f"{where}: durations", 1)
    if durations is not None and not (durations.size and np.all(durations > 0)):
        raise SpecError(f"{where}: durations: expected null or a non-empty array of durations > 0")
    p = _fields(d["ppca"], f"{where}: ppca", _PPCA_KEYS)
    mean = _array(p["mean"], f"{where}: ppca.mean", 1)
    modes = _modes(p["modes"], mean.size, f"{where}: ppca.modes")
    noise = float(_array(p["noise_variance"], f"{where}: ppca.noise_variance", 0))
    if noise <= 0:
        raise SpecError(f"{where}: ppca.noise_variance = {noise} must be > 0")
    eigenvalues = _array(p["eigenvalues"], f"{where}: ppca.eigenvalues", 1)
    if eigenvalues.size < modes.shape[1] or np.any(eigenvalues < 0) or np.any(np.diff(eigenvalues) > 0):
        raise SpecError(f"{where}: ppca.eigenvalues: expected at least {modes.shape[1]} values >= 0, in "
                        "descending order")
    ppca = PPCAModel(mean, modes, noise, eigenvalues, _integer(p["n_samples"], f"{where}: ppca.n_samples", 1))
    try:
        return TrajectoryModel.from_ppca(ppca, knots, dof, d["method"], durations)
    except SpecError as error:
        raise SpecError(f"{where}: {error}") from None


def _modes(value: Any, rows: int, where: str) -> np.ndarray:
    """H (rows x q): a list of rows; an empty list is a model without modes."""
    if not isinstance(value, list):
        raise SpecError(f"{where}: expected a list of rows (an empty list for no modes)")
    modes = _array(value, where, 2) if value else np.zeros((rows, 0))
    if modes.shape[0] != rows:
        raise SpecError(f"{where}: {modes.shape[0]} rows; ppca.mean has {rows} entries")
    return modes


def _refuse(message: str) -> Any:
    raise SpecError(message)


def _fields(value: Any, where: str, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SpecError(f"{where}: expected a JSON object")
    missing = [k for k in keys if k not in value]
    unknown = sorted(set(value) - set(keys))
    if missing or unknown:
        problem = f"missing field {missing[0]!r}" if missing else f"unknown field {unknown[0]!r}"
        raise SpecError(f"{where}: {problem}; the fields are {', '.join(keys)}")
    return value


def _integer(value: Any, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SpecError(f"{where} = {value!r}: expected an integer >= {low}")
    return value


def _array(value: Any, where: str, ndim: int) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.ndim != ndim or not np.all(np.isfinite(array)):
        shape = {0: "a number", 1: "an array of numbers", 2: "rows of numbers of equal length"}[ndim]
        raise SpecError(f"{where}: expected {shape} (finite)")
    return array
