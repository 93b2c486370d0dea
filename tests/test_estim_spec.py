"""The estimator language: Meas{}, Estimator{}, the seed's defaults, override order and rules (Python and Lua)."""

import textwrap

import numpy as np
import pytest

from etasl.context import Context
from etasl.controller import TaskController
from etasl.errors import SpecError
from etasl.estimators import Estimator, EstimatorSpecError, Meas, estimators_of, get_estimator
from etasl.expr import constant, rot_x, vector
from etasl.lua import load_lua_files
from estimator_examples import EXAMPLES, example


def simple(ctx=None, **estimator_fields):
    ctx = ctx or Context()
    q = ctx.variable("q", vartype="robot")
    h = ctx.variable("h", vartype="uncertainty", initial=0.5, weight=4.0)
    g = ctx.variable("g", vartype="uncertainty")
    d = ctx.variable("d", vartype="uncertaintyfeature", initial=0.3)
    c = Meas(name="on_plane", typeName="constraint", model=q - d - h)
    m = Meas(name="range", model=d + g, cov=1e-4)
    fields = dict(context=ctx, name="e", uncertaintyVar=["h", "g"], uncertaintyFeatureVar=["d"], measurements=[c, m])
    fields.update(estimator_fields)
    return Estimator(**fields)


# --- defaults and the override order -------------------------------------------------------------
def test_defaults_are_value_0_and_variance_1_then_the_variable_fields():
    e = simple()
    assert e.uncertainty == ("h", "g")
    np.testing.assert_array_equal(e.initial_value, [0.5, 0.0])  # Variable initial, default 0
    np.testing.assert_array_equal(e.initial_cov, np.diag([4.0, 1.0]))  # Variable weight = variance, default 1
    np.testing.assert_array_equal(e.initial_feature_value, [0.3])
    assert e.static and e.robot == ("q",)


def test_estimator_fields_override_the_variable_fields():
    e = simple(initialValue=[1.0, 2.0], initialCov=[1, 0.5, 0.5, 2], initialFeatureValue=[0.7])
    np.testing.assert_array_equal(e.initial_value, [1.0, 2.0])
    np.testing.assert_array_equal(e.initial_cov, [[1, 0.5], [0.5, 2]])  # row-major
    np.testing.assert_array_equal(e.initial_feature_value, [0.7])


def test_run_time_values_override_the_estimator_fields():
    e = simple(initialValue=[1.0, 2.0])
    r = e.at_run_time(initial_value={"g": 5.0}, initial_cov=[9.0, 9.0], meas_cov={"range": 0.01})
    np.testing.assert_array_equal(r.initial_value, [1.0, 5.0])
    np.testing.assert_array_equal(r.initial_cov, np.diag([9.0, 9.0]))
    assert r.measurement("range").cov[0, 0] == 0.01 and e.measurement("range").cov[0, 0] == 1e-4


def test_measurement_covariance_defaults_to_very_small_and_takes_scalars_lists_and_matrices():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    v = vector(u, 2 * u, constant(0.0) + u)
    assert Meas(name="a", model=u).cov is None
    np.testing.assert_array_equal(Meas(name="b", model=v, cov=0.5).cov, 0.5 * np.eye(3))
    np.testing.assert_array_equal(Meas(name="c", model=v, cov=[1, 2, 3]).cov, np.diag([1, 2, 3]))
    full = [[2, 1, 0], [1, 2, 0], [0, 0, 1]]
    np.testing.assert_array_equal(Meas(name="d", model=v, cov=full).cov, full)
    np.testing.assert_array_equal(Meas(name="e", model=v, cov=sum(full, [])).cov, full)


def test_data_columns_are_named_after_the_measurement():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    assert Meas(name="s", model=u).columns == ("s",)
    assert Meas(name="l", model=[u, u]).columns == ("l.0", "l.1")
    assert Meas(name="v", model=[vector(u, u, u), u]).columns == ("v.0", "v.1", "v.2", "v.3")


def test_process_model_and_registration_with_the_context():
    ctx = Context()
    p = ctx.variable("p", vartype="uncertainty")
    v = ctx.variable("v", vartype="uncertainty")
    e = Estimator(context=ctx, name="belt", uncertaintyVar=["p", "v"], measurements=[Meas(name="cam", model=p, cov=1)],
                  processEquations=[v, 0.0], processCov=[0, 0, 0, 1e-3])
    assert not e.static and estimators_of(ctx) == [e] and get_estimator(ctx) is e
    np.testing.assert_array_equal(e.process_cov, [[0, 0], [0, 1e-3]])


# --- the rules, with errors that name the field ----------------------------------------------------
def test_a_feature_variable_in_a_measurement_model_is_refused():
    ctx = Context()
    f = ctx.variable("f", vartype="feature")
    ctx.variable("u", vartype="uncertainty")
    m = Meas(name="bad", model=f + ctx.get_scalar_expr("u"))
    with pytest.raises(EstimatorSpecError, match="Meas 'bad'.*feature variable.*f.*cannot contain feature variables"):
        Estimator(context=ctx, name="e", uncertaintyVar=["u"], measurements=[m])


def test_uncertainty_feature_variables_are_refused_in_process_equations():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    w = ctx.variable("w", vartype="uncertaintyfeature")
    m = Meas(name="m", model=u + w, cov=1.0)
    with pytest.raises(EstimatorSpecError, match="processEquations: element 1 .u. uses w; process equations cannot"):
        Estimator(context=ctx, name="e", uncertaintyVar=["u"], uncertaintyFeatureVar=["w"], measurements=[m],
                  processEquations=[w])


def test_a_task_that_uses_an_uncertainty_feature_variable_is_refused():
    ctx = Context()
    q = ctx.variable("q", vartype="robot")
    w = ctx.variable("w", vartype="uncertaintyfeature")
    ctx.constraint(name="c", expr=q - w)
    with pytest.raises(SpecError, match="uncertainty feature variable.*w.*not to a task specification"):
        TaskController(ctx).tick(0.01)


@pytest.mark.parametrize("fields, message", [
    (dict(name="m", typeName="measurment", model=1.0), "typeName = 'measurment'; valid"),
    (dict(name="m", model=1.0, covariance=1.0), "unknown field 'covariance'"),
    (dict(name="m"), "field model is missing"),
    (dict(name="m", model=1.0, cov=-1.0), "cov must be positive definite"),
    (dict(name="m", model=[1.0, 2.0], cov=[1, 2, 3]), "cov has 3 value.*expected a scalar, 2 variances or 4"),
    (dict(name="m", model=[1.0, 2.0], cov=[1, 2, 3, 1]), "cov is not symmetric"),
    (dict(name="m", model="x"), "model must be an expression or a list of expressions"),
    (dict(name="m", model=[1.0, rot_x(0.1)]), "element 2 is a Rotation; measurement models are Double or Vector"),
])
def test_meas_errors_name_the_field(fields, message):
    with pytest.raises(EstimatorSpecError, match=message):
        Meas(**fields)


def test_estimator_errors_name_the_field():
    ctx = Context()
    u = ctx.variable("u", vartype="uncertainty")
    ctx.variable("r", vartype="robot")
    m = Meas(name="m", model=u, cov=1.0)
    with pytest.raises(EstimatorSpecError, match="uncertaintyVar: 'r' is a robot variable"):
        Estimator(context=ctx, name="e", uncertaintyVar=["r"], measurements=[m])
    with pytest.raises(EstimatorSpecError, match="uncertaintyVar: 'nope' is not declared"):
        Estimator(context=ctx, name="e", uncertaintyVar=["nope"], measurements=[m])
    with pytest.raises(EstimatorSpecError, match="initialValue has 2 value.*expected 1"):
        Estimator(context=ctx, name="e", uncertaintyVar=["u"], measurements=[m], initialValue=[1, 2])
    with pytest.raises(EstimatorSpecError, match="measurement name 'm' appears twice"):
        Estimator(context=ctx, name="e", uncertaintyVar=["u"], measurements=[m, m])
    with pytest.raises(EstimatorSpecError, match="unknown field 'uncertaintyVars'"):
        Estimator(context=ctx, name="e", uncertaintyVars=["u"], measurements=[m])
    other = ctx.variable("other", vartype="uncertainty")
    with pytest.raises(EstimatorSpecError, match="uses uncertainty variable.*other.*not in uncertaintyVar"):
        Estimator(context=ctx, name="e", uncertaintyVar=["u"], measurements=[Meas(name="o", model=other, cov=1)])


# --- Lua -------------------------------------------------------------------------------------------
def test_the_seeds_lua_examples_declare_their_estimators():
    table = get_estimator(load_lua_files([EXAMPLES / "table.lua"]))
    assert table.name == "table_estimator" and table.features == ("sensor_distance",)
    np.testing.assert_array_equal(table.initial_value, [0.3, 0.1, -0.1])
    np.testing.assert_array_equal(table.initial_cov, 1e8 * np.eye(3))
    assert table.measurement("distance").cov[0, 0] == 1e-6 and table.measurement("c1").cov is None
    calibration = get_estimator(load_lua_files([EXAMPLES / "calibration.lua"]))
    assert len(calibration.uncertainty) == 9 and len(calibration.features) == 7
    assert [m.name for m in calibration.measurements][2:] == [f"pos_{k}_meas" for k in "xyzabc"]


def test_lua_and_python_declare_the_same_table_estimator():
    lua = get_estimator(load_lua_files([EXAMPLES / "table.lua"]))
    python = example("table").table_model(Context())
    for field in ("uncertainty", "features", "robot"):
        assert getattr(lua, field) == getattr(python, field)
    np.testing.assert_array_equal(lua.initial_cov, python.initial_cov)


def test_lua_errors_name_the_file_line_and_field(tmp_path):
    spec = tmp_path / "bad.lua"
    spec.write_text(textwrap.dedent("""\
        require("estimcontext")
        local u = Variable{context=ctx, name="u", vartype="uncertainty"}
        local m = Meas{name="m", typeName="measurement", model=u, cov=1}
        local e = Estimator{context=ctx, name="e", uncertaintyVar={"u"}, measurements={m, m}}
    """))
    with pytest.raises(SpecError, match=r"bad.lua:4.*measurement name 'm' appears twice"):
        load_lua_files([spec])
    spec.write_text('require("estimcontext")\nlocal m = Meas{name="m", typeName="sensor", model=1}\n')
    with pytest.raises(SpecError, match=r"bad.lua:2.*typeName = 'sensor'"):
        load_lua_files([spec])


def test_the_seeds_literal_measurement_list_with_m_posx_twice_is_refused(tmp_path):
    source = (EXAMPLES / "calibration.lua").read_text()
    literal = source.replace("{c,m,m_posx,m_posy,", "{c,m,m_posx,m_posx,m_posy,")
    spec = tmp_path / "literal.lua"
    spec.write_text(literal)
    with pytest.raises(SpecError, match="measurement name 'pos_x_meas' appears twice"):
        load_lua_files([spec])
