"""Models of demonstrations in two groups as files (issue 14 item 5): a model file holds the groups'
weights and models, reads back to the same trajectories, refits as a whole with a new
demonstration, comes from `etasl pbd fit --groups auto`, and a Lua spec picks its group."""

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from etasl.cli import main
from etasl.context import Context
from etasl.errors import SpecError
from etasl.lua import LuaOptions, load_lua_files
from etasl.pbd.demonstrations import DemonstrationSet
from etasl.pbd.mixture import TrajectoryMixture, fit_mixture
from etasl.pbd.model_file import dumps_model, loads_model, read_model, refit_uploaded, save_model, dumps_demonstration
from etasl.pbd.trajectory import TrajectoryModel

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_pbd_supervisor import two_groups  # noqa: E402


@pytest.fixture(scope="module")
def demos():
    return two_groups()


@pytest.fixture(scope="module")
def mixture(demos):
    model = fit_mixture(demos)
    assert isinstance(model, TrajectoryMixture)
    return model


def same_trajectories(a, b):
    rng = np.random.default_rng(5)
    for ca, cb in zip(a.components, b.components, strict=True):
        for s in rng.uniform(0.0, 1.0, 5):
            x = rng.normal(size=ca.n_modes)
            np.testing.assert_allclose(cb.position(s, x), ca.position(s, x), rtol=1e-9, atol=1e-12)
        assert cb.duration == pytest.approx(ca.duration)


def test_a_two_group_model_file_round_trips(mixture, tmp_path):
    back = read_model(save_model(mixture, tmp_path / "two.pbd.json"))
    assert isinstance(back, TrajectoryMixture) and np.array_equal(back.weights, mixture.weights)
    same_trajectories(mixture, back)
    assert dumps_model(back) == dumps_model(mixture)
    assert isinstance(loads_model(dumps_model(mixture.components[0])), TrajectoryModel)  # one group: as before


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(extra=1), "m: unknown field 'extra'"),
    (lambda d: d.update(version=1), "m: format 'etasl-pbd-model' version 1; expected 'etasl-pbd-model' version 2"),
    (lambda d: d["components"].pop(), "m: components: expected a list of 2 .. 16 models"),
    (lambda d: d.update(weights=[0.5, 0.6]), "m: trajectory mixture: the weights must be > 0 and sum to 1"),
    (lambda d: d["components"][1].pop("knots"), "m: components[1]: missing field 'knots'"),
    (lambda d: d["components"][1].update(knots=d["components"][1]["knots"][:-1]),
     "m: components[1]: 49 knots x 3 dof does not match"),
])
def test_a_bad_two_group_model_file_is_refused_naming_the_field(mixture, change, message):
    data = json.loads(dumps_model(mixture))
    change(data)
    with pytest.raises(SpecError) as error:
        loads_model(json.dumps(data), "m")
    assert str(error.value).startswith(message)


def test_a_new_demonstration_refits_the_groups_as_their_fit_from_scratch(mixture, demos):
    """The refit is the two-group fit of all the demonstrations: the new one, bent to the side of
    group 1, joins group 1."""
    plus = int(np.argmax([c.position(0.5)[0] for c in mixture.components]))
    time = 4.0 * demos.s  # sampled at the knots: resampling it changes nothing
    new = (time, mixture.components[plus].position(demos.s))
    refitted = mixture.refit([new])
    direct = fit_mixture(DemonstrationSet(demos.s, np.concatenate([demos.samples, mixture.components[plus]
                                                                   .position(demos.s)[None]]),
                                          np.concatenate([demos.durations, [4.0]])))
    assert isinstance(refitted, TrajectoryMixture)
    assert sorted(c.ppca.n_samples for c in refitted.components) == [6, 7]
    same_trajectories(direct, refitted)
    texts = {"two.pbd.json": dumps_model(mixture), "new.demo.json": dumps_demonstration(*new, "two.pbd.json")}
    same_trajectories(direct, loads_model(refit_uploaded(texts)["two.pbd.json"]))


def test_etasl_pbd_fit_groups_auto_writes_the_two_groups(demos, mixture, tmp_path, capsys):
    paths = []
    for k, sample in enumerate(demos.samples):
        path = tmp_path / f"demo_{k}.csv"
        time = demos.s * demos.durations[k]
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["time", "x", "y", "z"])
            writer.writerows([[t, *p] for t, p in zip(time, sample)])
        paths.append(str(path))
    out = tmp_path / "two.pbd.json"
    assert main(["pbd", "fit", *paths, "--out", str(out), "--points", str(demos.s.size), "--groups", "auto"]) == 0
    assert "2 groups of demonstrations (50 %, 50 %)" in capsys.readouterr().out
    same_trajectories(mixture, read_model(out))
    assert main(["pbd", "fit", *paths, "--out", str(tmp_path / "one.pbd.json"), "--points", "50"]) == 0
    assert isinstance(read_model(tmp_path / "one.pbd.json"), TrajectoryModel)  # the default: one group


def test_a_lua_spec_starts_on_the_group_it_names_and_reads_each_group_mean(mixture, tmp_path):
    save_model(mixture, tmp_path / "two.pbd.json")
    spec = tmp_path / "task.lua"
    spec.write_text('require("context")\nrequire("pbd")\n'
                    'local t = DemonstratedTrajectory{ context = ctx, name = "d", model = "two.pbd.json", '
                    'component = 2 }\n'
                    'ctx:setOutputExpression("m1", t:mean(0.5, 1))\nctx:setOutputExpression("m2", t:mean(0.5, 2))\n')
    ctx = load_lua_files([spec], {}, Context(), LuaOptions())
    assert [float(ctx.inputs[f"d:component_{k}"].default[0]) for k in (1, 2)] == [0.0, 1.0]
    from etasl.controller import TaskController

    outputs = TaskController(ctx).outputs()
    for k in (0, 1):
        np.testing.assert_allclose(outputs[f"m{k + 1}"], mixture.components[k].position(0.5), atol=1e-12)
    spec.write_text(spec.read_text().replace("component = 2", "component = 3"))
    with pytest.raises(SpecError, match="task.lua:3: DemonstratedTrajectory: component = 3; the model has 2 group"):
        load_lua_files([spec], {}, Context(), LuaOptions())
