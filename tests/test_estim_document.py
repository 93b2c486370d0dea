"""Estimators in spec documents (extensions.estimators): a round trip keeps every field and the
models' values; Lua and Python twins give the same text; bad sections are refused by path."""

import json

import numpy as np
import pytest

from etasl.context import Context
from etasl.document import dumps, loads
from etasl.errors import SerializationError
from etasl.estimators import get_estimator
from etasl.estimators.batch import model_of
from etasl.specfile import load_spec_files
from estimator_examples import EXAMPLES, example

FIELDS = ("name", "uncertainty", "features", "robot")
ARRAYS = ("initial_value", "initial_cov", "initial_feature_value", "process_cov")


def built(name: str) -> Context:
    return load_spec_files([EXAMPLES / f"{name}.py"])


@pytest.mark.parametrize("name", ["table", "calibration", "conveyor"])
def test_an_estimator_round_trips_with_equal_fields_and_model_values(name):
    ctx = built(name)
    text = dumps(ctx)
    loaded = loads(text)
    assert dumps(loaded) == text
    a, b = get_estimator(ctx), get_estimator(loaded)
    for field in FIELDS:
        assert getattr(a, field) == getattr(b, field)
    for field in ARRAYS:
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    for ma, mb in zip(a.measurements, b.measurements, strict=True):
        assert (ma.name, ma.type_name, ma.scalar, ma.size) == (mb.name, mb.type_name, mb.scalar, mb.size)
        assert (ma.cov is None) == (mb.cov is None) and (ma.cov is None or np.array_equal(ma.cov, mb.cov))
    rng = np.random.default_rng(1)  # the compiled models (h, J_u, J_w and the process) agree at random points
    model_a, model_b = model_of(a), model_of(b)
    args = (rng.normal(size=(5, model_a.n_u)), rng.normal(size=(5, model_a.n_w)), rng.normal(size=(5, model_a.n_q)),
            rng.uniform(0, 10, 5))
    for x, y in zip(model_a.evaluate(*args), model_b.evaluate(*args), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-13)
    u, q, t = rng.normal(size=model_a.n_u), rng.normal(size=model_a.n_q), 1.5
    for x, y in zip(model_a.process_function(u, q, t), model_b.process_function(u, q, t), strict=True):
        np.testing.assert_allclose(np.array(x), np.array(y), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name", ["table", "conveyor"])
def test_the_lua_and_python_twins_give_the_same_document(name):
    assert dumps(load_spec_files([EXAMPLES / f"{name}.lua"])) == dumps(built(name))


def test_a_document_without_estimators_has_no_extensions():
    ctx = Context()
    ctx.constraint(name="c", expr=ctx.variable("q", vartype="robot"), target=0.5)
    assert "extensions" not in json.loads(dumps(ctx))


def conveyor_document() -> dict:
    return json.loads(dumps(built("conveyor")))


def refused(doc: dict) -> str:
    with pytest.raises(SerializationError) as error:
        loads(json.dumps(doc))
    return str(error.value)


def test_an_unknown_section_is_refused():
    doc = conveyor_document()
    doc["extensions"]["nope"] = []
    assert refused(doc) == "extensions.nope: unknown section; known: collision, estimators, pbd"


def test_a_bad_field_of_an_estimator_is_refused_by_its_path():
    doc = conveyor_document()
    doc["extensions"]["estimators"][0]["uncertaintyVar"] = ["object_pos", "x"]
    assert refused(doc).startswith("extensions.estimators[0]: Estimator 'conveyor': field uncertaintyVar")
    doc = conveyor_document()
    del doc["extensions"]["estimators"][0]["processCov"]
    assert refused(doc).startswith("extensions.estimators[0]: missing field 'processCov'; valid fields: name, ")
    doc = conveyor_document()
    doc["extensions"]["estimators"][0]["measurements"][0]["cov"] = [["a"]]
    assert refused(doc) == ("extensions.estimators[0].measurements[0]: Meas 'camera': field cov: "
                            "element 1 must be a number, got str")
    doc = conveyor_document()
    doc["extensions"]["estimators"][0]["measurements"][0]["model"] = {"type": "Double", "nodes": [10 ** 6]}
    assert "extensions.estimators[0].measurements[0].model: node 1000000 out of range" in refused(doc)


def test_the_service_path_runs_a_python_estimator_from_its_document():
    """What `etasl upload conveyor.py --estimator conveyor` sends: the document alone carries the estimator."""
    from etasl.controller import TaskController
    from etasl.estimators.online import OnlineEstimation

    loaded = loads(dumps(example("conveyor").conveyor_model(Context()).context))
    online = OnlineEstimation(TaskController(loaded), get_estimator(loaded, "conveyor"))
    result = online.step({"camera": 0.05})
    assert result.measured == ("camera",) and online.estimator.mean[0] == pytest.approx(0.05, abs=1e-3)
