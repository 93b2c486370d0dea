"""The PbD supervisor in the service, over real Zenoh sessions on 127.0.0.1 (issue 14 item 5): a
context whose executed motion departs from the model publishes follow.e_inconsistent and its
statechart stops to ask for a demonstration; the demonstration, uploaded with the task, refits the
model the next run follows; a model of two groups follows the group nearest the executed part."""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from etasl.clients.client import EtaslClient
from etasl.pbd.demonstrations import prepare
from etasl.pbd.mixture import fit_mixture
from etasl.pbd.model_file import dumps_demonstration, dumps_model
from etasl.pbd.trajectory import TrajectoryModel
from etasl.service.testing import running_service, wait_for

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pbd"
sys.path.insert(0, str(EXAMPLE))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import obstacle  # noqa: E402
from test_pbd_supervisor import two_groups  # noqa: E402

SETTINGS = {"fsm": "supervised.fsm.lua", "rate": 100, "decimation": 1}
TASK = [EXAMPLE / "supervised.lua", EXAMPLE / "supervised.fsm.lua"]


@pytest.fixture
def client(tmp_path):
    with running_service(tmp_path / "store") as svc, EtaslClient(svc.network) as c:
        yield c


def recorded(client, context):
    events, states = [], []
    client.subscribe_events(context, events.append)
    client.subscribe_state(context, states.append)
    return events, states


def named(events, name):
    return [e for e in events if e.name == name]


def consistency_from_states(states, tick, model):
    """The supervisor's value at ``tick`` recomputed from the published states: the executed part
    (each tick's joint positions against its progress: a state message has both as its tick started),
    at the model's knots up to the progress reached, under the model's prior predictive (dense formulas)."""
    by_tick = {m["tick"]: m for m in states}
    assert set(range(1, tick + 1)) <= set(by_tick), "a state sample is missing"
    s = np.array([by_tick[k]["features"]["demo:s"] for k in range(1, tick + 1)])
    p = np.array([[by_tick[k]["positions"][a] for a in "xyz"] for k in range(1, tick + 1)])
    keep = np.concatenate([[True], np.diff(s) > 0])  # a sample counts where the progress advanced
    s, p = s[keep], p[keep]
    knots = model.knots[model.knots <= s[-1] + 1e-12]
    executed = np.column_stack([np.interp(knots, s, p[:, d]) for d in range(3)])
    b, h = model.mean_and_modes(knots)
    rows = h.reshape(-1, model.n_modes)
    residual = (executed - b).reshape(-1)
    nis = residual @ np.linalg.solve(rows @ rows.T + model.ppca.noise.covariance_at(knots), residual)
    return nis / chi2.ppf(0.99, residual.size)


def test_an_inconsistent_motion_stops_and_an_uploaded_demonstration_refits_the_next_run(client, tmp_path):
    model = obstacle.model()
    files = TASK + [EXAMPLE / "obstacle.pbd.json"]
    pushed, pushed_states = recorded(client, "pushed")
    free, free_states = recorded(client, "free")
    client.upload("free", files, settings=SETTINGS)
    client.upload("pushed", files, settings=SETTINGS)
    wait_for(lambda: pushed_states and pushed_states[-1]["features"]["demo:s"] > 0.3, timeout=30)
    push = pushed_states[-1]["time"]
    client.set_input("pushed", "floor", 0.55)  # 10 cm above the demonstrations there
    wait_for(lambda: named(pushed, "follow.e_inconsistent"), timeout=30)
    wait_for(lambda: client.status("pushed")["status"] == "finished")
    assert client.status("pushed")["fsm"]["state"] == "root.ask_for_demonstration"
    event = named(pushed, "follow.e_inconsistent")[0]
    assert event.source == "global.follow.consistent" and push < event.time < push + 1.5
    before = [m["outputs"]["consistency"] for m in pushed_states if m["time"] < push]
    at_event = next(m for m in pushed_states if m["tick"] == event.tick)["outputs"]["consistency"]
    assert max(before) < 0.05 and at_event > 1.0
    assert at_event == pytest.approx(consistency_from_states(pushed_states, event.tick, model), rel=1e-6)

    wait_for(lambda: named(free, "follow.e_arrived"), timeout=30)  # the same task, not pushed
    wait_for(lambda: client.status("free")["status"] == "finished")
    assert client.status("free")["fsm"]["state"] == "root.done" and not named(free, "follow.e_inconsistent")
    values = [m["outputs"]["consistency"] for m in free_states]
    assert 0 < max(values) < 0.05  # written by the supervisor, and consistent

    # the demonstration asked for: uploaded with the task, the next run follows the refitted model
    time, positions = obstacle.demonstrations(1, 99)[0]
    positions = positions + 0.08 * np.sin(np.pi * time / time[-1])[:, None] * [1.0, 0.0, 0.0]  # to +x
    demo = tmp_path / "ninth.demo.json"
    demo.write_text(dumps_demonstration(time, positions, "obstacle.pbd.json"))
    first = pushed_states[-1]["outputs"]["mean_x_half"]
    pushed_states.clear()
    assert client.upload("pushed", files + [demo], settings=SETTINGS)["replaced"]
    wait_for(lambda: pushed_states, timeout=30)
    refitted = TrajectoryModel.fit(prepare(obstacle.demonstrations() + [(time, positions)], n_points=model.n_points))
    assert first == pytest.approx(model.position(0.5)[0], abs=1e-12)
    assert pushed_states[-1]["outputs"]["mean_x_half"] == pytest.approx(refitted.position(0.5)[0], abs=1e-9)
    assert refitted.position(0.5)[0] - first > 0.005  # the new demonstration moved the mean


def test_a_model_of_two_groups_follows_the_group_nearest_the_executed_part(client, tmp_path):
    """The robot starts on the +x group; a wall keeps it on the -x group's side; the trajectory it
    follows switches to the -x group, consistent to the end."""
    mixture = fit_mixture(two_groups())
    plus = int(np.argmax([c.position(0.5)[0] for c in mixture.components]))
    minus = mixture.components[1 - plus]
    (tmp_path / "two.pbd.json").write_text(dumps_model(mixture))
    events, states = recorded(client, "two")
    client.upload("two", TASK + [tmp_path / "two.pbd.json"], settings=SETTINGS,
                  params={"model_file": "two.pbd.json", "component": plus + 1, "wall_group": 2 - plus})
    wait_for(lambda: named(events, "follow.e_arrived"), timeout=30)
    assert not named(events, "follow.e_inconsistent")
    middle = [m for m in states if 0.45 < m["features"]["demo:s"] < 0.55]
    assert middle
    for m in middle:
        s = m["features"]["demo:s"]
        assert m["outputs"]["trajectory_x"] == pytest.approx(minus.position(s)[0], abs=0.01)
    assert minus.position(0.5)[0] < mixture.components[plus].position(0.5)[0] - 0.1
