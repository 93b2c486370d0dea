"""The estimators of a context in spec documents: the section ``extensions.estimators``.

Each Estimator{} is written with its fields resolved (the override order applied), so that reading
it declares an equal estimator through ``Estimator(...)`` and its checks::

    {"name": "conveyor", "uncertaintyVar": ["object_pos", "belt_speed"], "uncertaintyFeatureVar": [],
     "measurements": [{"name": "camera", "typeName": "measurement", "model": {...}, "cov": [[1e-06]]}],
     "initialValue": [0.0, 0.0], "initialCov": [[0.01, 0.0], [0.0, 0.04]], "initialFeatureValue": [],
     "processEquations": [{...}, {...}], "processCov": [[0.0, 0.0], [0.0, 0.0001]]}

A measurement's ``model`` is one Double reference (a scalar model: data column ``name``), a list
of them (columns ``name.0``, ``name.1``, ...), or one Frame or Rotation reference (a pose or an
orientation measurement); ``cov`` is null for the very small default.
"""

from __future__ import annotations

from typing import Any, Callable

from etasl.context import Context
from etasl.document import DocumentSection, Shape
from etasl.errors import SerializationError
from etasl.expr import Double, Expr, Frame, Rotation
from etasl.schema import convert

from .errors import EstimatorSpecError
from .spec import Estimator, EstimatorSpec, Meas, Measurement, estimators_of



class _Meas(Shape):
    """A Meas{}: the values are judged by Meas(...), the model's references by the document."""

    name: Any
    typeName: Any
    model: dict[str, Any] | list[Any]  # one reference, or a list of Double references
    cov: Any


class _Estimator(Shape):
    """An Estimator{}: the values are judged by Estimator(...), its own checks."""

    name: Any
    uncertaintyVar: Any
    uncertaintyFeatureVar: Any
    measurements: list[_Meas]
    initialValue: Any
    initialCov: Any
    initialFeatureValue: Any
    processEquations: list[Any]  # references
    processCov: Any


def expressions(ctx: Context) -> list[Expr]:
    exprs: list[Expr] = []
    for spec in estimators_of(ctx):
        for m in spec.measurements:
            exprs += m.expressions()
        exprs += spec.process
    return exprs


def write(ctx: Context, ref: Callable[[Expr], dict]) -> list[dict[str, Any]] | None:
    specs = estimators_of(ctx)
    return [_estimator(spec, ref) for spec in specs] if specs else None


def _estimator(spec: EstimatorSpec, ref: Callable[[Expr], dict]) -> dict[str, Any]:
    return {"name": spec.name, "uncertaintyVar": list(spec.uncertainty), "uncertaintyFeatureVar": list(spec.features),
            "measurements": [_measurement(m, ref) for m in spec.measurements],
            "initialValue": spec.initial_value.tolist(), "initialCov": spec.initial_cov.tolist(),
            "initialFeatureValue": spec.initial_feature_value.tolist(),
            "processEquations": [ref(f) for f in spec.process], "processCov": spec.process_cov.tolist()}


def _measurement(m: Measurement, ref: Callable[[Expr], dict]) -> dict[str, Any]:
    model = ref(m.pose) if m.pose is not None else \
        ref(m.components[0]) if m.scalar else [ref(c) for c in m.components]
    return {"name": m.name, "typeName": m.type_name, "model": model,
            "cov": None if m.cov is None else m.cov.tolist()}


def read(data: Any, ctx: Context, expr: Callable[..., Expr], path: str) -> None:
    for k, e in enumerate(convert(data, list[_Estimator], path, SerializationError)):
        where = f"{path}[{k}]"
        measurements = [_read_measurement(m, expr, f"{where}.measurements[{j}]") for j, m in enumerate(e.measurements)]
        process = [expr(f, f"{where}.processEquations[{j}]", Double) for j, f in enumerate(e.processEquations)]
        try:  # the Estimator's own checks judge names, numbers and shapes
            Estimator(context=ctx, name=e.name, uncertaintyVar=e.uncertaintyVar,
                      uncertaintyFeatureVar=e.uncertaintyFeatureVar, measurements=measurements,
                      initialValue=e.initialValue, initialCov=e.initialCov, initialFeatureValue=e.initialFeatureValue,
                      processEquations=process, processCov=e.processCov)
        except EstimatorSpecError as error:
            raise EstimatorSpecError(f"{where}: {error}") from None


def _read_measurement(m: _Meas, expr: Callable[..., Expr], where: str) -> Measurement:
    model = m.model
    components = (_single_model(expr(model, f"{where}.model"), f"{where}.model") if isinstance(model, dict) else
                  [expr(c, f"{where}.model[{j}]", Double) for j, c in enumerate(model)])
    try:
        return Meas(name=m.name, typeName=m.typeName, model=components, cov=m.cov)
    except EstimatorSpecError as error:
        raise EstimatorSpecError(f"{where}: {error}") from None


def _single_model(e: Expr, where: str) -> Expr:
    if not isinstance(e, (Double, Frame, Rotation)):
        raise EstimatorSpecError(f"{where}: expected a Double, a Frame or a Rotation, got a {e.TYPE}")
    return e


SECTION = DocumentSection(expressions=expressions, write=write, read=read)
