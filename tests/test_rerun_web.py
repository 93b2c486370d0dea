"""The web dashboard in a real browser: Debian's chromium, headless, driven by Playwright (the Python
package only; its own browser builds are never downloaded), opens the URL that `etasl simulate --rerun
web` and `etasl serve --rerun web` print, and the viewer shows the live data.

What the viewer shows is read from the viewer itself, in the page: `window._handle` is the web viewer's
handle (the page the rerun-sdk wheel serves sets it once the app started); its `save_recording()` is
the RRD of the recording the viewer holds (read back with rerun.chunk.RrdReader) and its
`save_blueprint()` the RRD of the views it laid out. A screenshot goes to out/rerun_web.png (and
out/rerun_web_service.png); it must not be blank.

Rerun's servers listen on 0.0.0.0, so each test runs in a network namespace of its own (`unshare -n`)
whose only interface is loopback: the browser and the servers meet on 127.0.0.1, nothing else is
reachable.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from test_simulate_rerun import ARM_URDF, REACH_SPEC

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium")

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium: `make install` installs it "
                                                         "(apt-get install chromium)")

# Runs inside the namespace: starts the dashboard (the `start` of the arguments), opens its URL, waits
# until the viewer holds every expected entity with its rows and has a time series view, then screenshots.
SCRIPT = r'''
import base64, json, re, signal, subprocess, sys, tempfile, time
from pathlib import Path

import rerun as rr
from playwright.sync_api import sync_playwright

args = json.loads(sys.argv[1])
work = Path(tempfile.mkdtemp(prefix="rerun-web-"))
EXPORT = """name => { let data; try { data = window._handle[name](); } catch (error) { return null; }
    let text = ""; for (let i = 0; i < data.length; i += 0x8000) text += String.fromCharCode.apply(null, data.subarray(i, i + 0x8000));
    return btoa(text); }"""


def chunks(page, name, kind):
    """The chunks of the viewer's recording (kind recording) or blueprint, None before it has one."""
    encoded = page.evaluate(EXPORT, name)
    if encoded is None:
        return None
    path = work / f"{name}.rrd"
    path.write_bytes(base64.b64decode(encoded))
    reader = rr.chunk.RrdReader(str(path))
    stores = reader.blueprints() if kind == "blueprint" else reader.recordings()
    return list(reader.store(store=stores[0]).stream().to_chunks()) if stores else None


def seen(page):
    rows = {}
    for chunk in chunks(page, "save_recording", "recording") or []:
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.to_record_batch().num_rows
    views = []
    for chunk in chunks(page, "save_blueprint", "blueprint") or []:
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kinds = batch.column("ViewBlueprint:class_identifier").to_pylist()
            origins = batch.column("ViewBlueprint:space_origin").to_pylist()
            views += [[k[0], o[0]] for k, o in zip(kinds, origins) if k and o]
    return rows, views


def browse(url, expected_rows, expected_view, shot):
    begin = time.monotonic()
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=args["chromium"], headless=True)
        page = browser.new_page(viewport={"width": 1024, "height": 640})
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(url)
        page.wait_for_function("window._handle !== undefined", timeout=30_000)
        started = time.monotonic() - begin
        deadline = time.monotonic() + 60
        while True:
            rows, views = seen(page)
            done = all(rows.get(e, 0) >= n for e, n in expected_rows.items()) and expected_view in views
            if done or time.monotonic() > deadline:
                break
            time.sleep(1)
        shown = time.monotonic() - begin
        page.wait_for_timeout(1000)  # a few frames drawn with the data
        Path(shot).parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=shot)
        browser.close()
    return {"rows": rows, "views": views, "page_errors": errors,
            "seconds": {"viewer started": round(started, 1), "data shown": round(shown, 1)}}


if args["start"] == "simulate":
    command = [args["etasl"], "simulate", args["spec"], "--duration", "0.5", "--robot", args["urdf"],
               "--rerun", "web", str(args["web"]), str(args["grpc"])]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = process.stdout.readline()
    url = re.search(r"the web viewer at (http://\S+)", first)
    result = browse(url[1], args["rows"], args["view"], args["shot"]) if url else {}
    process.send_signal(signal.SIGINT)
    try:
        out, err = process.communicate(timeout=30)  # ends within etasl.dashboard.SHUTDOWN_S of the Ctrl-C
        code = process.returncode
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        code = "still running 30 s after Ctrl-C"
    result.update(printed=first + out, err=err, code=code, url=url[1] if url else None)
else:
    from etasl.clients.client import EtaslClient
    from etasl.service.testing import running_service, wait_for

    with running_service(None, rerun=f"web {args['web']} {args['grpc']}") as service:
        with EtaslClient(service.network) as client:
            client.upload("demo", [args["spec"], args["urdf"]], settings={"robot": Path(args["urdf"]).name})
            wait_for(lambda: client.status("demo").get("status") == "finished", timeout=30)
        printed = "\n".join(service.messages)
        url = re.search(r"Rerun dashboard to the web viewer at (http://\S+)", printed)
        result = browse(url[1], args["rows"], args["view"], args["shot"]) if url else {}
        result.update(printed=printed, url=url[1] if url else None)
print(json.dumps(result))
'''


def in_own_network(tmp_path, **arguments) -> dict:
    unshare, ip = shutil.which("unshare"), shutil.which("ip") or "/usr/sbin/ip"
    if unshare is None or subprocess.run([unshare, "-n", "true"], capture_output=True).returncode != 0:
        pytest.skip("unshare -n is not permitted here (needs root or CAP_SYS_ADMIN): Rerun's servers listen on "
                    "0.0.0.0 and are only started inside a network namespace of their own")
    (tmp_path / "reach.py").write_text(REACH_SPEC)
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    arguments.update(chromium=CHROMIUM, spec=str(tmp_path / "reach.py"), urdf=str(tmp_path / "arm.urdf"),
                     etasl=str(Path(sys.executable).with_name("etasl")))
    command = f"{ip} link set lo up && exec \"$0\" -c \"$1\" \"$2\""
    done = subprocess.run([unshare, "-n", "sh", "-c", command, sys.executable, SCRIPT, json.dumps(arguments)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def assert_not_blank(path: Path) -> None:
    from matplotlib.image import imread

    image = imread(path)[..., :3]
    grey = image.mean(axis=2)
    assert grey.std() > 0.05, f"{path}: nearly uniform (grey std {grey.std():.4f})"
    assert len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 100  # plots, text, a robot


def test_simulate_rerun_web_shows_the_robot_and_time_series_in_a_browser(tmp_path):
    shot = ROOT / "out" / "rerun_web.png"
    shot.unlink(missing_ok=True)
    # the viewer takes in a few hundred rows a second here (drawing in software): the rows of the first
    # ticks show it connected; the whole run is checked in tests/test_simulate_rerun.py
    rows = {"/reach/planar_arm": 1, "/reach/planar_arm/visual_geometries/fore/visual_0": 1,
            "/reach/robot/joints/q1": 20, "/reach/joints": 20, "/reach/constraints": 20}
    result = in_own_network(tmp_path, start="simulate", web=19191, grpc=19877, rows=rows,
                            view=["TimeSeries", "/reach/joints"], shot=str(shot))
    print("browser:", result.get("seconds"))  # shown with -s
    assert result["url"] == "http://localhost:19191/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A19877%2Fproxy"
    for entity, count in rows.items():
        assert result["rows"].get(entity, 0) >= count, (entity, result["rows"])
    assert ["TimeSeries", "/reach/joints"] in result["views"] and ["TimeSeries", "/reach/constraints"] in result["views"]
    assert any(kind == "3D" for kind, _ in result["views"]), result["views"]
    assert result["page_errors"] == []
    assert_not_blank(shot)
    assert "simulated 51 ticks" in result["printed"] and "until Ctrl-C" in result["printed"]
    assert result["code"] == 0, result["err"]  # Ctrl-C ends the serving and the process


def test_serve_rerun_web_shows_a_context_in_a_browser(tmp_path):
    shot = ROOT / "out" / "rerun_web_service.png"
    shot.unlink(missing_ok=True)
    rows = {"/demo/planar_arm": 1, "/demo/robot/joints/q1": 10, "/demo/joints": 10}
    result = in_own_network(tmp_path, start="serve", web=19192, grpc=19878, rows=rows,
                            view=["TimeSeries", "/demo/joints"], shot=str(shot))
    print("browser:", result.get("seconds"))  # shown with -s
    assert result["url"] == "http://localhost:19192/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A19878%2Fproxy"
    for entity, count in rows.items():
        assert result["rows"].get(entity, 0) >= count, (entity, result["rows"])
    assert ["TimeSeries", "/demo/joints"] in result["views"]
    assert result["page_errors"] == []
    assert_not_blank(shot)
