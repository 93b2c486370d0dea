"""Trajectory models as files: JSON a Lua spec or the service can read (``*.pbd.json``), and single
demonstrations that refit one (``*.demo.json``).

    {"format": "etasl-pbd-model", "version": 2, "dof": 3, "method": "cubic",
     "knots": [0.0, ..., 1.0], "durations": [2.1, 1.9, ...] | null,
     "ppca": {"mean": [...], "modes": [[...], ...], "eigenvalues": [...], "n_samples": 8},
     "noise": {"variance": [...], "length": 0.2, "white": 0.3},
     "fit": {"kind": "predictive", "n_modes": "auto", "explained": 0.95, "path_length": false,
             "demonstrations": [[...], ...]} | null}

``modes`` holds the D x q matrix H row by row (D = dof x number of knots, the stacked layout of
demonstrations.py); ``noise`` the residual (noise.py: a variance per entry, the correlation length and
the white share); ``fit`` the stacked demonstrations (n x D) and how they were fitted, so that a new
demonstration refits the model (:func:`refit_with`). Version 1 files (plain pPCA, a scalar
``ppca.noise_variance``, no ``noise`` and no ``fit``) are read too. A file holds only these numbers:
reading it interpolates them again (:meth:`TrajectoryModel.from_ppca`), so a file cannot hold an
inconsistent interpolation. Reading checks every field (the shapes below, etasl.schema) and names
the one that is wrong; it never evaluates anything.

Demonstrations in two groups (mixture.py) are a file of the same format whose fields are the
groups' weights and their models, each a model file's object as above:

    {"format": "etasl-pbd-model", "version": 2, "weights": [0.5, 0.5], "components": [{...}, {...}]}

A demonstration file names the model file it extends:

    {"format": "etasl-pbd-demonstration", "version": 1, "model": "reach.pbd.json",
     "time": [0.0, 0.01, ...], "positions": [[x, y, z], ...]}

:func:`refit_uploaded` refits every model file of a set of files (an upload to the service) with the
demonstration files that name it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Callable, Literal, Mapping

import msgspec
import numpy as np

from ..errors import SpecError
from ..schema import convert
from .demonstrations import Demonstration, demonstration
from .mixture import TrajectoryMixture
from .noise import Noise
from .ppca import PPCAModel
from .trajectory import KINDS, METHODS, FitRecord, TrajectoryModel

FORMAT = "etasl-pbd-model"
VERSION = 2
SUFFIX = ".pbd.json"
DEMONSTRATION_FORMAT = "etasl-pbd-demonstration"
DEMONSTRATION_SUFFIX = ".demo.json"
MAX_BYTES = 16 * 2**20
MAX_COMPONENTS = 16
Positive = Annotated[int, msgspec.Meta(ge=1)]
Rows = list[list[float]]


class _Shape(msgspec.Struct, forbid_unknown_fields=True):
    """Every field required, none other allowed."""


class _Ppca(_Shape):
    mean: list[float]
    modes: Rows
    eigenvalues: list[float]
    n_samples: Positive


class _PpcaV1(_Shape):
    mean: list[float]
    modes: Rows
    noise_variance: float
    eigenvalues: list[float]
    n_samples: Positive


class _Noise(_Shape):
    variance: list[float]
    length: float
    white: float


class _Fit(_Shape):
    kind: Literal[KINDS]  # type: ignore[valid-type]
    n_modes: Literal["auto"] | Annotated[int, msgspec.Meta(ge=0)] | None
    explained: float
    path_length: bool
    demonstrations: Rows


class _Trajectory(_Shape):
    """The fields of every version's model."""

    format: str
    version: int
    dof: Positive
    method: Literal[METHODS]  # type: ignore[valid-type]
    knots: list[float]
    durations: list[float] | None


class _Model(_Trajectory):
    ppca: _Ppca
    noise: _Noise
    fit: _Fit | None


class _ModelV1(_Trajectory):
    ppca: _PpcaV1


class _Mixture(_Shape):
    format: str
    version: int
    weights: list[float]
    components: list[dict[str, Any]]


AnyModel = TrajectoryModel | TrajectoryMixture


class _DemonstrationFile(_Shape):
    format: str
    version: int
    model: str
    time: list[float]
    positions: Rows


def dumps_model(model: AnyModel) -> str:
    return json.dumps(_model_data(model), separators=(",", ":"))


def _model_data(model: AnyModel) -> dict[str, Any]:
    if isinstance(model, TrajectoryMixture):
        return {"format": FORMAT, "version": VERSION, "weights": model.weights.tolist(),
                "components": [_model_data(c) for c in model.components]}
    p, r = model.ppca, model.record
    data = {"format": FORMAT, "version": VERSION, "dof": model.dof, "method": model.method,
            "knots": model.knots.tolist(), "durations": None if model.durations is None else model.durations.tolist(),
            "ppca": {"mean": p.mean.tolist(), "modes": p.modes.tolist(), "eigenvalues": p.eigenvalues.tolist(),
                     "n_samples": p.n_samples},
            "noise": {"variance": p.noise.variance.tolist(), "length": p.noise.length, "white": p.noise.white},
            "fit": None if r is None else {"kind": r.kind, "n_modes": r.n_modes, "explained": r.explained,
                                           "path_length": r.path_length, "demonstrations": r.vectors.tolist()}}
    return data


def save_model(model: AnyModel, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(dumps_model(model))
    return path


def read_model(path: str | Path) -> AnyModel:
    path = Path(path)
    return loads_model(_read_text(path), str(path))


def _read_text(path: Path) -> str:
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise SpecError(f"{path}: a file of {size} bytes is larger than {MAX_BYTES} bytes")
        return path.read_text(encoding="utf-8")
    except OSError as error:
        raise SpecError(f"{path}: cannot be read: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise SpecError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None


def _json(text: str, where: str) -> Any:
    try:
        return json.loads(text, parse_constant=lambda token: _refuse(f"{where}: {token} is not a number here"))
    except RecursionError:
        raise SpecError(f"{where}: nested too deeply") from None
    except ValueError as error:
        raise SpecError(f"{where}: not valid JSON: {error}") from None


def loads_model(text: str, where: str = "the model") -> AnyModel:
    return model_from_data(_json(text, where), where)


def model_data(model: AnyModel) -> dict[str, Any]:
    """A model file's JSON object (e.g. within a spec document)."""
    return _model_data(model)


def model_from_data(data: Any, where: str = "the model") -> AnyModel:
    """The model of a model file's JSON object, checked field by field."""
    if isinstance(data, dict) and "components" in data:
        return _mixture(data, where)
    return _model(data, where)


def _mixture(data: dict[str, Any], where: str) -> TrajectoryMixture:
    d = convert(data, _Mixture, where, sep=": ")
    if d.format != FORMAT or d.version != VERSION:
        raise SpecError(f"{where}: format {d.format!r} version {d.version!r}; expected {FORMAT!r} version {VERSION}")
    weights = _array(d.weights, f"{where}: weights", 1)
    if not 2 <= len(d.components) <= MAX_COMPONENTS:
        raise SpecError(f"{where}: components: expected a list of 2 .. {MAX_COMPONENTS} models")
    models = tuple(_model(c, f"{where}: components[{k}]") for k, c in enumerate(d.components))
    try:
        return TrajectoryMixture(models, weights)
    except SpecError as error:
        raise SpecError(f"{where}: {error}") from None


def _model(data: Any, where: str) -> TrajectoryModel:
    version = data.get("version") if isinstance(data, dict) else None
    if isinstance(data, dict) and (data.get("format") != FORMAT or version not in (1, VERSION)):
        raise SpecError(f"{where}: format {data.get('format')!r} version {version!r}; expected {FORMAT!r} version "
                        f"{VERSION}")
    d = convert(data, _ModelV1, where, sep=": ") if version == 1 else convert(data, _Model, where, sep=": ")
    knots = _array(d.knots, f"{where}: knots", 1)
    durations = None if d.durations is None else _array(d.durations, f"{where}: durations", 1)
    if durations is not None and not (durations.size and np.all(durations > 0)):
        raise SpecError(f"{where}: durations: expected null or a non-empty array of durations > 0")
    p = d.ppca
    mean = _array(p.mean, f"{where}: ppca.mean", 1)
    modes = _modes(p.modes, mean.size, f"{where}: ppca.modes")
    eigenvalues = _array(p.eigenvalues, f"{where}: ppca.eigenvalues", 1)
    if eigenvalues.size < modes.shape[1] or np.any(eigenvalues < 0) or np.any(np.diff(eigenvalues) > 0):
        raise SpecError(f"{where}: ppca.eigenvalues: expected at least {modes.shape[1]} values >= 0, in "
                        "descending order")
    if isinstance(d, _ModelV1):
        noise, record = _noise_v1(d.ppca, mean.size, where), None
    else:
        noise = _noise(d.noise, mean.size, knots, d.dof, where)
        record = None if d.fit is None else _record(d.fit, mean.size, where)
    try:
        return TrajectoryModel.from_ppca(PPCAModel(mean, modes, noise, eigenvalues, p.n_samples), knots, d.dof,
                                         d.method, durations, record)
    except SpecError as error:
        raise SpecError(f"{where}: {error}") from None


def _noise_v1(p: _PpcaV1, dimension: int, where: str) -> Noise:
    variance = float(_array(p.noise_variance, f"{where}: ppca.noise_variance", 0))
    if variance <= 0:
        raise SpecError(f"{where}: ppca.noise_variance = {variance} must be > 0")
    return Noise.isotropic(variance, dimension)


def _noise(n: _Noise, dimension: int, knots: np.ndarray, dof: int, where: str) -> Noise:
    variance = _array(n.variance, f"{where}: noise.variance", 1)
    if variance.size != dimension or np.any(variance <= 0):
        raise SpecError(f"{where}: noise.variance: expected {dimension} variances > 0 (one per entry of ppca.mean)")
    length = float(_array(n.length, f"{where}: noise.length", 0))
    white = float(_array(n.white, f"{where}: noise.white", 0))
    if length < 0 or not 0 < white <= 1:
        raise SpecError(f"{where}: noise: length = {length} must be >= 0 and white = {white} in (0, 1]")
    if knots.size * dof != dimension:
        raise SpecError(f"{where}: {knots.size} knots x {dof} dof does not match ppca.mean's {dimension} entries")
    return Noise(variance, length, white, knots, dof)


def _record(f: _Fit, dimension: int, where: str) -> FitRecord:
    explained = float(_array(f.explained, f"{where}: fit.explained", 0))
    if not 0 < explained <= 1:
        raise SpecError(f"{where}: fit.explained = {explained} must be in (0, 1]")
    vectors = _array(f.demonstrations, f"{where}: fit.demonstrations", 2)
    if vectors.shape[1] != dimension or vectors.shape[0] < 2:
        raise SpecError(f"{where}: fit.demonstrations: expected 2 or more rows of {dimension} numbers")
    return FitRecord(vectors, f.kind, f.n_modes, explained, f.path_length)


# --- demonstration files ------------------------------------------------------------------------


def dumps_demonstration(time, positions, model: str) -> str:
    """A demonstration file's text for the model file ``model`` (a name ending in .pbd.json)."""
    demo = demonstration(time, positions)
    return json.dumps({"format": DEMONSTRATION_FORMAT, "version": 1, "model": model, "time": demo.time.tolist(),
                       "positions": demo.positions.tolist()}, separators=(",", ":"))


def loads_demonstration(text: str, where: str = "the demonstration") -> tuple[str, Demonstration]:
    """(the model file it names, the demonstration) from a demonstration file's text."""
    d = convert(_json(text, where), _DemonstrationFile, where, sep=": ")
    if d.format != DEMONSTRATION_FORMAT or d.version != 1:
        raise SpecError(f"{where}: format {d.format!r} version {d.version!r}; expected "
                        f"{DEMONSTRATION_FORMAT!r} version 1")
    if not d.model.endswith(SUFFIX):
        raise SpecError(f"{where}: model = {d.model!r}: expected the name of a model file (ending in {SUFFIX})")
    time = _array(d.time, f"{where}: time", 1)
    positions = _array(d.positions, f"{where}: positions", 2)
    try:
        return d.model, demonstration(time, positions)
    except SpecError as error:
        raise SpecError(f"{where}: {error}") from None


def refit_uploaded(texts: Mapping[str, str]) -> dict[str, str]:
    """The model files (name -> text) that the demonstration files among ``texts`` refit: each model
    with every demonstration naming it, in the order of ``texts``. A demonstration whose model is not
    among the files, or a model without its demonstrations (``fit``), is a SpecError naming the file."""
    new: dict[str, list[Demonstration]] = {}
    for name, text in texts.items():
        if name.endswith(DEMONSTRATION_SUFFIX):
            model, demo = loads_demonstration(text, name)
            if model not in texts:
                raise SpecError(f"{name}: its model {model!r} is not among the files "
                                f"({', '.join(n for n in texts if n.endswith(SUFFIX)) or 'no model file'})")
            new.setdefault(model, []).append(demo)
    refitted = {}
    for model, demos in new.items():
        try:
            refitted[model] = dumps_model(loads_model(texts[model], model).refit(demos))
        except SpecError as error:
            message = str(error)
            raise SpecError(message if message.startswith(model) else f"{model}: {message}") from None
    return refitted


def _modes(value: list[list[float]], rows: int, where: str) -> np.ndarray:
    """H (rows x q): a list of rows; an empty list is a model without modes."""
    modes = _array(value, where, 2) if value else np.zeros((rows, 0))
    if modes.shape[0] != rows:
        raise SpecError(f"{where}: {modes.shape[0]} rows; ppca.mean has {rows} entries")
    return modes


def _refuse(message: str) -> Any:
    raise SpecError(message)


def _array(value: Any, where: str, ndim: int) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.ndim != ndim or not np.all(np.isfinite(array)):
        shape = {0: "a number", 1: "an array of numbers", 2: "rows of numbers of equal length"}[ndim]
        raise SpecError(f"{where}: expected {shape} (finite)")
    return array


@dataclass(frozen=True)
class UploadFiles:
    """The files of this package in an upload to the service (entry point ``etasl.upload_files``):
    their suffixes (data, not task files), and what becomes of them before the task is built."""

    suffixes: tuple[str, ...]
    prepare: Callable[[Mapping[str, str]], dict[str, str]]


UPLOAD_FILES = UploadFiles((SUFFIX, DEMONSTRATION_SUFFIX), refit_uploaded)
